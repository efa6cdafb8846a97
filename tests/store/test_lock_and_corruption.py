"""One writer per run; stale locks are taken over; corrupt files are recognised, not crashed on."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from varisk_cli.config import load_config
from varisk_cli.errors import UserError
from varisk_cli.runner import execute, run_dir_for
from varisk_cli.store.lock import RunLock
from varisk_cli.store.run import RunStore

from helpers import write_config


def test_live_lock_blocks_a_second_writer(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (run / ".lock").write_text(json.dumps({"pid": sleeper.pid, "host": socket.gethostname(), "since": 0}))
        before = (run / "run.h5").read_bytes()
        with pytest.raises(UserError, match=f"being written by process {sleeper.pid}"):
            execute(cfg, run, resume=True)
        assert (run / "run.h5").read_bytes() == before
    finally:
        sleeper.kill()
        sleeper.wait()


def test_stale_lock_of_a_dead_process_is_taken_over(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (run / ".lock").write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(), "since": 0}))
    execute(cfg, run, resume=True)
    assert not (run / ".lock").exists()


def test_lock_is_exclusive_within_a_process(tmp_path: Path) -> None:
    with RunLock(tmp_path / ".lock"):
        info = json.loads((tmp_path / ".lock").read_text())
        assert info["pid"] == os.getpid()
        with pytest.raises(UserError):
            RunLock(tmp_path / ".lock").acquire()
    assert not (tmp_path / ".lock").exists()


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
    with pytest.raises(UserError, match="not a readable varisk run"):
        RunStore.open(run)


def test_opening_a_missing_path(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="does not exist"):
        RunStore.open(tmp_path / "nope")
