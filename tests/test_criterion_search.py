"""The screened criterion search finds the criterion's optimum at least as well as the old multi-start.

`modelling.optimize_criterion` values 512 quasi-random points, the data and points near the best
of them in one vectorised call and runs SLSQP from the 4 best (`optim.optimize_screened`); before
issue 25 it ran 25 SLSQP starts (`optim.optimize` with its screen, the thesis' multi-start). On
fixed 1-D and 2-D problems with several local optima (GP and VHGP fits on wiggly, noisy data) both
are compared against the criterion's best value on a dense grid (4001 points in 1-D, 201² in 2-D).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from varisk_cli.modelling import (
    check_criterion,
    criterion_objective,
    criterion_params,
    criterion_values,
    optimize_criterion,
)
from varisk_cli.models import make_model
from varisk_cli.optim import optimize, optimize_screened, quasi_random
from varisk_cli.policies.scalar import Scalar

#: (D, N): the 1-D and 2-D problems (short length-scales: several optima per axis).
PROBLEMS = [(1, 15), (1, 40), (2, 30), (2, 60)]
CRITERIA: list[tuple[str, dict[str, Any]]] = [
    ("ei", {}), ("pi", {}), ("cb", {"kappa": 1.0}), ("cb", {"kappa": -1.0}), ("cb", {"kappa": -2.0})]
#: Shortfall below the grid's best, as a fraction of the criterion's range on the grid, that
#: counts as a missed optimum.
TOL = 1e-3


def _data(D: int, N: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(N, D))
    f = np.sin(14 * X[:, 0]) + (np.cos(11 * X[:, 1]) if D > 1 else 0.3 * X[:, 0])
    return X, f + (0.05 + 0.6 * X[:, 0] ** 2) * rng.normal(size=N)


def _grid(D: int) -> np.ndarray:
    g = np.linspace(0.0, 1.0, 4001 if D == 1 else 201)
    return g[:, None] if D == 1 else np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)


def _old_search(name: str, model: Any, params: dict[str, Any], X: np.ndarray, seed: int) -> float:
    """The search before issue 25: 25 SLSQP starts chosen from a screened pool, the data as fall-back."""
    maximize = check_criterion(name).sense == "max"
    res = optimize(criterion_objective(name, model, params), np.zeros(X.shape[1]), np.ones(X.shape[1]),
                   starts=25, rng=np.random.default_rng(seed), maximize=maximize,
                   batch_fun=lambda U: criterion_values(name, model, params, U))
    data = criterion_values(name, model, params, X)
    return max(res.f, float(data.max())) if maximize else min(res.f, float(data.min()))


@dataclass
class Case:
    label: str
    name: str
    model: Any
    params: dict[str, Any]
    policy: Scalar
    X: np.ndarray
    maximize: bool
    best: float  # the criterion's best value on the grid
    span: float  # its range on the grid

    def shortfall(self, v: float) -> float:
        """How far ``v`` falls short of the grid's best, as a fraction of the grid's range."""
        return ((self.best - v) if self.maximize else (v - self.best)) / self.span


@pytest.fixture(scope="module")
def cases() -> list[Case]:
    out = []
    for D, N in PROBLEMS:
        X, y = _data(D, N)
        policy = Scalar({f"x{i}": [0.0, 1.0] for i in range(D)})
        grid = _grid(D)
        for kind in ("gp", "vhgp"):
            model = make_model(kind, restarts=1, random_state=0).fit(X, y)
            for name, kw in CRITERIA:
                params = criterion_params(name, model, X, **kw)
                maximize = check_criterion(name).sense == "max"
                g = criterion_values(name, model, params, grid)
                out.append(Case(f"D={D} N={N} {kind} {name} {kw}", name, model, params, policy, X, maximize,
                                float(g.max() if maximize else g.min()), float(np.ptp(g))))
    return out


def _new(case: Case, seed: int, starts: int = 4, raw: int = 512) -> float:
    _, v = optimize_criterion(case.name, case.model, case.params, case.policy, starts=starts, raw_samples=raw,
                              rng=np.random.default_rng(seed), candidates=case.X)
    return v


def test_the_screened_search_finds_the_grid_optimum_at_least_as_well_as_the_old_multi_start(
        cases: list[Case]) -> None:
    assert len(cases) == 40
    for case in cases:
        for seed in (0,):
            s_new = case.shortfall(_new(case, seed))
            s_old = case.shortfall(_old_search(case.name, case.model, case.params, case.X, seed))
            label = f"{case.label} seed {seed}"
            assert s_new <= max(s_old, 0.0) + TOL / 10, f"{label}: {s_new:.3g} below the grid's best, old {s_old:.3g}"
            assert s_new <= TOL, f"{label}: missed the grid's best by {s_new:.3g} of the criterion's range"


def test_the_problems_have_optima_a_poor_search_misses(cases: list[Case]) -> None:
    """The check can fail: one start from 8 samples misses the optimum on many of these problems."""
    misses = [c.label for c in cases if c.shortfall(_new(c, 0, starts=1, raw=8)) > TOL]
    assert len(misses) >= 5


def test_quasi_random_points_fill_the_box_evenly() -> None:
    rng = np.random.default_rng(3)
    P = quasi_random(rng, 1024, 3)
    assert P.shape == (1024, 3) and P.min() >= 0.0 and P.max() < 1.0
    counts = np.histogramdd(P, bins=4, range=[(0, 1)] * 3)[0]  # 64 cells, 16 points each if even
    assert counts.min() >= 12 and counts.max() <= 20
    assert not np.allclose(P, quasi_random(np.random.default_rng(4), 1024, 3))  # the shift is random


def test_screened_search_respects_constraints_and_reaches_a_vertex_optimum() -> None:
    """max Σx: at a vertex of the cube (which interior samples alone never reach), and on the unit
    square less the disc of radius ½ around (1, 1), at its corners (1, ½) and (½, 1): Σx = 1.5."""
    def lin(x: np.ndarray) -> tuple[float, np.ndarray]:
        return float(x.sum()), np.ones_like(x)

    res = optimize_screened(lin, lambda X: X.sum(axis=1), np.zeros(3), np.ones(3), rng=np.random.default_rng(0),
                            maximize=True, raw_samples=64, starts=2)
    np.testing.assert_allclose(res.x, 1.0)

    def cut(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = x - 1.0
        return np.array([0.25 - d @ d]), (-2.0 * d)[None, :]

    res = optimize_screened(lin, lambda X: X.sum(axis=1), np.zeros(2), np.ones(2), rng=np.random.default_rng(0),
                            constraints=cut, maximize=True, raw_samples=64, starts=3)
    assert cut(res.x)[0][0] <= 1e-8
    assert res.f == pytest.approx(1.5, abs=1e-6)
