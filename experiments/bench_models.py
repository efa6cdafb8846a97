"""Benchmark of the cost models: fit and prediction times of the VHGP and the GP.

Data: x ~ U[0, 1]^4, f = sin(3x0) + cos(2x1) + 0.5·x2² - x3, noise sd 0.05 + 0.5·x0².
Prints one JSON line per measurement:
    {"model", "N", "D", "what", "seconds", "cpu_seconds", ...}
where ``what`` is "fit_single" (VHGP, one start, no restarts), "fit_restarts" (10 restarts),
"predict" (moments with gradients at 1000 query points).

With ``--proposal`` it instead times one VBO proposal (Alg. 2 steps a-b) at N = 50 and 200: refit
the VHGP with a warm start from the fit on the first N - 1 points and ``--proposal-restarts``
random restarts, then maximise EI (eq. 4.20, 45 Gauss-Hermite nodes) with 25 starts of
`varisk_cli.optim.optimize`; "fit", "ei" and "proposal" (their sum) lines are printed.

    python experiments/bench_models.py [--sizes 25 50 100] [--restarts 10] [--blas-threads 1]
    python experiments/bench_models.py --proposal [--proposal-restarts 10]

``--blas-threads`` (default 1) sets OPENBLAS_NUM_THREADS/OMP_NUM_THREADS/MKL_NUM_THREADS before
numpy loads: the models' matrices are at most 1000×1000, where BLAS threads help little and, on a
shared machine, spinning threads slow every LAPACK call by an order of magnitude. Pass 0 to leave
the environment alone (varisk's own default then applies: VARISK_BLAS_THREADS, else 1).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def _data(N: int, seed: int = 0):
    import numpy as np

    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(N, 4))
    f = np.sin(3 * X[:, 0]) + np.cos(2 * X[:, 1]) + 0.5 * X[:, 2] ** 2 - X[:, 3]
    return X, f + (0.05 + 0.5 * X[:, 0] ** 2) * rng.normal(size=N)


def _emit(**fields: object) -> None:
    print(json.dumps(fields), flush=True)


class _Clock:
    """Wall and process-CPU seconds since construction. With one BLAS thread the CPU time is what
    the wall time would be on an idle core, so it stays comparable on a shared, loaded machine."""

    def __init__(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def read(self) -> dict[str, float]:
        return {
            "seconds": round(time.perf_counter() - self.wall, 4),
            "cpu_seconds": round(time.process_time() - self.cpu, 4),
        }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[25, 50, 100, 200, 500, 1000])
    parser.add_argument("--restarts", type=int, default=10)
    parser.add_argument("--blas-threads", type=int, default=1)
    parser.add_argument("--skip-gp", action="store_true", help="only the VHGP")
    parser.add_argument("--proposal", action="store_true", help="time VBO proposals at N = 50, 200")
    parser.add_argument("--proposal-restarts", type=int, default=10)
    args = parser.parse_args(argv)
    if args.blas_threads > 0:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)

    import numpy as np

    from varisk_cli.models import GP, VHGP

    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    if args.proposal:
        _proposals(args.proposal_restarts, threads)
        return
    Xq = np.random.default_rng(1).uniform(size=(1000, 4))
    for N in args.sizes:
        X, y = _data(N)
        t = _Clock()
        single = VHGP(restarts=0).fit(X, y)
        _emit(model="vhgp", N=N, D=4, what="fit_single", **t.read(),
              bound=round(single.bound_, 3), blas_threads=threads)
        t = _Clock()
        multi = VHGP(restarts=args.restarts, random_state=0).fit(X, y)
        _emit(model="vhgp", N=N, D=4, what="fit_restarts", restarts=args.restarts,
              **t.read(), bound=round(multi.bound_, 3), blas_threads=threads)
        t = _Clock()
        multi.moments(Xq, grad=True)
        _emit(model="vhgp", N=N, D=4, what="predict", M=len(Xq), **t.read(),
              blas_threads=threads)
        if args.skip_gp:
            continue
        t = _Clock()
        gp = GP(restarts=args.restarts, random_state=0).fit(X, y)
        _emit(model="gp", N=N, D=4, what="fit_restarts", restarts=args.restarts,
              **t.read(), log_posterior=round(gp.log_posterior_, 3),
              blas_threads=threads)
        t = _Clock()
        gp.moments(Xq, grad=True)
        _emit(model="gp", N=N, D=4, what="predict", M=len(Xq), **t.read(),
              blas_threads=threads)


def _proposals(restarts: int, threads: str) -> None:
    import numpy as np

    from varisk_cli.criteria import expected_improvement
    from varisk_cli.models import VHGP
    from varisk_cli.optim import optimize

    for N in (50, 200):
        X, y = _data(N)
        previous = VHGP(restarts=restarts, random_state=0).fit(X[:-1], y[:-1]).state()
        rng = np.random.default_rng(0)
        total = _Clock()
        fit = _Clock()
        model = VHGP(restarts=restarts, random_state=rng).fit(X, y, warm_start=previous)
        fit_time = fit.read()
        ei_clock = _Clock()
        mu_best = float(np.min(model.moments(X).mean))

        def ei(u: np.ndarray, model: VHGP = model, mu_best: float = mu_best) -> tuple[float, np.ndarray]:
            v, g = expected_improvement(model.moments(u[None, :], grad=True), mu_best)
            assert g is not None
            return float(v[0]), g[0]

        def ei_batch(U: np.ndarray, model: VHGP = model, mu_best: float = mu_best) -> np.ndarray:
            return expected_improvement(model.moments(U), mu_best)[0]

        res = optimize(ei, np.zeros(4), np.ones(4), starts=25, rng=rng, maximize=True, batch_fun=ei_batch, x0=X)
        ei_time, total_time = ei_clock.read(), total.read()
        common = {"model": "vhgp", "N": N, "D": 4, "restarts": restarts, "blas_threads": threads}
        _emit(what="proposal_fit", **fit_time, **common)
        _emit(what="proposal_ei", **ei_time, ei_evals=res.n_evals, **common)
        _emit(what="proposal", **total_time, **common)


if __name__ == "__main__":
    sys.exit(main())
