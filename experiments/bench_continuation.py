"""Large-data cold VHGP fits with and without the continuation level (issue 25), like with like.

Fits each data set twice in one process and one thread, alternating which goes first: the default
schedule (`VHGP._cold_large`: from N ≥ 2.5 × ``restart_subset`` the subset optimum is solved again
on √(100·N) points before all N, both solves with a 40-pair L-BFGS-B memory, the full-data solve
restarted while a restart gains) and the direct schedule it replaced (the subset optimum straight
to all N, memory 10, no restart: ``CONTINUATION_RATIO`` = ∞, ``LARGE_MAXCOR`` = 10,
``FULL_RESTARTS`` = 0). Prints one JSON line per (data, seed): the CPU seconds and F̂ (``objective_``,
cost units) of both, their difference, and the bound evaluations per data size; then a summary
(how many fits ended higher / equal / lower, the largest loss and gain, total CPU of each).

Data: the proposal bench's function (`bench_models._data`) in D = 2 and 4, and the optimum study's
random problems (`tests/models/test_vhgp_optima.problem`) at ``--sizes``; with ``--run RUN
--weight TERM=W`` (repeatable) also the run's costs reweighted as `varisk reselect --weight` does.

    python experiments/bench_continuation.py [--sizes 300 500] [--seeds 0 1] [--fit-seeds 0]
        [--run results/pendulum-random-500 --weight effort=10 ...]
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np

import varisk_cli.models.vhgp as vhgp_module
from varisk_cli.models.vhgp import VHGP

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
sys.path.insert(0, str(ROOT / "tests" / "models"))


def _datasets(args: argparse.Namespace) -> list[tuple[str, np.ndarray, np.ndarray]]:
    from bench_models import _data
    from test_vhgp_optima import problem

    out: list[tuple[str, np.ndarray, np.ndarray]] = []
    for N in args.sizes:
        for D in (2, 4):
            for s in args.seeds:
                X, y = _data(N, s, D)
                out.append((f"bench_D{D}_N{N}_data{s}", X, y))
        for D in (1, 2, 4):
            for s in args.seeds:
                X, y = problem(N, D, s)
                out.append((f"optimum_problem_D{D}_N{N}_{s}", X, y))
    for w in args.weight:
        X, y = _reweighted(args.run, w)
        out.append((f"run_{w}", X, y))
    return out


def _reweighted(run: Path, weight: str) -> tuple[np.ndarray, np.ndarray]:
    from varisk_cli.factory import make_policy
    from varisk_cli.modelling import unit_box
    from varisk_cli.offline import check_weights, stored_config
    from varisk_cli.selection import reweighted_cost, usable_data
    from varisk_cli.store.run import RunStore

    term, value = weight.split("=")
    store = RunStore.open(run)
    full = check_weights(store, {term: float(value)})
    policy = make_policy(stored_config(store).to_dict()["policy"])
    history = store.history(weights=full)
    theta, y, _ = usable_data(history, None if full is None else reweighted_cost(history, full))
    return unit_box(policy).to_unit(theta), y


def _fit(X: np.ndarray, y: np.ndarray, seed: int, direct: bool) -> dict[str, Any]:
    counts: collections.Counter[int] = collections.Counter()
    bound = vhgp_module.vhgp_bound

    def counted(params: np.ndarray, X_: np.ndarray, *a: Any, **k: Any) -> Any:
        counts[X_.shape[0]] += 1
        return bound(params, X_, *a, **k)

    saved = vhgp_module.CONTINUATION_RATIO, vhgp_module.LARGE_MAXCOR, vhgp_module.FULL_RESTARTS
    setattr(vhgp_module, "vhgp_bound", counted)  # noqa: B010  (a counting wrapper, same signature)
    if direct:
        vhgp_module.CONTINUATION_RATIO, vhgp_module.LARGE_MAXCOR, vhgp_module.FULL_RESTARTS = math.inf, 10, 0
    try:
        t0 = time.process_time()
        model = VHGP(random_state=seed).fit(X, y)
        cpu = time.process_time() - t0
    finally:
        setattr(vhgp_module, "vhgp_bound", bound)  # noqa: B010
        vhgp_module.CONTINUATION_RATIO, vhgp_module.LARGE_MAXCOR, vhgp_module.FULL_RESTARTS = saved
    return {"cpu_seconds": round(cpu, 3), "objective": round(model.objective_, 4),
            "evaluations": {str(k): v for k, v in sorted(counts.items())}}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[300, 500])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="data seeds of the generated sets")
    ap.add_argument("--fit-seeds", type=int, nargs="+", default=[0], help="random_state of the fits")
    ap.add_argument("--run", type=Path, default=None, help="a run whose reweighted costs are fitted too")
    ap.add_argument("--weight", action="append", default=[], help="TERM=W for --run (repeatable)")
    args = ap.parse_args(argv)
    if args.weight and args.run is None:
        ap.error("--weight needs --run")
    diffs, cpu = [], {"continued": 0.0, "direct": 0.0}
    for i, (name, X, y) in enumerate(_datasets(args)):
        for seed in args.fit_seeds:
            order = ["continued", "direct"] if (i + seed) % 2 == 0 else ["direct", "continued"]
            res = {which: _fit(X, y, seed, which == "direct") for which in order}
            d = res["continued"]["objective"] - res["direct"]["objective"]
            diffs.append(d)
            for which in cpu:
                cpu[which] += res[which]["cpu_seconds"]
            print(json.dumps({"data": name, "N": int(X.shape[0]), "D": int(X.shape[1]), "fit_seed": seed,
                              **{f"{k}_{w}": v for w in res for k, v in res[w].items()},
                              "objective_difference": round(d, 4)}), flush=True)
    print(json.dumps({"what": "summary", "fits": len(diffs), "higher": sum(d > 0 for d in diffs),
                      "equal": sum(d == 0 for d in diffs), "lower": sum(d < 0 for d in diffs),
                      "largest_loss": round(min(diffs), 4), "largest_gain": round(max(diffs), 4),
                      "cpu_seconds_continued": round(cpu["continued"], 2),
                      "cpu_seconds_direct": round(cpu["direct"], 2)}), flush=True)


if __name__ == "__main__":
    main()
