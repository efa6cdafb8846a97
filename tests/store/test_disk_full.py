"""A full disk (issue 26, item 4): any write of the store that fails with ENOSPC ends the command
with exit 1 and one line naming the file and the remedy; the store stays readable (only a
temporary file was being written, and it is deleted) and `--resume` ends equal to an undisturbed
run. Faults are injected into the writer's file object; one test fills a real 1 MiB tmpfs."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.config import load_config
from varisk_cli.runner import execute
from varisk_cli.store import hdf5
from varisk_cli.store.run import RunStore

from helpers import TESTS, store_snapshot, write_config


def _config(folder: Path, out: Path | None = None, trials: int = 6) -> Path:
    return write_config(
        folder, name="full", seed=2,
        task={"name": "synthetic_two_minima"},
        algorithm={"name": "bo", "model": {"kind": "gp", "restarts": 1}, "starts": 3,
                   "phases": [{"criterion": "random", "trials": trials}]},
        evaluation={"kappas": [0.0], "repeats": 40},
        output={"dir": str(out or folder / "results"), "shard_size": 2},
    )


def _full_when(monkeypatch: pytest.MonkeyPatch, pattern: str, nth: int, after: int) -> None:
    """The ``nth`` file written whose name holds ``pattern`` fails with ENOSPC after ``after`` bytes."""
    real_init, real_write = hdf5._Sink.__init__, hdf5._Sink.write
    opened: list[Any] = []

    def init(self: Any, path: Path, mode: str) -> None:
        real_init(self, path, mode)
        if pattern in path.name:
            opened.append(self)
        self.budget = after if len(opened) == nth and opened[-1] is self else None

    def write(self: Any, data: Any) -> int:
        if self.budget is not None:
            self.budget -= len(memoryview(data).cast("B"))
            if self.budget < 0 and self.error is None:
                self.error = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(self, data)

    monkeypatch.setattr(hdf5._Sink, "__init__", init)
    monkeypatch.setattr(hdf5._Sink, "write", write)


@pytest.mark.parametrize("pattern, nth, after", [("eval_", 1, 20_000), ("shard_000001", 1, 0), ("run.h5", 3, 0)])
def test_a_full_disk_is_one_line_exit_1_and_resume_is_equal(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            pattern: str, nth: int, after: int) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    reference = store_snapshot(execute(load_config(_config(ref)), ref / "results" / "full").run_dir)
    work = tmp_path / "work"
    work.mkdir()
    cfg_path = _config(work)
    run = work / "results" / "full"
    _full_when(monkeypatch, pattern, nth, after)
    res = CliRunner().invoke(app, ["run", str(cfg_path), "-q"])
    assert res.exit_code == 1, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "no space left on device while writing" in lines[0] and "--resume" in lines[0], res.output
    assert pattern.removesuffix("_") in lines[0], lines
    assert not list(run.rglob("*.tmp"))
    RunStore.open(run)  # readable
    monkeypatch.undo()
    res = CliRunner().invoke(app, ["run", str(cfg_path), "-q", "--resume"])
    assert res.exit_code == 0, res.output
    assert store_snapshot(run) == reference


def _yaml(path: Path) -> dict[str, Any]:
    import yaml

    return dict(yaml.safe_load(path.read_text()))


def _can_mount() -> bool:
    if shutil.which("unshare") is None:
        return False
    return subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
                          capture_output=True).returncode == 0


@pytest.mark.slow
@pytest.mark.skipif(sys.platform != "linux" or not _can_mount(), reason="needs unshare and a user namespace tmpfs")
def test_a_real_full_tmpfs(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    ref.mkdir()
    reference = store_snapshot(execute(load_config(_config(ref, trials=40)), ref / "results" / "full").run_dir)
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    saved = tmp_path / "saved"
    cfg_path = _config(tmp_path, out=mnt, trials=40)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    script = (f"mount -t tmpfs -o size=256k tmpfs {mnt} && {sys.executable} -m varisk_cli run {cfg_path} -q; "
              f"echo rc=$?; cp -a {mnt}/full {saved}")
    res = subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert "rc=1" in res.stdout, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "no space left on device while writing" in lines[0], res.stderr
    assert not list(saved.rglob("*.tmp"))
    n = RunStore.open(saved).n_trials
    assert 0 < n < 40
    cfg = load_config(cfg_path)
    execute(cfg, saved, resume=True)
    assert store_snapshot(saved) == reference
