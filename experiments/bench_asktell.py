"""Benchmark of ask/tell's overhead: CPU seconds of an external run driven in process (one
`Run.ask`, one `Run.tell` per trial) against `varisk run` of the same config with a `python` task
computing the same costs from the same seeds (tests/userfuncs.py:quadratic).

Both runs are bo with a GP (2 restarts), 5 random + ``--ei`` EI trials and 2 evaluation rollouts;
the script checks their trials tables are equal and prints one JSON line:
{"trials", "run_cpu", "ask_cpu", "tell_cpu", "ask_ms", "tell_ms"} (CPU of this process,
`time.process_time`; run single-threaded: OMP_NUM_THREADS=1).

    OMP_NUM_THREADS=1 python experiments/bench_asktell.py [--ei 15] [--out /tmp/bench_asktell]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

from varisk_cli.api import external_run  # noqa: E402
from varisk_cli.config import load_config  # noqa: E402
from varisk_cli.runner import execute  # noqa: E402
from varisk_cli.seeding import rng_from_seed  # noqa: E402
from varisk_cli.store.run import RunStore  # noqa: E402

import userfuncs  # noqa: E402


def _config(folder: Path, name: str, task: dict[str, Any], ei: int) -> Path:
    d = {"name": name, "seed": 1, "task": task, "policy": {"kind": "scalar", "bounds": {"x": [0.0, 1.0]}},
         "algorithm": {"name": "bo", "model": {"kind": "gp", "restarts": 2}, "starts": 8,
                       "phases": [{"criterion": "random", "trials": 5}, {"criterion": "ei", "trials": ei}]},
         "evaluation": {"kappas": [0.0], "repeats": 2}, "output": {"dir": str(folder / "results")}}
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ei", type=int, default=15)
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_asktell"))
    args = ap.parse_args()
    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    terms = ["cost", "energy"]
    t0 = time.process_time()
    py = _config(args.out, "py", {"name": "python", "params": {"function": "userfuncs:quadratic", "terms": terms}}, args.ei)
    execute(load_config(py), args.out / "results" / "py")
    run_cpu = time.process_time() - t0
    run = external_run(_config(args.out, "ext", {"name": "external", "params": {"terms": terms}}, args.ei))
    ask_cpu = tell_cpu = 0.0
    n = 0
    while True:
        t0 = time.process_time()
        trials = run.ask()
        ask_cpu += time.process_time() - t0
        if not trials:
            break
        t = trials[0]
        answer = userfuncs.quadratic(t["theta"], rng_from_seed(t["seed"]))
        t0 = time.process_time()
        run.tell(t["trial"], terms=answer)
        tell_cpu += time.process_time() - t0
        n += 1
    a, b = RunStore.open(args.out / "results" / "ext").trials(), RunStore.open(args.out / "results" / "py").trials()
    for k in ("theta", "cost", "terms", "seed", "criterion"):
        assert np.array_equal(a[k], b[k]) if a[k].dtype != object else list(a[k]) == list(b[k]), k
    print(json.dumps({"trials": n, "run_cpu": round(run_cpu, 3), "ask_cpu": round(ask_cpu, 3),
                      "tell_cpu": round(tell_cpu, 3), "ask_ms": round(1000 * ask_cpu / n, 1),
                      "tell_ms": round(1000 * tell_cpu / n, 1)}))


if __name__ == "__main__":
    main()
