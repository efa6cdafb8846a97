"""One writer per run; stale locks are taken over; corrupt files are recognised, not crashed on."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from varisk_cli.config import load_config
from varisk_cli.errors import UserError
from varisk_cli.runner import execute, run_dir_for
from varisk_cli.store.lock import RunLock
from varisk_cli.store.run import RunStore

from helpers import write_config

_HOLDER = """
import sys, time
from pathlib import Path
from varisk_cli.store.lock import RunLock
lock = RunLock(Path(sys.argv[1]), command="test holder").acquire()
print("held", flush=True)
time.sleep(float(sys.argv[2]))
lock.release()
"""


def _hold(path: Path, seconds: float) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(path), str(seconds)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
    return proc


def test_live_lock_blocks_a_second_writer(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    holder = _hold(run / ".lock", 30)
    try:
        before = (run / "run.h5").read_bytes()
        with pytest.raises(UserError, match=f"being written by process {holder.pid}.*delete {run / '.lock'}"):
            execute(cfg, run, resume=True)
        assert (run / "run.h5").read_bytes() == before
    finally:
        holder.kill()
        holder.wait()


def test_a_second_writer_waits_for_the_first(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    holder = _hold(run / ".lock", 0.5)
    try:
        execute(cfg, run, resume=True, wait=30)
        assert holder.wait(timeout=30) == 0
    finally:
        holder.kill()
    assert not (run / ".lock").exists()


def test_a_killed_holder_leaves_no_lock(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    holder = _hold(run / ".lock", 30)
    holder.kill()
    holder.wait()
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    assert any(f"stale lock {run / '.lock'} of process {holder.pid}" in n for n in notes), notes
    assert not (run / ".lock").exists()


def _lock_file(run: Path, pid: int, since: float) -> None:
    (run / ".lock").write_text(json.dumps({"pid": pid, "host": socket.gethostname(), "since": since}))


def test_stale_lock_of_a_dead_process_is_taken_over(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    _lock_file(run, dead.pid, 0)
    notes: list[str] = []
    execute(cfg, run, resume=True, note=notes.append)
    assert any("that writer is gone" in n for n in notes)
    assert not (run / ".lock").exists()


def test_a_lock_naming_a_live_unrelated_process_is_taken_over(tmp_path: Path) -> None:
    """The pid is alive but its process started after the lock was written: pid reuse."""
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        _lock_file(run, sleeper.pid, time.time() - 3600)
        execute(cfg, run, resume=True)
        assert not (run / ".lock").exists()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_lock_of_a_live_process_older_than_it_is_respected(tmp_path: Path) -> None:
    """A writer of a varisk without flock: alive, started before it wrote the lock."""
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        time.sleep(0.2)
        _lock_file(run, sleeper.pid, time.time() + 5)
        with pytest.raises(UserError, match=f"process {sleeper.pid}"):
            execute(cfg, run, resume=True)
    finally:
        sleeper.kill()
        sleeper.wait()


@pytest.mark.parametrize("leftover", ["lock", "lock+tmp", "killed --force"])
def test_a_start_killed_before_its_first_index_is_recoverable(tmp_path: Path, leftover: str) -> None:
    cfg = load_config(write_config(tmp_path))
    run = run_dir_for(cfg)
    (run / "shards").mkdir(parents=True)
    _lock_file(run, 999_999_999, 0)
    if leftover == "lock+tmp":
        (run / "run.h5.tmp").write_bytes(b"\x89HDF half")
    if leftover == "killed --force":  # --force moves the old run aside, run.h5 last, then deletes it
        (run / ".trash-4242" / "shards").mkdir(parents=True)
        (run / ".trash-4242" / "shards" / "shard_000000.h5").write_bytes(b"old")
        (run / ".trash-4242" / "run.h5").write_bytes(b"old")
    with pytest.raises(UserError, match=r"no run to resume.*leftovers"):
        execute(cfg, run, resume=True)
    execute(cfg, run)
    assert RunStore.open(run).n_trials == 6
    assert not (run / "run.h5.tmp").exists() and not (run / ".trash-4242").exists()


def test_lock_is_exclusive_within_a_process(tmp_path: Path) -> None:
    with RunLock(tmp_path / ".lock"):
        info = json.loads((tmp_path / ".lock").read_text())
        assert info["pid"] == os.getpid()
        with pytest.raises(UserError):
            RunLock(tmp_path / ".lock").acquire()
    assert not (tmp_path / ".lock").exists()


_SLOW_WRITER = """
import fcntl, json, os, socket, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT, 0o644)
fcntl.flock(fd, fcntl.LOCK_EX)
print("flocked", flush=True)
time.sleep(0.3)
os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "since": time.time(),
                          "command": "slow writer"}).encode())
time.sleep(30)
"""


def test_a_refusal_names_a_holder_that_has_just_locked(tmp_path: Path) -> None:
    """The window between a holder's flock and its info (CI saw "another process") is waited out."""
    path = tmp_path / ".lock"
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "flocked"
        with pytest.raises(UserError, match=f"being written by process {proc.pid} .*slow writer"):
            RunLock(path).acquire()
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("damage", ["truncate", "garbage", "missing", "foreign"])
def test_not_a_run_or_corrupt_index(tmp_path: Path, damage: str) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    idx = run / "run.h5"
    if damage == "truncate":
        idx.write_bytes(idx.read_bytes()[:300])
    elif damage == "garbage":
        idx.write_bytes(b"\x00" * 1000)
    elif damage == "missing":
        idx.unlink()
    else:
        import h5py

        idx.unlink()
        with h5py.File(idx, "w") as f:
            f.attrs["hello"] = 1
    # a run with shards (and run.json) is repairable: the message names `varisk repair`
    expected = "not a readable varisk run" if damage == "foreign" else "is damaged.*varisk repair"
    with pytest.raises(UserError, match=expected):
        RunStore.open(run)
    (run / "run.json").unlink()
    for shard in (run / "shards").iterdir():
        shard.unlink()
    with pytest.raises(UserError, match="not a readable varisk run"):
        RunStore.open(run)


def test_opening_a_missing_path(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="does not exist"):
        RunStore.open(tmp_path / "nope")
