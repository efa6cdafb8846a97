"""Benchmark of one criterion search (Alg. 1/2 step b) at N = 200: the screened search vs the old multi-start.

On a VHGP fitted (2 restarts) to N points of x ~ U[0, 1]^D, f = sin(3x0) + cos(2x1) (+ 0.5·x2² − x3
for D = 4), noise sd 0.05 + 0.5·x0² (the data of `bench_models.py`), times, in one process and one
thread, `modelling.optimize_criterion` (issue 25: 512 quasi-random points, the data and points near
the best valued in one call, 4 SLSQP runs) against the search it replaced (`optim.optimize`, 25 SLSQP
starts chosen from a screened pool of 500 + the data), for EI (ξ = 0, 1) and CB (κ = ±1, −2),
``--reps`` seeds each. Prints one JSON line per (D, criterion, search): median CPU seconds, the
evaluations of the single-point objective, and in how many seeds each search reached the best value
either found (``at_best``); then a summary per search. Goal: ≤ 0.05 s per EI/CB search at N = 200.

    python experiments/bench_search.py [--n 200] [--dims 2 4] [--reps 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np

from varisk_cli.modelling import (
    check_criterion,
    criterion_objective,
    criterion_params,
    criterion_values,
    optimize_criterion,
)
from varisk_cli.models import VHGP
from varisk_cli.optim import optimize
from varisk_cli.policies.scalar import Scalar

CRITERIA = [("ei", {"xi": 0.0}), ("ei", {"xi": 1.0}), ("cb", {"kappa": 1.0}), ("cb", {"kappa": -1.0}),
            ("cb", {"kappa": -2.0})]


def _data(N: int, D: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(N, D))
    f = np.sin(3 * X[:, 0]) + np.cos(2 * X[:, 1]) + (0.5 * X[:, 2] ** 2 - X[:, 3] if D > 2 else 0.0)
    return X, f + (0.05 + 0.5 * X[:, 0] ** 2) * rng.normal(size=N)


def _old(name, model, params, X, seed):  # type: ignore[no-untyped-def]
    maximize = check_criterion(name).sense == "max"
    res = optimize(criterion_objective(name, model, params), np.zeros(X.shape[1]), np.ones(X.shape[1]),
                   starts=25, rng=np.random.default_rng(seed), maximize=maximize, x0=X,
                   batch_fun=lambda U: criterion_values(name, model, params, U))
    return res.f, res.n_evals


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--dims", type=int, nargs="+", default=[2, 4])
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args(argv)
    totals: dict[str, list[float]] = {"screened": [], "multistart25": []}
    for D in args.dims:
        X, y = _data(args.n, D)
        model = VHGP(restarts=2, random_state=0).fit(X, y)
        policy = Scalar({f"x{i}": [0.0, 1.0] for i in range(D)})
        for name, kw in CRITERIA:
            params = criterion_params(name, model, X, **kw)
            maximize = check_criterion(name).sense == "max"
            found: dict[str, list[float]] = {"screened": [], "multistart25": []}
            cpu: dict[str, list[float]] = {"screened": [], "multistart25": []}
            evals: dict[str, list[int]] = {"screened": [], "multistart25": []}
            for seed in range(args.reps):
                for search in ("multistart25", "screened") if seed % 2 else ("screened", "multistart25"):
                    t = time.process_time()
                    if search == "screened":
                        _, v = optimize_criterion(name, model, params, policy, starts=4,
                                                  rng=np.random.default_rng(seed), candidates=X)
                        n = -1
                    else:
                        v, n = _old(name, model, params, X, seed)
                    cpu[search].append(time.process_time() - t)
                    found[search].append(v)
                    evals[search].append(n)
            best = max(max(v) for v in found.values()) if maximize else min(min(v) for v in found.values())
            for search in found:
                totals[search] += cpu[search]
                print(json.dumps({"N": args.n, "D": D, "criterion": name, **kw, "search": search,
                                  "cpu_seconds_median": round(statistics.median(cpu[search]), 4),
                                  "at_best": int(sum(abs(v - best) <= 1e-6 * max(1.0, abs(best))
                                                     for v in found[search])), "reps": args.reps,
                                  **({"n_evals_median": statistics.median(evals[search])}
                                     if search == "multistart25" else {})}), flush=True)
    for search, ts in totals.items():
        print(json.dumps({"what": "summary", "search": search, "N": args.n, "searches": len(ts),
                          "cpu_seconds_median": round(statistics.median(ts), 4),
                          "cpu_seconds_max": round(max(ts), 4), "goal_seconds": 0.05}), flush=True)


if __name__ == "__main__":
    main()
