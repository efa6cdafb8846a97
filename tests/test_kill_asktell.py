"""ask and tell survive a kill at any instant and each other: crashes injected at the atomic file
commits of a whole external run (in-process), real `varisk ask`/`varisk tell` processes SIGKILLed
at random instants, and two tells, an ask and a reselect at once. Nothing is lost or invented:
every run ends with the store of an undisturbed one, and a trial handed out again after a crash
is the same trial."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from varisk_cli.asktell import ask, tell
from varisk_cli.config import load_config
from varisk_cli.errors import UserError
from varisk_cli.seeding import rng_from_seed
from varisk_cli.store import hdf5
from varisk_cli.store.run import RunStore

import userfuncs
from helpers import TESTS, Crash, assert_same_table, store_snapshot, trials_table, write_config


def _config(folder: Path, random: int = 3, ei: int = 2, repeats: int = 2) -> Path:
    return write_config(
        folder, name="ext", seed=7,
        task={"name": "external", "params": {"terms": ["cost", "energy"]}},
        algorithm={"name": "bo", "model": {"kind": "gp", "restarts": 1}, "starts": 3,
                   "phases": [{"criterion": "random", "trials": random}, {"criterion": "ei", "trials": ei}]},
        evaluation={"kappas": [1.0], "repeats": repeats},
        output={"dir": str(folder / "results")},
    )


def _answer(t: Any) -> dict[str, float]:
    theta = dict(zip(["x"], map(float, t.theta), strict=True))
    return dict(userfuncs.quadratic(theta, rng_from_seed(t.seed)))


def _drive(cfg_path: Path, run: Path, handed: dict[int, tuple[list[float], int]], on_crash: Any = None) -> int:
    """Ask one, tell it, until complete; a Crash (a kill) is followed by a fresh ask, as a script
    that restarts after its process died does. Records every trial handed out; returns crashes."""
    cfg = load_config(cfg_path)
    crashes = 0
    while True:
        try:
            trials, _ = ask(run, 1, cfg=cfg)
            if not trials:
                return crashes
            t = trials[0]
            seen = ([float(v) for v in t.theta], t.seed)
            assert handed.setdefault(t.trial, seen) == seen, f"trial {t.trial} handed out as another trial"
            tell(run, t.trial, terms=_answer(t))
        except Crash:
            crashes += 1
            if on_crash:
                on_crash()
        except UserError as exc:  # a tell whose record was committed before its kill: ask again
            assert "told already" in exc.message, exc.message


class _RandomCrasher:
    """``hdf5._commit`` that raises `Crash` before or after a commit, each with probability ``p``."""

    def __init__(self, real: Any, p: float, seed: int) -> None:
        self.real, self.p, self.rng, self.commits = real, p, np.random.default_rng(seed), 0

    def __call__(self, tmp: Path, final: Path) -> None:
        self.commits += 1
        if self.rng.random() < self.p:
            raise Crash
        self.real(tmp, final)
        if self.rng.random() < self.p:
            raise Crash


@pytest.mark.parametrize("seed", [1, 2])
def test_crashes_at_random_writes_of_ask_and_tell_lose_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                 seed: int) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    handed_ref: dict[int, tuple[list[float], int]] = {}
    _drive(_config(ref), ref / "results" / "ext", handed_ref)
    reference = store_snapshot(ref / "results" / "ext")
    assert reference["status"] == "complete" and len(reference["evaluations"]) == 1

    work = tmp_path / "work"
    work.mkdir()
    run = work / "results" / "ext"
    crasher = _RandomCrasher(hdf5._commit, p=0.15, seed=seed)
    monkeypatch.setattr(hdf5, "_commit", crasher)

    def check() -> None:  # readable after every crash, and its trials are the reference's so far
        if (run / "run.h5").exists():
            n = RunStore.open(run).n_trials
            got, want = trials_table(run), trials_table(ref / "results" / "ext")
            assert_same_table({k: v[:n] for k, v in got.items()}, {k: v[:n] for k, v in want.items()})

    handed: dict[int, tuple[list[float], int]] = {}
    crashes = _drive(_config(work), run, handed, check)
    monkeypatch.setattr(hdf5, "_commit", crasher.real)
    print(f"{crashes} crashes in {crasher.commits} commits")
    assert crashes >= 10, f"only {crashes} crashes in {crasher.commits} commits"
    assert handed == handed_ref  # every trial handed out after a crash was the one before it
    assert store_snapshot(run) == reference
    assert RunStore.open(run).pending_ids() == [] and not any((run / "pending").glob("*.h5"))


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}


def _varisk(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "varisk_cli", *args], env=_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _reply(proc: subprocess.Popen[str]) -> str:
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    return out


@pytest.mark.slow
def test_sigkill_of_ask_and_tell_processes_at_random_instants(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    handed_ref: dict[int, tuple[list[float], int]] = {}
    _drive(_config(ref, 2, 1, 1), ref / "results" / "ext", handed_ref)

    work = tmp_path / "work"
    work.mkdir()
    cfg = _config(work, 2, 1, 1)
    run = work / "results" / "ext"
    rng = np.random.default_rng(3)
    kills = tries = 0
    start = time.monotonic()
    _reply(_varisk("ask", str(cfg), "--json"))
    life = time.monotonic() - start  # how long one varisk process lives on this machine, now
    while True:
        reply = json.loads(_reply(_varisk("ask", str(run), "--json")))
        if reply.get("status") == "complete":
            break
        assert (reply["theta"]["x"], reply["seed"]) == (handed_ref[reply["trial"]][0][0], handed_ref[reply["trial"]][1])
        terms = userfuncs.quadratic(reply["theta"], rng_from_seed(reply["seed"]))
        args = ["tell", str(run), str(reply["trial"]), *(f"--term={k}={v!r}" for k, v in terms.items())]
        # kill this tell (or the ask after it) somewhere in its life: at least 3 kills that landed
        if kills < 3 or (kills < 4 and rng.random() < 0.6):
            victim = _varisk(*args) if rng.random() < 0.7 else _varisk("ask", str(run), "-n", "2")
            time.sleep(float(rng.uniform(0.05, 0.9)) * life)
            victim.send_signal(signal.SIGKILL)
            victim.communicate()
            kills += victim.returncode == -signal.SIGKILL
            tries += 1
            assert tries < 40, "the processes finish before they can be killed"
            RunStore.open(run)  # readable after the kill
            continue  # a script that lost its tell asks again: the same trial if it was not stored
        _reply(_varisk(*args))
    assert kills >= 3
    assert_same_table(trials_table(run), trials_table(ref / "results" / "ext"))
    assert store_snapshot(run)["evaluations"] == store_snapshot(ref / "results" / "ext")["evaluations"]


@pytest.mark.slow
def test_two_tells_an_ask_and_a_reselect_at_once(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    _drive(_config(ref, 4, 1, 1), ref / "results" / "ext", {})

    work = tmp_path / "work"
    work.mkdir()
    cfg = load_config(_config(work, 4, 1, 1))
    run = work / "results" / "ext"
    trials, _ = ask(run, 4, cfg=cfg)
    for t in trials[:2]:  # two costs for the reselect's model
        tell(run, t.trial, terms=_answer(t))
    procs = [_varisk("tell", str(run), str(t.trial), *(f"--term={k}={v!r}" for k, v in _answer(t).items()))
             for t in trials[2:]]
    procs += [_varisk("ask", str(run), "--json"), _varisk("reselect", str(run), "--kappa", "1", "--json")]
    outs = [_reply(p) for p in procs]  # every one succeeds: the writers queue behind the run lock
    assert json.loads(outs[3])["selection"] == 0
    store = RunStore.open(run)
    assert store.n_trials == 4 and 0 in store.selection_ids()
    _drive(_config(work, 4, 1, 1), run, {})
    assert_same_table(trials_table(run), trials_table(ref / "results" / "ext"))
