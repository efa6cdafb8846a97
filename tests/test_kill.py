"""SIGKILL a real `varisk run` at several instants: the run stays readable, finished trials are
intact, and `--resume` ends with the trials table of an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from varisk_cli.store.run import RunStore

from helpers import TESTS, write_config

KILL_AFTER_SHARDS = [1, 3, 6, 9, 12]


def _config(tmp: Path) -> Path:
    return write_config(
        tmp, name="kill", seed=4,
        task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"],
                                           "kwargs": {"sleep": 0.01}}},
        algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 17},
                                                {"criterion": "random", "trials": 13}]},
        output={"dir": str(tmp / "results"), "shard_size": 2},
    )


def _varisk(*args: str) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, "-m", "varisk_cli", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _table(run: Path) -> dict[str, np.ndarray]:
    t = RunStore.open(run).trials()
    return {k: v for k, v in t.items() if k not in ("wall_time", "shard")}


def _rows_equal(a: dict[str, np.ndarray], b: dict[str, np.ndarray], n: int) -> None:
    for k in a:
        if a[k].dtype == object:
            assert list(a[k][:n]) == list(b[k][:n]), k
        else:
            np.testing.assert_array_equal(a[k][:n], b[k][:n], err_msg=k)


@pytest.mark.slow
def test_sigkill_then_resume(tmp_path: Path) -> None:
    ref_dir = tmp_path / "ref"
    ref_dir.mkdir()
    proc = _varisk("run", str(_config(ref_dir)), "-q")
    assert proc.wait(timeout=120) == 0, proc.stderr.read() if proc.stderr else ""
    reference = _table(ref_dir / "results" / "kill")
    assert len(reference["trial"]) == 30

    rng = np.random.default_rng(0)
    for k in KILL_AFTER_SHARDS:
        work = tmp_path / f"k{k}"
        work.mkdir()
        cfg = _config(work)
        run = work / "results" / "kill"
        proc = _varisk("run", str(cfg), "-q")
        deadline = time.time() + 60
        while time.time() < deadline and proc.poll() is None:
            if len(list((run / "shards").glob("shard_*.h5"))) >= k:
                break
            time.sleep(0.002)
        time.sleep(float(rng.uniform(0.0, 0.02)))
        proc.send_signal(signal.SIGKILL)
        assert proc.wait() == -signal.SIGKILL, "the run finished before it could be killed"
        store = RunStore.open(run)  # readable after the kill
        n = store.n_trials
        assert 0 <= n < 30
        _rows_equal(reference, _table(run), n)
        for i in range(n):
            assert "noise" not in store.rollout(i)  # every finished rollout's group opens
        recovered, _notes = store.rebuild_index()  # what `--resume` starts from
        assert recovered >= n
        _rows_equal(reference, _table(run), recovered)
        print(f"kill after {k} shard(s): index had {n} trials, shards held {recovered}")
        resumed = _varisk("run", str(cfg), "-q", "--resume")
        assert resumed.wait(timeout=120) == 0, resumed.stderr.read() if resumed.stderr else ""
        final = _table(run)
        assert len(final["trial"]) == 30
        _rows_equal(reference, final, 30)


@pytest.mark.slow
def test_ctrl_c_exits_130_and_the_run_resumes(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    run = tmp_path / "results" / "kill"
    proc = _varisk("run", str(cfg), "-q")
    deadline = time.time() + 60
    while time.time() < deadline and len(list((run / "shards").glob("shard_*.h5"))) < 3:
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    assert proc.stderr is not None and b"--resume" in proc.stderr.read()
    assert not (run / ".lock").exists()
    resumed = _varisk("run", str(cfg), "-q", "--resume")
    assert resumed.wait(timeout=120) == 0
    assert RunStore.open(run).n_trials == 30
