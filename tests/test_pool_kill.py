"""`kill -9` of `varisk run --workers N` leaves no process behind (issue 26, item 6): the pool's
workers and the resource tracker end when the parent dies."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from varisk_cli.store.run import RunStore

from helpers import TESTS, write_config


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (from /proc: pid → parent pid)."""
    parent: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parent[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {p for p, pp in parent.items() if pp in frontier} - out
        out |= frontier
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_no_pool_worker_survives_a_kill_9_of_the_run(tmp_path: Path) -> None:
    cfg = write_config(
        tmp_path, name="pool", seed=1,
        task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"],
                                           "kwargs": {"sleep": 0.3}}},
        algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 200}]},
        output={"dir": str(tmp_path / "results"), "shard_size": 2},
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "varisk_cli", "run", str(cfg), "--workers", "2", "-q"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    run = tmp_path / "results" / "pool"
    deadline = time.time() + 120
    children: set[int] = set()
    while time.time() < deadline:
        children = _descendants(proc.pid)
        try:
            if len(children) >= 3 and RunStore.open(run).n_trials >= 2:  # 2 workers + the resource tracker
                break
        except Exception:
            pass
        time.sleep(0.1)
    assert len(children) >= 3, children
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.time() + 20
    while time.time() < deadline and any(_alive(p) for p in children):
        time.sleep(0.1)
    left = sorted(p for p in children if _alive(p))
    for p in left:  # do not leak them into the rest of the suite either
        os.kill(p, signal.SIGKILL)
    assert left == [], f"{len(left)} processes outlived the parent"
