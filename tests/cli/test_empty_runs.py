"""Runs without trials — an external run before its first tell, a run killed before its first trial
was stored — and `--trial` of an external run's pending trial: `show --trial` exits 2 with one
line that says what gives the run a trial (never "trials 0..-1"), `trials` and `report` say the
same in one line instead of an empty table, and nothing reads as a traceback."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from varisk_cli.api import external_run
from varisk_cli.cli.app import app
from varisk_cli.config import load_config
from varisk_cli.runner import execute
from varisk_cli.store import hdf5
from varisk_cli.store.run import RunStore

from helpers import CommitCrasher, Crash, write_config

runner = CliRunner()


def _invoke(*args: Any) -> tuple[int, str]:
    res = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in res.output and "0..-1" not in res.output, res.output
    return res.exit_code, res.output


def _one_line_error(*args: Any) -> str:
    code, out = _invoke(*args)
    assert code == 2 and out.startswith("error: --trial:") and out.strip().count("\n") == 0, out
    return out


def _external(folder: Path, trials: int = 3) -> Any:
    cfg = write_config(folder, name="robot", task={"name": "external", "params": {"terms": ["energy", "failure"]}},
                       algorithm={"name": "random", "phases": [{"criterion": "random", "trials": trials}]},
                       evaluation={"kappas": []})
    return external_run(cfg)


def test_an_external_run_before_its_first_ask(tmp_path: Path) -> None:
    run = _external(tmp_path)
    out = _one_line_error("show", run.path, "--trial", 0)
    assert "no trials yet" in out and f"varisk ask {run.path}" in out
    code, out = _invoke("trials", run.path)
    assert code == 0 and "no trials yet" in out and f"varisk ask {run.path}" in out
    code, out = _invoke("trials", run.path, "--json")
    assert code == 0 and json.loads(out) == []  # machine output stays an (empty) table
    code, out = _invoke("report", run.path, "--out", tmp_path / "rep", "-q")
    assert code == 0 and "robot (external, random) has no trials yet" in out and "varisk ask" in out


def test_pending_trials_say_what_they_wait_for(tmp_path: Path) -> None:
    run = _external(tmp_path)
    assert [t["trial"] for t in run.ask()] == [0]  # the random phase proposes all three, hands out one
    out = _one_line_error("show", run.path, "--trial", 0)
    assert "trial 0 is handed out and not told yet" in out
    assert f"varisk tell {run.path} 0 --term energy=VALUE --term failure=VALUE" in out
    assert "not handed out yet" in _one_line_error("show", run.path, "--trial", 1)
    out = _one_line_error("show", run.path, "--trial", 7)  # neither a row nor pending
    assert "no trials yet" in out and "trial 0 is handed out" in out.lower()
    code, out = _invoke("trials", run.path)
    assert code == 0 and "trial 0 is handed out and not told yet" in out
    run.ask(n=2)
    run.tell(1, terms={"energy": 1.0, "failure": 0.0})  # told out of order: waits for trial 0
    out = _one_line_error("show", run.path, "--trial", 1)
    assert "tell trial 0 first" in out.lower() and f"varisk tell {run.path} 0 --term energy=VALUE" in out
    run.tell(0, terms={"energy": 2.0, "failure": 0.0})
    code, out = _invoke("show", run.path, "--trial", 1, "--json")
    assert code == 0 and json.loads(out)["terms"] == {"energy": 1.0, "failure": 0.0}
    out = _one_line_error("show", run.path, "--trial", 5)
    assert "the run has trials 0..1 (got 5)" in out


def test_a_run_killed_before_its_first_trial_was_stored(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = load_config(write_config(tmp_path))
    crasher = CommitCrasher(hdf5._commit)
    monkeypatch.setattr(hdf5, "_commit", crasher.at(2, "before"))  # commit 1 is the empty index, 2 the first shard
    run = tmp_path / "results" / "t"
    with pytest.raises(Crash):
        execute(cfg, run)
    monkeypatch.undo()
    store = RunStore.open(run)
    assert store.n_trials == 0 and store.status() == "interrupted"
    out = _one_line_error("show", run, "--trial", 0)
    assert "no trials yet. it was interrupted before its first trial was stored" in out.lower()
    assert store.resume_command() in out
    code, out = _invoke("trials", run)
    assert code == 0 and "interrupted before its first trial" in out and "--resume" in out
    code, out = _invoke("report", run, "--out", tmp_path / "rep", "-q")
    assert code == 0 and "has no trials yet" in out and "--resume" in out
