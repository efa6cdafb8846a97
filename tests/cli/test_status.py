"""A run reads `running` only while a live process holds its lock (issue 27, point 1): after
kill -9 every reader (ls, show, report, the API, diff) says `interrupted` and gives the command
that resumes it; a stored `waiting` (an external run between asks) is shown as stored."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

from typer.testing import CliRunner

from varisk_cli.api import open_run
from varisk_cli.cli.app import app
from varisk_cli.report.data import trial_summary
from varisk_cli.store import hdf5
from varisk_cli.store.lock import RunLock, run_lock_held
from varisk_cli.store.run import RunStore

from helpers import TESTS, write_config

runner = CliRunner()


def _json(*args: str) -> dict:
    res = runner.invoke(app, [*args, "--json"])
    assert res.exit_code == 0, res.output
    return dict(json.loads(res.output))


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}


def test_killed_run_reads_interrupted_with_its_resume_command(tmp_path: Path) -> None:
    cfg = write_config(
        tmp_path, name="slow",
        task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"],
                                           "kwargs": {"sleep": 0.05}}},
        algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 40}]},
        output={"dir": str(tmp_path / "results"), "shard_size": 1},
    )
    run = tmp_path / "results" / "slow"
    proc = subprocess.Popen([sys.executable, "-m", "varisk_cli", "run", str(cfg), "seed=3", "-q"], env=_env(),
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline and not list((run / "shards").glob("shard_*.h5")):
        time.sleep(0.01)
    try:
        assert proc.poll() is None, "the run ended before it could be looked at"
        listed = _json("ls", str(tmp_path / "results"))["runs"]
        assert [r["status"] for r in listed] == ["running"] and "resume" not in listed[0]
        assert open_run(run).status == "running"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert (run / ".lock").exists()  # the killed writer's lock file stays; nobody holds its flock
    assert RunStore.open(run).attrs["status"] == "running"  # what is stored ...

    shown = _json("show", str(run))  # ... and what every reader shows
    assert shown["status"] == "interrupted"
    assert _json("ls", str(tmp_path / "results"))["runs"][0]["status"] == "interrupted"
    assert open_run(run).status == "interrupted"
    assert trial_summary(RunStore.open(run))["status"] == "interrupted"
    rep = runner.invoke(app, ["report", str(run), "--out", str(tmp_path / "rep")])
    assert rep.exit_code == 0 and "interrupted (no process is writing it): continue with varisk run" in rep.output
    assert "continue with" in (tmp_path / "rep" / "index.html").read_text()
    assert _json("diff", str(run), str(run))["runs"][0]["status"] == "interrupted"
    res = runner.invoke(app, ["ls", str(tmp_path / "results")])
    assert res.exit_code == 0 and "interrupted" in res.output and "continue with: varisk run" in res.output

    argv = shlex.split(shown["resume"])
    assert argv[:3] == ["varisk", "run", str(cfg)] and "seed=3" in argv and argv[-1] == "--resume"
    done = subprocess.run([sys.executable, "-m", "varisk_cli", *argv[1:], "-q"], env=_env(), cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert _json("show", str(run))["status"] == "complete"
    assert RunStore.open(run).n_trials == 40


def test_waiting_stays_waiting_and_a_held_lock_reads_running(tmp_path: Path) -> None:
    cfg = write_config(tmp_path)
    assert runner.invoke(app, ["run", str(cfg), "-q"]).exit_code == 0
    run = tmp_path / "results" / "t"
    hdf5.set_attrs(run / "run.h5", {"status": "waiting"})
    assert _json("show", str(run))["status"] == "waiting"
    hdf5.set_attrs(run / "run.h5", {"status": "running"})
    assert not run_lock_held(run / ".lock")
    assert RunStore.open(run).status() == "interrupted"
    with RunLock(run / ".lock"):
        assert run_lock_held(run / ".lock")
        assert RunStore.open(run).status() == "running"
    assert not (run / ".lock").exists() and not run_lock_held(run / ".lock")


def test_a_probe_never_turns_a_writer_away(tmp_path: Path) -> None:
    """A reader's probe holds a shared flock for an instant: a writer that tries in that instant
    sees the stale file of a dead writer and retries instead of refusing."""
    import fcntl
    import socket
    import threading

    lock = tmp_path / ".lock"
    lock.write_text(json.dumps({"pid": 2 ** 22 + 12345, "host": socket.gethostname(), "since": 0.0, "command": "x"}))
    fd = os.open(lock, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_SH)
    timer = threading.Timer(0.3, lambda: fcntl.flock(fd, fcntl.LOCK_UN))
    timer.start()
    try:
        with RunLock(lock, wait=0.0) as held:
            assert held.held
    finally:
        timer.join()
        os.close(fd)


def test_the_resume_command_works_from_any_folder(tmp_path: Path) -> None:
    """A run started with a relative config path and the config's relative output folder: the
    resume command it shows names both absolutely, so it runs from another folder."""
    start, elsewhere = tmp_path / "lab", tmp_path / "elsewhere"
    start.mkdir()
    elsewhere.mkdir()
    cfg = write_config(start, output={"dir": "results"})
    res = subprocess.run([sys.executable, "-m", "varisk_cli", "run", cfg.name, "seed=2", "-q"], env=_env(), cwd=start,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    run = start / "results" / "t"
    argv = shlex.split(RunStore.open(run).resume_command())
    assert argv[2] == str(cfg.resolve()) and argv[argv.index("--out") + 1] == str(run.resolve()) and "seed=2" in argv
    done = subprocess.run([sys.executable, "-m", "varisk_cli", *argv[1:]], env=_env(), cwd=elsewhere,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert not any(elsewhere.iterdir())  # nothing made where it was resumed from
    assert RunStore.open(run).status() == "complete"
