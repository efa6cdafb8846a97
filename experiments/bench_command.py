"""Benchmark of the `command` task's overhead: seconds per episode against the in-process task.

Runs ``--episodes`` pendulum episodes (θ = [0.5, 1.0], seeds 0..n-1) three ways, in this order:
``inprocess`` (the noisy_pendulum task's ``rollout_seeds``, one episode per call, as a serial run
calls it), ``command`` (the command task running examples/pendulum_sim.py: one python start, one
numpy/scipy/varisk import and one episode per process), and ``command_bare`` (tests/fake_sim.py,
which imports nothing heavy: the cost of a process start plus the JSON exchange). Prints one JSON
line per way: {"how", "episodes", "wall_per_episode", "cpu_per_episode"}, where cpu counts this
process and its children (``os.times``), so a command's own CPU is included.

    python experiments/bench_command.py [--episodes 20]

The command's episodes equal the in-process ones (checked here too; tests/tasks/test_command_task.py
checks whole runs).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from varisk_cli.factory import TaskSpec, build_task

REPO = Path(__file__).resolve().parent.parent
POLICY = json.dumps({"kind": "bang_bang", "bounds": {"t1": [0.0, 1.5], "t2": [0.0, 1.5]}, "settings": {}})


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _time(spec: TaskSpec, n: int) -> tuple[float, float, list[float]]:
    task = build_task(spec)
    theta = np.array([[0.5, 1.0]])
    costs = []
    w0, c0 = time.perf_counter(), _cpu()
    for s in range(n):
        (r,) = task.rollout_seeds(theta, [s], [s])
        costs.append(sum(r.terms.values()))
    return (time.perf_counter() - w0) / n, (_cpu() - c0) / n, costs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    n = ap.parse_args().episodes
    cmd = {"argv": [sys.executable, str(REPO / "examples" / "pendulum_sim.py")], "terms": ["angle", "effort"],
           "timeout": 120.0, "cwd": str(REPO), "horizon": 3.5}
    bare = {"argv": [sys.executable, str(REPO / "tests" / "fake_sim.py")], "terms": ["cost"], "timeout": 120.0,
            "cwd": str(REPO), "horizon": None}
    scalar = json.dumps({"kind": "scalar", "bounds": {"x": [0.0, 1.0]}, "settings": {}})
    runs = {
        "inprocess": TaskSpec("noisy_pendulum", json.dumps({"tau_mean": 4.0, "tau_sd": 0.3}), POLICY),
        "command": TaskSpec("command", json.dumps(cmd), POLICY),
    }
    costs = {}
    for how, spec in runs.items():
        wall, cpu, costs[how] = _time(spec, n)
        print(json.dumps({"how": how, "episodes": n, "wall_per_episode": round(wall, 4), "cpu_per_episode": round(cpu, 4)}))
    assert costs["inprocess"] == costs["command"], "the command's episodes differ from the in-process ones"
    task = build_task(TaskSpec("command", json.dumps(bare), scalar))
    w0, c0 = time.perf_counter(), _cpu()
    for s in range(n):
        task.rollout_seeds(np.array([[0.5]]), [s], [s])
    print(json.dumps({"how": "command_bare", "episodes": n, "wall_per_episode": round((time.perf_counter() - w0) / n, 4),
                      "cpu_per_episode": round((_cpu() - c0) / n, 4)}))


if __name__ == "__main__":
    main()
