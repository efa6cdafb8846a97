"""CLI messages (issue 14.6): markup never eats brackets, the resume hint is the exact command,
a resume with nothing left says so, `tasks` shows parameters, `ls` tells falls from errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app

from helpers import write_config

runner = CliRunner()


def test_errors_keep_their_brackets(tmp_path: Path) -> None:
    cfg = write_config(tmp_path)
    res = runner.invoke(app, ["run", str(cfg), "name=[bold]x"])
    assert res.exit_code == 2 and "[bold]x" in res.output and "Traceback" not in res.output


def test_interrupt_prints_the_exact_resume_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import varisk_cli.runner

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(varisk_cli.runner, "execute", interrupted)
    cfg = write_config(tmp_path)
    res = runner.invoke(app, ["run", str(cfg), "seed=3", "algorithm.phases.0.trials=4", "--workers", "2"])
    assert res.exit_code == 130
    assert f"varisk run {cfg} seed=3 algorithm.phases.0.trials=4 --workers 2 --resume" in " ".join(res.output.split())


def test_resume_of_a_complete_run_has_nothing_to_do(tmp_path: Path) -> None:
    cfg = write_config(tmp_path)
    assert runner.invoke(app, ["run", str(cfg), "-q"]).exit_code == 0
    res = runner.invoke(app, ["run", str(cfg), "--resume"])
    assert res.exit_code == 0 and "already complete" in res.output and "nothing to do" in res.output
    assert "resumed after" not in res.output


def test_tasks_table_shows_parameters() -> None:
    res = runner.invoke(app, ["tasks"])
    assert res.exit_code == 0 and "tau_mean=4.0" in res.output and "noise_scale=1.0" in res.output


def test_ls_counts_failed_episodes_and_errors_apart(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, task={"name": "python", "params": {"function": "userfuncs:flaky"}},
                       algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 12}]})
    assert runner.invoke(app, ["run", str(cfg), "-q"]).exit_code == 0
    res = runner.invoke(app, ["ls", str(tmp_path / "results"), "--json"])
    row = json.loads(res.output)["runs"][0]
    assert row["errors"] == row["failed"] > 0 and row["failed_episodes"] == 0
    res = runner.invoke(app, ["ls", str(tmp_path / "results")])
    assert "failed episodes" in res.output and "errors" in res.output


def test_shell_completion_is_offered() -> None:
    res = runner.invoke(app, ["--help"])
    assert "--install-completion" in res.output
