"""Benchmark of the cost models: fit and prediction times of the VHGP and the GP.

Data: x ~ U[0, 1]^4, f = sin(3x0) + cos(2x1) + 0.5·x2² - x3, noise sd 0.05 + 0.5·x0² (``--dims 2``:
x ~ U[0, 1]^2, f = sin(3x0) + cos(2x1), the same noise).
Prints one JSON line per measurement:
    {"model", "N", "D", "what", "seconds", "cpu_seconds", ...}
where ``what`` is "fit_single" (VHGP, one start, no restarts), "fit_restarts" (10 restarts),
"predict" (moments with gradients at 1000 query points).

With ``--proposal`` it instead times one VBO proposal (Alg. 2 steps a-b) at N = 50, 200 and 500
(``--proposal-sizes``): refit the VHGP warm-started from its fit on the first N - 1 points (the
VBO loop's situation; ``restarts`` = 10 as in the configs, which a warm-started refit does not run,
see `VHGP.fit`), then maximise EI (eq. 4.20, 45 Gauss-Hermite nodes) as VBO does, with
`varisk_cli.optim.optimize_screened` (512 screened points, 4 SLSQP runs). With ``--vs-botorch``
(needs ``pip install -e ".[bench]"``, a CPU torch suffices) BoTorch's standard proposal runs on
the same data in the same process, interleaved with ours (``--reps`` times, alternating which goes first, after one untimed warm-up of each):
SingleTaskGP + fit_gpytorch_mll + LogExpectedImprovement, optimize_acqf with 25 restarts / 512
raw samples, one torch thread. With ``--cold`` each repetition also times a cold proposal: the VHGP
fitted from scratch (``restarts`` = 10, no warm start: the first proposal of a run, or any refit
that does not continue the previous one) and the same EI search; BoTorch refits cold every
proposal, so its one time is the reference for both. ``--dims 2 4`` runs every N on the 2-D and on
the 4-D data. A "proposal_summary" line per (D, N) gives the median CPU and wall
seconds of both (``vhgp_cold_*`` for the cold proposals), their ratios (ours / BoTorch's:
``ratio`` warm, ``ratio_cold``), and each model's held-out NLPD (nats/point) on
1000 fresh points of the same heteroscedastic function (the VHGP's under its Gauss–Hermite mixture
predictive, eq. 4.8; BoTorch's Gaussian posterior with observation noise).

    python experiments/bench_models.py [--sizes 25 50 100] [--restarts 10] [--blas-threads 1]
    python experiments/bench_models.py --proposal [--vs-botorch] [--reps 3] [--proposal-sizes 50 200 500]
        [--dims 2 4] [--cold]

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


def _data(N: int, seed: int = 0, D: int = 4):
    """The bench function in D = 4 (module docstring), or its first two terms in D = 2:
    f = sin(3x0) + cos(2x1), the same noise sd 0.05 + 0.5·x0²."""
    import numpy as np

    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(N, D))
    f = np.sin(3 * X[:, 0]) + np.cos(2 * X[:, 1])
    if D == 4:
        f = f + 0.5 * X[:, 2] ** 2 - X[:, 3]
    elif D != 2:
        raise SystemExit(f"--dims takes 2 or 4, got {D}")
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
    parser.add_argument("--skip-single", action="store_true", help="no fit_single (one start) lines")
    parser.add_argument("--proposal", action="store_true", help="time VBO proposals at --proposal-sizes")
    parser.add_argument("--proposal-restarts", type=int, default=10)
    parser.add_argument("--proposal-sizes", type=int, nargs="+", default=[50, 200, 500])
    parser.add_argument("--reps", type=int, default=3, help="interleaved repetitions per N (median)")
    parser.add_argument("--dims", type=int, nargs="+", default=[4], help="data dimensions (2 and/or 4)")
    parser.add_argument("--cold", action="store_true", help="also time cold-fit proposals")
    parser.add_argument("--vs-botorch", action="store_true",
                        help="time BoTorch's proposal in the same run (needs botorch installed)")
    args = parser.parse_args(argv)
    if args.blas_threads > 0:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)

    import numpy as np

    from varisk_cli.models import GP, VHGP

    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    if args.proposal:
        for D in args.dims:
            _proposals(args.proposal_restarts, threads, args.proposal_sizes, args.reps, args.vs_botorch,
                       D, args.cold)
        return
    Xq = np.random.default_rng(1).uniform(size=(1000, 4))
    for N in args.sizes:
        X, y = _data(N)
        if not args.skip_single:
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


def _vbo_proposal(X, y, previous, restarts: int, seed: int):
    """One VBO proposal (Alg. 2 steps a-b): warm-started VHGP refit, then EI searched as VBO searches
    it (`optim.optimize_screened`: 512 screened points, the data, 4 SLSQP runs)."""
    import numpy as np

    from varisk_cli.criteria import expected_improvement
    from varisk_cli.models import VHGP
    from varisk_cli.optim import optimize_screened

    rng = np.random.default_rng(seed)
    fit = _Clock()
    model = VHGP(restarts=restarts, random_state=rng).fit(X, y, warm_start=previous)
    fit_time = fit.read()
    ei_clock = _Clock()
    mu_best = float(np.min(model.moments(X).mean))

    def ei(u: np.ndarray) -> tuple[float, np.ndarray]:
        v, g = expected_improvement(model.moments(u[None, :], grad=True), mu_best)
        assert g is not None
        return float(v[0]), g[0]

    def ei_batch(U: np.ndarray) -> np.ndarray:
        return expected_improvement(model.moments(U), mu_best)[0]

    res = optimize_screened(ei, ei_batch, np.zeros(X.shape[1]), np.ones(X.shape[1]), rng=rng,
                            maximize=True, x0=X)
    return model, fit_time, ei_clock.read(), res.n_evals


def _botorch_proposal(X, y, seed: int):
    """BoTorch's standard proposal: SingleTaskGP + fit_gpytorch_mll + LogEI, 25 restarts / 512 raw
    samples (costs negated: BoTorch maximises)."""
    import torch
    from botorch.acquisition import LogExpectedImprovement
    from botorch.fit import fit_gpytorch_mll
    from botorch.models import SingleTaskGP
    from botorch.models.transforms import Standardize
    from botorch.optim import optimize_acqf
    from gpytorch.mlls import ExactMarginalLogLikelihood

    torch.manual_seed(seed)
    tX = torch.tensor(X, dtype=torch.float64)
    tY = -torch.tensor(y, dtype=torch.float64)[:, None]
    fit = _Clock()
    gp = SingleTaskGP(tX, tY, outcome_transform=Standardize(m=1))
    fit_gpytorch_mll(ExactMarginalLogLikelihood(gp.likelihood, gp))
    fit_time = fit.read()
    acq_clock = _Clock()
    bounds = torch.stack([torch.zeros(X.shape[1]), torch.ones(X.shape[1])]).to(torch.float64)
    optimize_acqf(LogExpectedImprovement(gp, best_f=tY.max()), bounds=bounds, q=1, num_restarts=25,
                  raw_samples=512)
    return gp, fit_time, acq_clock.read()


def _nlpd_vhgp(model, Xt, yt) -> float:
    from varisk_cli.models.predictive import log_density

    return float(-log_density(model.moments(Xt), yt).mean())


def _nlpd_botorch(gp, Xt, yt) -> float:
    import math

    import numpy as np
    import torch

    with torch.no_grad():
        post = gp.posterior(torch.tensor(Xt, dtype=torch.float64), observation_noise=True)
        m = -post.mean.numpy().ravel()
        v = post.variance.numpy().ravel()
    return float(0.5 * np.mean(np.log(2 * math.pi * v) + (yt - m) ** 2 / v))


def _proposals(restarts: int, threads: str, sizes: list[int], reps: int, vs_botorch: bool, D: int = 4,
               cold: bool = False) -> None:
    import numpy as np

    from varisk_cli.models import VHGP

    if vs_botorch:
        import torch

        torch.set_num_threads(1)
    # Warm-up (imports, first-call overheads of both libraries), not timed.
    Xw, yw = _data(20, seed=2, D=D)
    _vbo_proposal(Xw, yw, None, 0, seed=0)
    if vs_botorch:
        _botorch_proposal(Xw, yw, seed=0)
    for N in sizes:
        X, y = _data(N, D=D)
        Xt, yt = _data(1000, seed=1, D=D)
        previous = VHGP(restarts=restarts, random_state=0).fit(X[:-1], y[:-1]).state()
        common = {"N": N, "D": D, "restarts": restarts, "blas_threads": threads}
        times: dict[str, list[float]] = {"vhgp": [], "vhgp_cold": [], "botorch": []}
        walls: dict[str, list[float]] = {"vhgp": [], "vhgp_cold": [], "botorch": []}
        for rep in range(reps):
            order = ["vhgp", "botorch"] + (["vhgp_cold"] if cold else [])
            if rep % 2 == 1:
                order.reverse()
            for which in order:
                if which == "vhgp_cold":
                    cold_model, fit_t, ei_t, n_evals = _vbo_proposal(X, y, None, restarts, seed=rep)
                    times["vhgp_cold"].append(fit_t["cpu_seconds"] + ei_t["cpu_seconds"])
                    walls["vhgp_cold"].append(fit_t["seconds"] + ei_t["seconds"])
                    _emit(model="vhgp", what="proposal_fit_cold", rep=rep, **fit_t,
                          objective=round(cold_model.objective_, 3), **common)
                    _emit(model="vhgp", what="proposal_ei_cold", rep=rep, **ei_t, ei_evals=n_evals, **common)
                elif which == "vhgp":
                    model, fit_t, ei_t, n_evals = _vbo_proposal(X, y, previous, restarts, seed=rep)
                    times["vhgp"].append(fit_t["cpu_seconds"] + ei_t["cpu_seconds"])
                    walls["vhgp"].append(fit_t["seconds"] + ei_t["seconds"])
                    _emit(model="vhgp", what="proposal_fit", rep=rep, **fit_t, objective=round(model.objective_, 3),
                          **common)
                    _emit(model="vhgp", what="proposal_ei", rep=rep, **ei_t, ei_evals=n_evals, **common)
                elif vs_botorch:
                    gp, fit_t, acq_t = _botorch_proposal(X, y, seed=rep)
                    times["botorch"].append(fit_t["cpu_seconds"] + acq_t["cpu_seconds"])
                    walls["botorch"].append(fit_t["seconds"] + acq_t["seconds"])
                    _emit(model="botorch", what="proposal_fit", rep=rep, **fit_t, **common)
                    _emit(model="botorch", what="proposal_acq", rep=rep, **acq_t, **common)
        line = {"what": "proposal_summary", **common,
                "vhgp_cpu_seconds": round(float(np.median(times["vhgp"])), 4),
                "vhgp_seconds": round(float(np.median(walls["vhgp"])), 4),
                "vhgp_nlpd": round(_nlpd_vhgp(model, Xt, yt), 4)}
        if cold:
            line["vhgp_cold_cpu_seconds"] = round(float(np.median(times["vhgp_cold"])), 4)
            line["vhgp_cold_seconds"] = round(float(np.median(walls["vhgp_cold"])), 4)
            line["vhgp_cold_nlpd"] = round(_nlpd_vhgp(cold_model, Xt, yt), 4)
        if vs_botorch:
            line["botorch_cpu_seconds"] = round(float(np.median(times["botorch"])), 4)
            line["botorch_seconds"] = round(float(np.median(walls["botorch"])), 4)
            line["ratio"] = round(line["vhgp_cpu_seconds"] / line["botorch_cpu_seconds"], 3)
            line["ratio_wall"] = round(line["vhgp_seconds"] / line["botorch_seconds"], 3)
            if cold:
                line["ratio_cold"] = round(line["vhgp_cold_cpu_seconds"] / line["botorch_cpu_seconds"], 3)
            line["botorch_nlpd"] = round(_nlpd_botorch(gp, Xt, yt), 4)
        _emit(**line)


if __name__ == "__main__":
    sys.exit(main())
