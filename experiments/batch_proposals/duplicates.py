"""Duplicate θ within a batch, and regret, per batch lie: a small before/after sample (issue: batch lies).

For each problem, lie and seed: one VBO run as `run.py` makes it (8 random + 24 EI trials, q = 4,
3 VHGP restarts, 10 criterion starts) with ``algorithm.batch_lie`` given, and

* duplicates: members of an EI batch whose unit-space θ lies within 1e-3 (Euclidean) of an
  earlier member of the same batch, counted over the run's EI decisions;
* regret at N = 32: the true CB(κ) regret of the CB(κ) selections, mean over the problem's κ
  (the same selection and truth as `run.py`).

Usage (prints one line per run, then the totals)::

    nice -n 10 python experiments/batch_proposals/duplicates.py --lies mean,max --seeds 3 --out /tmp/dups
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import CHEAP, N0, N_EI, PROBLEMS, ROOT, reference

from varisk_cli.config import load_config
from varisk_cli.factory import build_task, make_policy, task_spec
from varisk_cli.modelling import unit_box
from varisk_cli.offline import model_settings
from varisk_cli.runner import execute
from varisk_cli.seeding import selection_rng
from varisk_cli.selection import reselect
from varisk_cli.store.run import RunStore

TOL = 1e-3


def duplicates(theta_unit: np.ndarray, decisions: np.ndarray, phases: np.ndarray) -> tuple[int, int, int]:
    """(duplicate members, EI decisions with a duplicate, EI decisions) of a run's learning trials."""
    dup = bad = n = 0
    for d in sorted(set(decisions[phases == 1].tolist())):
        U = theta_unit[decisions == d]
        n += 1
        k = sum(1 for j in range(1, len(U)) if np.min(np.linalg.norm(U[:j] - U[j], axis=1)) < TOL)
        dup += k
        bad += k > 0
    return dup, bad, n


def run_one(problem: str, lie: str, q: int, seed: int, out: Path) -> dict[str, Any]:
    spec = PROBLEMS[problem]
    cfg = load_config(ROOT / spec["config"], [f"seed={seed}", f"algorithm.batch={q}", f"algorithm.batch_lie={lie}",
                                              f"algorithm.phases.0.trials={N0}", f"algorithm.phases.1.trials={N_EI}",
                                              *CHEAP])
    run_dir = out / problem / lie / f"seed_{seed}"
    t0 = time.process_time()
    execute(cfg, run_dir, force=run_dir.exists())
    cpu = time.process_time() - t0
    store = RunStore.open(run_dir)
    policy = make_policy(cfg.to_dict()["policy"])
    tr = store.trials()
    U = unit_box(policy).to_unit(np.asarray(tr["theta"], dtype=float))  # the learning trials
    dup, bad, n = duplicates(U, np.asarray(tr["decision"]), np.asarray(tr["phase"]))
    task = build_task(task_spec(cfg))
    ref, kappas, n_all = reference(problem), list(spec["kappas"]), N0 + N_EI
    snap = store.latest_snapshot(before=n_all + 1)
    sels = reselect(store.history(upto=n_all), policy, model_settings=model_settings(cfg),
                    snapshot=None if snap is None else snap[1], kappas=kappas, rng=selection_rng(seed, n_all), starts=25)
    assert sels is not None, "too few usable trials to select"
    truth: Any = task.truth  # the synthetic tasks' (mean, sd) of the cost at θ
    mean, sd = truth(np.array([s.theta for s in sels]))
    regret = float(np.mean([m + k * s - ref[f"{k:g}"] for k, m, s in zip(kappas, mean, sd, strict=True)]))
    return {"problem": problem, "lie": lie, "seed": seed, "dup_members": dup, "dup_decisions": bad,
            "ei_decisions": n, "regret32": regret, "cpu_s": cpu}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lies", default="mean,max")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--q", type=int, default=4)
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    ap.add_argument("--out", type=Path, default=Path("/tmp/batch_duplicates"))
    args = ap.parse_args()
    rows = []
    for problem in args.problems.split(","):
        for lie in args.lies.split(","):
            for seed in range(args.seeds):
                r = run_one(problem, lie, args.q, seed, args.out)
                rows.append(r)
                print(json.dumps(r), flush=True)
    for problem in args.problems.split(","):
        for lie in args.lies.split(","):
            rs = [r for r in rows if r["problem"] == problem and r["lie"] == lie]
            per_seed = ", ".join(f"{r['regret32']:.4f}" for r in rs)
            print(f"{problem} lie={lie} q={args.q}: duplicate members {sum(r['dup_members'] for r in rs)}, EI decisions "
                  f"with a duplicate {sum(r['dup_decisions'] for r in rs)}/{sum(r['ei_decisions'] for r in rs)}, "
                  f"regret@32 mean over seeds {np.mean([r['regret32'] for r in rs]):.4f} "
                  f"(per seed {per_seed})")


if __name__ == "__main__":
    main()
