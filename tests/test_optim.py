"""Multi-start constrained optimiser: optima, feasibility, determinism, failure handling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from varisk_cli.optim import NoFeasiblePoint, OptResult, minimize_local, optimize


def quadratic(center):
    center = np.asarray(center, float)

    def fun(x):
        d = x - center
        return float(d @ d), 2 * d

    return fun


def wiggly(x):
    """sin(3x₀) + 0.1x₀² + (x₁ − 0.5)²: global minimum near x₀ = −0.512 on [−3, 3] × [−1, 1]."""
    f = math.sin(3 * x[0]) + 0.1 * x[0] ** 2 + (x[1] - 0.5) ** 2
    return f, np.array([3 * math.cos(3 * x[0]) + 0.2 * x[0], 2 * (x[1] - 0.5)])


def wiggly_batch(X):
    return np.sin(3 * X[:, 0]) + 0.1 * X[:, 0] ** 2 + (X[:, 1] - 0.5) ** 2


def unit_disc(x):
    """x₀² + x₁² − 1 <= 0."""
    return np.array([x @ x - 1.0]), 2 * x[None, :]


def wiggly_global():
    grid = np.linspace(-3, 3, 600001)
    f = np.sin(3 * grid) + 0.1 * grid**2
    return grid[np.argmin(f)]


@pytest.mark.parametrize("method", ["slsqp", "mma"])
@pytest.mark.parametrize("screen", [False, True], ids=["plain", "batch_fun"])
def test_finds_the_global_minimum_of_a_multimodal_function(method, screen):
    r = optimize(wiggly, np.array([-3.0, -1.0]), np.array([3.0, 1.0]), rng=np.random.default_rng(0),
                 method=method, batch_fun=wiggly_batch if screen else None)
    assert isinstance(r, OptResult) and r.feasible and r.n_starts == 25
    np.testing.assert_allclose(r.x, [wiggly_global(), 0.5], atol=1e-4)
    assert r.f == pytest.approx(wiggly(r.x)[0])
    assert r.n_evals > 0 and r.n_screened == (500 if screen else 0)


def test_box_is_respected_when_the_optimum_lies_outside():
    lower, upper = np.array([0.0, 0.0, -1.0]), np.array([1.0, 1.0, 1.0])
    r = optimize(quadratic([2.0, -1.0, 0.25]), lower, upper, rng=np.random.default_rng(1), starts=5)
    assert np.all(r.x >= lower) and np.all(r.x <= upper)
    np.testing.assert_allclose(r.x, [1.0, 0.0, 0.25], atol=1e-6)


@pytest.mark.parametrize("method", ["slsqp", "mma"])
def test_nonlinear_constraint_with_infeasible_unconstrained_optimum(method):
    r = optimize(quadratic([2.0, 2.0]), -2 * np.ones(2), 2 * np.ones(2), constraints=unit_disc,
                 n_constraints=1, rng=np.random.default_rng(2), starts=10, method=method)
    assert unit_disc(r.x)[0][0] <= 1e-8
    np.testing.assert_allclose(r.x, [math.sqrt(0.5)] * 2, atol=1e-4)


def test_thesis_style_constraints_are_never_violated():
    """t_wp >= d(α) (3.8) and λ_left >= λ_right (4.4.3), pulled the wrong way by the objective."""

    def cons(x):
        alpha, t_wp, lam_l, lam_r = x
        d = math.sqrt(alpha**2 + 1e-6) / (5 * math.pi / 4)  # smoothed min time to the waypoint
        dd = alpha / math.sqrt(alpha**2 + 1e-6) / (5 * math.pi / 4)
        return np.array([d - t_wp, lam_r - lam_l]), np.array([[dd, -1.0, 0, 0], [0, 0, -1.0, 1.0]])

    def fun(x):  # wants a large swing, an early waypoint and λ_right > λ_left
        target = np.array([1.5, 0.0, 0.2, 0.8])
        d = x - target
        return float(d @ d), 2 * d

    lower, upper = np.array([-1.5, 0.0, 0.0, 0.0]), np.array([1.5, 1.0, 1.0, 1.0])
    for seed in range(5):
        for method in ("slsqp", "mma"):
            r = optimize(fun, lower, upper, constraints=cons, rng=np.random.default_rng(seed), starts=8,
                         method=method, batch_fun=lambda X: np.sum((X - [1.5, 0, 0.2, 0.8]) ** 2, axis=1))
            c, _ = cons(r.x)
            assert np.all(c <= 1e-8) and np.all(r.x >= lower) and np.all(r.x <= upper)
            assert r.x[2] == pytest.approx(r.x[3], abs=1e-4)  # the ordering constraint is active


def test_deterministic_under_a_seed():
    runs = [optimize(wiggly, np.array([-3.0, -1.0]), np.array([3.0, 1.0]), rng=np.random.default_rng(7),
                     starts=6, batch_fun=wiggly_batch) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    assert runs[0].f == runs[1].f and runs[0].n_evals == runs[1].n_evals


def test_maximize_flag_keeps_the_callers_sign():
    def neg(x):
        f, g = wiggly(x)
        return -f, -g

    r = optimize(neg, np.array([-3.0, -1.0]), np.array([3.0, 1.0]), rng=np.random.default_rng(0),
                 maximize=True, batch_fun=lambda X: -wiggly_batch(X))
    np.testing.assert_allclose(r.x, [wiggly_global(), 0.5], atol=1e-4)
    assert r.f == pytest.approx(-wiggly(r.x)[0]) and r.f > 0


def test_no_feasible_point_raises_a_value_error():
    with pytest.raises(ValueError, match="no point satisfying"):
        optimize(quadratic([0.0]), np.zeros(1), np.ones(1), rng=np.random.default_rng(0), starts=3,
                 constraints=lambda x: (np.array([1.0]), np.zeros((1, 1))))
    assert issubclass(NoFeasiblePoint, ValueError)


def test_a_thin_feasible_set_missed_by_sampling_is_reached_by_the_local_runs():
    def band(x):  # |x − 0.5| <= 1e-4: rejection sampling rarely hits it
        return np.array([(x[0] - 0.5) ** 2 / 1e-8 - 1.0]), np.array([[2e8 * (x[0] - 0.5)]])

    r = optimize(quadratic([0.0]), np.zeros(1), np.ones(1), constraints=band, rng=np.random.default_rng(3),
                 starts=3)
    assert band(r.x)[0][0] <= 1e-8
    assert r.x[0] == pytest.approx(0.5 - 1e-4, abs=1e-6)


def test_nan_regions_and_nlopt_stops_keep_the_best_feasible_point():
    def holes(x):
        if x[0] > 0.5:
            return math.nan, np.full(1, math.nan)
        return quadratic([0.2])(x)

    r = optimize(holes, np.zeros(1), np.ones(1), rng=np.random.default_rng(4), starts=10)
    assert r.x[0] == pytest.approx(0.2, abs=1e-6)


def test_errors_in_the_objective_propagate():
    def broken(x):
        raise ZeroDivisionError("objective bug")

    with pytest.raises(ZeroDivisionError, match="objective bug"):
        optimize(broken, np.zeros(2), np.ones(2), rng=np.random.default_rng(0), starts=2)


def test_x0_rows_are_projected_and_infeasible_ones_skipped():
    x0 = np.array([[5.0, 5.0], [0.5, 0.5], [np.nan, 0.0]])  # first: outside the disc once projected
    r = optimize(quadratic([0.7, 0.0]), -np.ones(2), np.ones(2), constraints=unit_disc,
                 rng=np.random.default_rng(5), starts=2, x0=x0)
    assert r.n_starts == 3  # the infeasible and the NaN x0 rows are dropped
    np.testing.assert_allclose(r.x, [0.7, 0.0], atol=1e-6)
    with pytest.raises(ValueError, match="x0 must have shape"):
        optimize(quadratic([0.0, 0.0]), -np.ones(2), np.ones(2), rng=np.random.default_rng(0), x0=np.zeros((1, 3)))


def test_bad_bounds_are_named():
    with pytest.raises(ValueError, match=r"lower\[1\]"):
        optimize(quadratic([0.0, 0.0]), np.array([0.0, 2.0]), np.ones(2), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="method"):
        optimize(quadratic([0.0]), np.zeros(1), np.ones(1), rng=np.random.default_rng(0), method="bfgs")


@pytest.mark.parametrize("norm", ["l2", "inf"])
def test_local_optimisation_stays_in_the_neighbourhood(norm):
    center, eps = np.array([0.0, 0.0]), 0.3
    r = minimize_local(quadratic([1.0, 1.0]), center, -np.ones(2), np.ones(2), eps, norm=norm,
                       rng=np.random.default_rng(6))
    if norm == "l2":
        assert np.linalg.norm(r.x - center) <= eps + 1e-8
        np.testing.assert_allclose(r.x, [eps / math.sqrt(2)] * 2, atol=1e-5)
    else:
        np.testing.assert_allclose(r.x, [eps, eps], atol=1e-8)
    assert r.n_starts == 6  # the centre and five random points


def test_local_optimisation_with_constraints_and_the_box_option_of_optimize():
    r = minimize_local(quadratic([1.0, 1.0]), np.array([0.5, 0.5]), -np.ones(2), np.ones(2), 0.5,
                       constraints=unit_disc, rng=np.random.default_rng(8))
    assert unit_disc(r.x)[0][0] <= 1e-8 and np.linalg.norm(r.x - 0.5) <= 0.5 + 1e-8
    np.testing.assert_allclose(r.x, [math.sqrt(0.5)] * 2, atol=1e-5)
    box = optimize(quadratic([1.0, -1.0]), -np.ones(2), np.ones(2), center=np.zeros(2), radius=[0.2, 0.4],
                   rng=np.random.default_rng(9), starts=3)
    np.testing.assert_allclose(box.x, [0.2, -0.4], atol=1e-8)


def test_maximises_expected_improvement_built_from_moments():
    """End to end with a criterion: EI of a* = Σ(x − 0.3)², constant spread, peaks at x = 0.3."""
    from varisk_cli.criteria import expected_improvement
    from varisk_cli.models.base import Moments

    def moments(X, grad):
        X = np.atleast_2d(X)
        M, D = X.shape
        a, c2, mu, s2 = np.sum((X - 0.3) ** 2, axis=1), np.full(M, 0.2), np.full(M, -2.0), np.full(M, 0.5)
        if not grad:
            return Moments(a, c2, mu, s2)
        z = np.zeros((M, D))
        return Moments(a, c2, mu, s2, 2 * (X - 0.3), z, z, z)

    def fun(x):
        v, g = expected_improvement(moments(x, True), 0.1, 0.05)
        assert g is not None
        return float(v[0]), g[0]

    r = optimize(fun, np.zeros(3), np.ones(3), rng=np.random.default_rng(0), maximize=True,
                 batch_fun=lambda X: expected_improvement(moments(X, False), 0.1, 0.05)[0])
    np.testing.assert_allclose(r.x, [0.3] * 3, atol=1e-4)


def test_non_finite_gradient_ends_the_local_run_not_the_optimisation() -> None:
    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        g = 2 * (x - 0.3)
        return float(np.sum((x - 0.3) ** 2)), np.full_like(x, np.nan) if x[0] > 0.6 else g

    res = optimize(fun, np.zeros(1), np.ones(1), starts=6, rng=np.random.default_rng(0))
    assert res.feasible and np.all(np.isfinite(res.x)) and 0.0 <= res.x[0] <= 1.0
