"""Writers at the same time: `varisk reselect` looping against a run that appends one trial per
shard, and pairs of simultaneous reselects. The run's trials table must equal an undisturbed
run's, no command may fail (exit 1), and every selection must read back under its own id."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from varisk_cli.config import load_config
from varisk_cli.runner import execute
from varisk_cli.store.run import RunStore

from helpers import TESTS, write_config


def _config(folder: Path, sleep: float) -> Path:
    """The rollouts sleep (cheap on CPU), so the run lasts a few seconds while reselects compete."""
    return write_config(
        folder, name="conc", seed=7,
        task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"],
                                           "kwargs": {"sleep": sleep}}},
        algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 24}]},
        output={"dir": str(folder / "results"), "shard_size": 1},
    )


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}


def _varisk(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "varisk_cli", *args], env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _table(run: Path) -> dict[str, np.ndarray]:
    t = RunStore.open(run).trials()
    return {k: v for k, v in t.items() if k not in ("wall_time", "shard")}


@pytest.mark.slow
def test_reselects_against_a_running_run_and_each_other(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    cfg = load_config(_config(ref, 0.0))
    reference = _table(execute(cfg, ref / "results" / "conc").run_dir)

    work = tmp_path / "work"
    work.mkdir()
    run = work / "results" / "conc"
    proc = _varisk("run", str(_config(work, 0.1)), "-q")
    deadline = time.time() + 120
    while time.time() < deadline and not (run / "run.h5").exists():
        time.sleep(0.01)
    results: list[tuple[int, bytes]] = []
    while proc.poll() is None and time.time() < deadline:
        pair = [_varisk("reselect", str(run), "--kappa", k, "--json") for k in ("-1", "1")]
        results += [(p.wait(timeout=120), p.stderr.read() if p.stderr else b"") for p in pair]
    assert proc.wait(timeout=120) == 0, proc.stderr.read() if proc.stderr else ""
    pair = [_varisk("reselect", str(run), "--kappa", "0:1:3") for _ in range(2)]
    results += [(p.wait(timeout=120), p.stderr.read() if p.stderr else b"") for p in pair]

    assert len(results) >= 4
    for rc, err in results:
        assert rc == 0, err.decode()
    final = _table(run)
    for k in reference:
        if reference[k].dtype == object:
            assert list(reference[k]) == list(final[k]), k
        else:
            np.testing.assert_array_equal(reference[k], final[k], err_msg=k)
    store = RunStore.open(run)
    assert store.attrs["status"] == "complete"
    ids = store.selection_ids()
    assert ids == list(range(len(ids)))
    assert len(ids) == len(results)
    for sid in ids:
        sel = store.selection(sid)
        assert int(sel["id"]) == sid and len(np.atleast_1d(sel["kappa"])) >= 1
    assert sorted(p.name for p in (run / "selections").iterdir()) == [f"sel_{i:06d}.h5" for i in ids]


@pytest.mark.slow
def test_two_starts_of_the_same_run_at_once(tmp_path: Path) -> None:
    """One runs, the other is refused with exit 2 naming the writer; the run is complete and whole."""
    cfg = _config(tmp_path, 0.02)
    procs = [_varisk("run", str(cfg), "-q") for _ in range(2)]
    results = sorted((p.wait(timeout=120), p.stderr.read().decode() if p.stderr else "") for p in procs)
    assert [rc for rc, _ in results] == [0, 2], results
    assert "being written by process" in results[1][1] or "already holds a varisk run" in results[1][1], results[1][1]
    store = RunStore.open(tmp_path / "results" / "conc")
    assert store.n_trials == 24 and store.attrs["status"] == "complete"
    assert not (tmp_path / "results" / "conc" / ".lock").exists()
