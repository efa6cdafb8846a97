"""A run's own end-of-run results depend on its seed and the step alone (issue 26, item 3): a
`varisk reselect` racing the run, or a `varisk reselect`/`varisk evaluate` on an interrupted run
before its `--resume`, leaves the run's end-of-run selections and evaluation equal to an
undisturbed run's."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from varisk_cli.config import load_config
from varisk_cli.executors import SerialExecutor
from varisk_cli.offline import evaluate_selection, reselect_run
from varisk_cli.runner import execute
from varisk_cli.store import hdf5
from varisk_cli.store.run import RunStore

from helpers import TESTS, CommitCrasher, Crash, write_config


def _config(folder: Path, sleep: float = 0.0) -> Path:
    return write_config(
        folder, name="own", seed=11,
        task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"],
                                           "kwargs": {"sleep": sleep}}},
        algorithm={"name": "bo", "model": {"kind": "gp", "restarts": 1}, "starts": 3,
                   "phases": [{"criterion": "random", "trials": 8}]},
        evaluation={"kappas": [-2.0, 2.0], "repeats": 3},
        output={"dir": str(folder / "results"), "shard_size": 1},
    )


def _own(run: Path) -> dict[str, Any]:
    """The run's end-of-run records (the step markers' selections and evaluation), ids and times left out."""
    store = RunStore.open(run)
    steps = store.end_steps()

    def nan_free(x: Any) -> Any:  # NaN != NaN would make equal records compare unequal
        if isinstance(x, list):
            return [nan_free(v) for v in x]
        return "NaN" if isinstance(x, float) and x != x else x

    def plain(d: dict[str, Any]) -> dict[str, Any]:
        return {k: nan_free(np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()
                if k not in ("id", "created", "selection")}

    out = {step: plain(store.selection(int(steps[step]))) for step in ("final", "selection")}
    out["evaluation"] = plain(store.evaluation(int(steps["evaluation"])))
    out["trials"] = store.trials()["cost"].tolist()
    return out


def test_commands_on_an_interrupted_run_do_not_move_its_end_of_run_results(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    reference = _own(execute(load_config(_config(ref)), ref / "results" / "own").run_dir)

    work = tmp_path / "work"
    work.mkdir()
    cfg = load_config(_config(work))
    run = work / "results" / "own"
    crasher = CommitCrasher(hdf5._commit)
    monkeypatch.setattr(hdf5, "_commit", crasher.at(1 + 2 * 8 + 1, "before"))  # the end-of-run model's commit
    with pytest.raises(Crash):
        execute(cfg, run)
    monkeypatch.setattr(hdf5, "_commit", crasher.real_commit)
    store = RunStore.open(run)
    for kappa in (-1.0, 0.5, 3.0):
        sid = reselect_run(store, kappas=[kappa])
    evaluate_selection(store, sid, repeats=2, executor=SerialExecutor())
    execute(cfg, run, resume=True)
    assert _own(run) == reference
    assert len(RunStore.open(run).selection_ids()) == 3 + 2 and len(RunStore.open(run).evaluation_ids()) == 2


@pytest.mark.slow
def test_a_reselect_racing_the_run_does_not_move_its_end_of_run_results(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    reference = _own(execute(load_config(_config(ref)), ref / "results" / "own").run_dir)

    work = tmp_path / "work"
    work.mkdir()
    run = work / "results" / "own"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "varisk_cli", "run", str(_config(work, sleep=0.15)), "-q"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    raced = 0
    while proc.poll() is None and time.time() < deadline:
        if (run / "run.h5").exists() and RunStore.open(run).n_trials >= 2:
            rc = subprocess.run([sys.executable, "-m", "varisk_cli", "reselect", str(run), "--kappa", "1", "--json"],
                                env=env, capture_output=True, timeout=120).returncode
            raced += rc == 0
        else:
            time.sleep(0.05)
    assert proc.wait(timeout=120) == 0, proc.stderr.read() if proc.stderr else ""
    assert raced >= 1
    assert _own(run) == reference
    shutil.rmtree(work)
