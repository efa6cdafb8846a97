"""The end of a run (final model, the algorithm's pick, CB selections, their evaluation) survives a
crash at any instant: `--resume` finishes exactly the missing steps and the whole store equals an
uninterrupted run's. Crashes are injected at every atomic file commit (in-process, before and
after the rename), and real processes are SIGKILLed at random instants of the end phase."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from varisk_cli.config import load_config
from varisk_cli.runner import execute
from varisk_cli.store import hdf5
from varisk_cli.store.run import RunStore

from helpers import TESTS, CommitCrasher, Crash, store_snapshot, write_config


def _config(folder: Path, sleep: float = 0.0, repeats: int = 6) -> Path:
    return write_config(
        folder, name="end", seed=5,
        task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"],
                                           "kwargs": {"sleep": sleep}}},
        algorithm={"name": "bo", "model": {"kind": "gp", "restarts": 1}, "starts": 3,
                   "phases": [{"criterion": "random", "trials": 6}]},
        evaluation={"kappas": [1.0], "repeats": repeats},
        output={"dir": str(folder / "results"), "shard_size": 2},
    )


def test_a_crash_at_every_end_of_run_write_is_finished_by_resume(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    cfg = load_config(_config(ref))
    real_commit = hdf5._commit
    crasher = CommitCrasher(real_commit)
    calls = crasher.calls
    monkeypatch.setattr(hdf5, "_commit", crasher.counting)
    execute(cfg, ref / "results" / "end")
    reference = store_snapshot(ref / "results" / "end")
    assert reference["status"] == "complete" and len(reference["evaluations"]) == 1
    assert set(reference["end_steps"]) == {"model", "final", "selection", "evaluation"}
    n_loop = 1 + 2 * 3  # the empty index, then (shard, index) per shard of 2 trials
    end_commits = len(calls) - n_loop
    assert end_commits >= 7

    # The run up to the end of its trials loop, once; every crash below starts from a copy of it.
    template = tmp_path / "template"
    template.mkdir()
    tcfg = load_config(_config(template))

    monkeypatch.setattr(hdf5, "_commit", crasher.at(n_loop + 1, "before"))
    with pytest.raises(Crash):
        execute(tcfg, template / "results" / "end")
    # A crash right after commit k leaves the disk as a crash right before commit k + 1 does, so
    # "before" every commit plus "after" the last one covers every instant between writes.
    for k, when in [*((k, "before") for k in range(end_commits)), (end_commits - 1, "after")]:
        work = tmp_path / f"c{k}{when}"
        shutil.copytree(template, work)
        run = work / "results" / "end"
        monkeypatch.setattr(hdf5, "_commit", crasher.at(k + 2, when))  # commit 1 is the resume's index rebuild
        with pytest.raises(Crash):
            execute(tcfg, run, resume=True)
        monkeypatch.setattr(hdf5, "_commit", real_commit)
        RunStore.open(run)  # readable after the crash
        execute(tcfg, run, resume=True)
        assert store_snapshot(run) == reference, f"crash {when} end-of-run commit {k} ({calls[n_loop + k].name})"


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}


def _varisk(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "varisk_cli", *args], env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _all_trials_indexed(run: Path, n: int) -> bool:
    try:
        return RunStore.open(run).n_trials >= n
    except Exception:
        return False


@pytest.mark.slow
def test_sigkill_at_random_instants_of_the_end_of_run(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    proc = _varisk("run", str(_config(ref, sleep=0.01, repeats=40)), "-q")
    run = ref / "results" / "end"
    while proc.poll() is None and not _all_trials_indexed(run, 6):
        time.sleep(0.01)
    t0 = time.time()
    assert proc.wait(timeout=120) == 0, proc.stderr.read() if proc.stderr else ""
    end_phase = time.time() - t0
    reference = store_snapshot(run)

    rng = np.random.default_rng(12)
    landed: list[dict[str, Any]] = []
    for i in range(2):  # every instant between writes is covered in-process above; these are real kills
        work = tmp_path / f"k{i}"
        work.mkdir()
        cfg = _config(work, sleep=0.01, repeats=40)
        run = work / "results" / "end"
        proc = _varisk("run", str(cfg), "-q")
        while proc.poll() is None and not _all_trials_indexed(run, 6):
            time.sleep(0.01)
        time.sleep(float(rng.uniform(0.0, end_phase)))
        proc.send_signal(signal.SIGKILL)
        killed = proc.wait() == -signal.SIGKILL
        steps = RunStore.open(run).end_steps()
        landed.append({"killed": killed, "steps": sorted(steps)})
        resumed = _varisk("run", str(cfg), "-q", "--resume")
        assert resumed.wait(timeout=120) == 0, resumed.stderr.read() if resumed.stderr else ""
        assert store_snapshot(run) == reference, landed[-1]
    print(f"end phase {end_phase:.2f} s; kills landed after steps: {landed}")
    assert sum(x["killed"] for x in landed) >= 1


@pytest.mark.slow
def test_ctrl_c_during_the_evaluation_stops_after_a_batch(tmp_path: Path) -> None:
    cfg = _config(tmp_path, sleep=0.05, repeats=48)  # 48 rollouts of 0.05 s: 2.4 s of evaluation
    run = tmp_path / "results" / "end"
    proc = _varisk("run", str(cfg), "-q")
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        try:
            if "selection" in RunStore.open(run).end_steps():
                break
        except Exception:
            pass
        time.sleep(0.02)
    time.sleep(0.2)
    t0 = time.time()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    stopped_in = time.time() - t0
    assert stopped_in < 16 * 0.05 + 2.0, f"took {stopped_in:.1f} s to stop"  # at most one batch of 16 rollouts
    store = RunStore.open(run)
    assert "evaluation" not in store.end_steps() and store.attrs["status"] == "running"
    resumed = _varisk("run", str(cfg), "-q", "--resume")
    assert resumed.wait(timeout=120) == 0
    assert RunStore.open(run).attrs["status"] == "complete" and len(RunStore.open(run).evaluation_ids()) == 1
