"""Optimum quality of the default VHGP fit (issue 13): on seeded random heteroscedastic problems the
default schedule (informed + default start, screened restarts) must reach the best F̂ of 30 random
starts each solved in full, less 0.1 nats, in at least 95 % of the cases.

The full set (54 problems, N ∈ {20, 50, 200}, D ∈ {1, 2, 4}) is a benchmark (about 20 CPU-minutes
before issue 25's faster bound, about 3 since, most of it the 30-start references at N = 200):
``pytest tests/models/test_vhgp_optima.py -m benchmark -s`` prints the count. The default test
command runs one N = 20 problem per D. Measured with these functions (2026-12-15, 643 s on the
2-core machine): 52/54 — 24/24 at N = 20, 20/21 at N = 50, 8/9 at N = 200; the misses N=50 D=1 seed
6 (−6.476 vs −5.704: an optimum with a short noise length-scale that 1 of the 30 random starts
reaches, none of the informed ones) and N=200 D=1 seed 0 (65.576 vs 65.915). Before the large-data
polish (`VHGP.polish`: the best capped full-data solve solved on to convergence) it was 51/54, N=200
D=4 seed 1 ending at −161.476 vs −161.039 in a solve stopped at ``refine_evals``; polished,
−161.047.

Issue 25 (large-data cold fits on one subset, `VHGP._cold_large`, and the B⁻¹ form of the bound;
2026-12-24, 493 s on the loaded 2-core machine): 53/54 — 24/24, 20/21 (the same N = 50 miss),
9/9 at N = 200 (the N = 200 fits 5.9 s CPU for the nine; the previous schedule, 8/9 against the
same references, 20.3 s). Three of the nine had stopped 0.15-0.3 nats short before the full-data
solve's tolerance was tightened below 1000 points.

Issue 25, second pass (large-data fits from N ≥ 250 first solved on √(100·N) points, `VHGP._continue`,
and the full-data solve with a 40-pair L-BFGS-B memory; 2026-12-24, 139 s): 53/54 again, the same
N = 50 miss; the nine N = 200 fits within −0.008 to +0.012 nats of the previous schedule's. With the
full-data solve's restarts (`VHGP._cold_large`): 53/54 again, 82 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from varisk_cli.models.vhgp import VHGP

#: (N, problems per D): 12 + 12 at N = 20, 50 and 3 at N = 200, for each D ∈ {1, 2, 4}.
SET = ((20, 8), (50, 7), (200, 3))
DIMS = (1, 2, 4)
TOL = 0.1


def problem(N: int, D: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random smooth mean (3 random cosines) and a log noise sd linear in θ, spanning a factor
    e^{1..3} over the box, around 0.05-0.3 of the mean's range."""
    rng = np.random.default_rng([N, D, seed])
    X = rng.uniform(size=(N, D))
    freq = rng.normal(0.0, 4.0, size=(3, D))
    phase = rng.uniform(0, 2 * math.pi, 3)
    f = np.cos(X @ freq.T + phase).sum(axis=1)
    slope = rng.normal(size=D)
    slope *= rng.uniform(1.0, 3.0) / max(np.abs(slope).sum(), 1e-9)
    log_sd = math.log(rng.uniform(0.05, 0.3)) + (X - 0.5) @ slope
    return X, f + np.exp(log_sd) * rng.normal(size=N)


def reference(X: np.ndarray, y: np.ndarray, seed: int, starts: int = 30) -> float:
    """Best F̂ (cost units) of ``starts`` random starts, each solved in full on all the data."""
    model = VHGP(restarts=0)
    N, D = X.shape
    z = (y - y.mean()) / y.std()
    rng = np.random.default_rng(seed)
    best = math.inf
    for _ in range(starts):
        _, f = model._solve(model._random_start(rng, N, D), X, z, model.max_evals)
        best = min(best, f)
    return -best - N * math.log(y.std())


def _count(cases: list[tuple[int, int, int]]) -> tuple[int, list[str]]:
    hits, lines = 0, []
    for N, D, seed in cases:
        X, y = problem(N, D, seed)
        fit = VHGP().fit(X, y).objective_
        ref = reference(X, y, seed)
        ok = fit >= ref - TOL
        hits += ok
        lines.append(f"N={N:3d} D={D} seed={seed}: default {fit:10.3f}  best-of-30 {ref:10.3f}  "
                     f"{'ok' if ok else 'MISS'}")
    return hits, lines


def _cases(sizes: tuple[tuple[int, int], ...]) -> list[tuple[int, int, int]]:
    return [(N, D, s) for N, k in sizes for D in DIMS for s in range(k)]


def test_default_fit_reaches_best_of_30_on_small_problems(capsys: pytest.CaptureFixture[str]) -> None:
    cases = _cases(((20, 1),))
    hits, lines = _count(cases)
    with capsys.disabled():
        print(f"\nVHGP default fit within {TOL} nats of best-of-30: {hits}/{len(cases)}")
    assert hits == len(cases), "\n".join(lines)


@pytest.mark.benchmark
def test_default_fit_reaches_best_of_30_in_95_percent(capsys: pytest.CaptureFixture[str]) -> None:
    cases = _cases(SET)
    assert len(cases) >= 50
    hits, lines = _count(cases)
    with capsys.disabled():
        print("\n" + "\n".join(lines))
        print(f"VHGP default fit within {TOL} nats of best-of-30: {hits}/{len(cases)}")
    assert hits >= math.ceil(0.95 * len(cases)), "\n".join(lines)
