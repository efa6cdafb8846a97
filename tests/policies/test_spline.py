"""Cubic-spline arm policies of thesis 3.3.3 (eqs 3.1-3.9)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from varisk_cli.errors import UserError
from varisk_cli.policies.registry import get_policy_class
from varisk_cli.policies.spline import CubicSpline, cubic_coefficients, min_times, reference

NOMINAL = np.array([0.2, -0.1])


def policy(**settings: float) -> CubicSpline:
    return CubicSpline(CubicSpline.default_bounds, nominal_shoulder=0.2, nominal_elbow=-0.1, **settings)


def test_coefficients_solve_eqs_3_1_to_3_4() -> None:
    a, b, c, d = cubic_coefficients(0.3, -0.4, 0.5, -1.0, 0.8)
    assert a == pytest.approx(0.3)  # eq. 3.1
    assert a + b * 0.8 + c * 0.8**2 + d * 0.8**3 == pytest.approx(-0.4)  # eq. 3.2
    assert b == pytest.approx(0.5)  # eq. 3.3
    assert b + 2 * c * 0.8 + 3 * d * 0.8**2 == pytest.approx(-1.0)  # eq. 3.4


def test_zero_velocity_coefficients_are_the_textbook_cubic() -> None:
    a, b, c, d = cubic_coefficients(np.array([0.0, 1.0]), np.array([1.0, 0.5]), 0.0, 0.0, 2.0)
    delta = np.array([1.0, -0.5])
    np.testing.assert_allclose(c, 3 * delta / 4.0)
    np.testing.assert_allclose(d, -2 * delta / 8.0)
    np.testing.assert_array_equal(a, [0.0, 1.0])
    np.testing.assert_array_equal(b, 0.0)


def test_reference_passes_through_the_knots_with_zero_velocity() -> None:
    theta = np.array([[1.2, -0.7, 0.6, 1.3], [-0.5, 0.4, 0.3, 0.8]])
    for b in range(2):
        t_wp, t_f = theta[b, 2], theta[b, 3]
        pos, vel = reference(theta[b], np.array([0.0, t_wp, t_f, 1.5]), NOMINAL)
        np.testing.assert_allclose(pos, [NOMINAL, theta[b, :2], NOMINAL, NOMINAL], atol=1e-12)
        np.testing.assert_allclose(vel, 0.0, atol=1e-12)


def test_reference_matches_eq_3_5() -> None:
    theta = np.array([1.2, -0.7, 0.6, 1.3])
    t = np.linspace(0.0, 1.3, 27)
    pos, vel = reference(theta, t, NOMINAL)
    for j in range(2):
        a, b, c, d = cubic_coefficients(NOMINAL[j], theta[j], 0.0, 0.0, 0.6)
        a2, b2, c2, d2 = cubic_coefficients(theta[j], NOMINAL[j], 0.0, 0.0, 0.7)
        s = np.where(t <= 0.6, t, t - 0.6)
        expected = np.where(t <= 0.6, a + b * s + c * s**2 + d * s**3, a2 + b2 * s + c2 * s**2 + d2 * s**3)
        np.testing.assert_allclose(pos[:, j], expected, atol=1e-12)
    # velocity is the derivative of position
    fine = np.linspace(0.01, 1.29, 500)
    p_fine, v_fine = reference(theta, fine, NOMINAL)
    assert np.max(np.abs(np.gradient(p_fine[:, 0], fine) - v_fine[:, 0])[5:-5]) < 5e-3
    assert vel.shape == pos.shape == (27, 2)


def test_reference_shapes_and_batch_equality() -> None:
    p = policy()
    thetas = p.sample(np.random.default_rng(0), 6)
    pos, vel = p.reference(thetas, 0.4)
    assert pos.shape == vel.shape == (6, 2)
    t = np.linspace(0, 1.5, 9)
    pos_t, _ = p.reference(thetas, t)
    assert pos_t.shape == (6, 9, 2)
    for b in range(6):
        np.testing.assert_array_equal(pos_t[b], p.reference(thetas[b], t)[0])
        np.testing.assert_array_equal(pos[b], p.reference(thetas[b], 0.4)[0])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_feasible_splines_respect_the_speed_limit(seed: int) -> None:
    p = policy(speed_factor=1.5)
    theta = p.sample(np.random.default_rng(seed), 1)[0]
    _, vel = p.reference(theta, np.linspace(0, 1.5, 3001))
    assert np.max(np.abs(vel)) <= p.max_speed * (1 + 1e-9)


def test_tight_constraint_reaches_the_speed_limit() -> None:
    p = policy(smoothing=1e-6, speed_factor=1.5, tolerance=0.0)  # the exact boundary: no rounding tolerance ε
    delta = 0.9
    t_wp = 1.5 * np.hypot(delta, 1e-6) / p.max_speed
    theta = np.array([NOMINAL[0] + delta, NOMINAL[1], t_wp, 2 * t_wp])
    assert p.constraints(theta)[0][[0, 2]] == pytest.approx([0.0, 0.0], abs=1e-12)
    _, vel = p.reference(theta, np.linspace(0, 2 * t_wp, 4001))
    assert np.max(np.abs(vel[:, 0])) == pytest.approx(p.max_speed, rel=1e-5)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_constraint_jacobian_matches_finite_differences(seed: int) -> None:
    p = policy()
    rng = np.random.default_rng(seed)
    theta = rng.uniform(p.lower, p.upper)
    _, dc = p.constraints(theta)
    eps = 1e-6
    fd = np.array([(p.constraints(theta + eps * e)[0] - p.constraints(theta - eps * e)[0]) / (2 * eps)
                   for e in np.eye(4)]).T
    np.testing.assert_allclose(dc, fd, atol=1e-6)


def test_min_time_is_the_peak_speed_bound() -> None:
    d, _ = min_times(np.array([1.2, -0.7, 0.5, 1.0]), NOMINAL, 2.0, 0.0, factor=1.5)
    np.testing.assert_allclose(d, 1.5 * np.abs(np.array([1.0, -0.6])) / 2.0)


def test_default_is_the_thesis_minimum_time_and_admits_its_learned_policies() -> None:
    p = get_policy_class("spline")(CubicSpline.default_bounds)
    assert isinstance(p, CubicSpline)
    d, _ = min_times(np.array([-0.681, 0.681, 0.174, 1.5]), [0.0, 0.0], p.max_speed, 0.0)
    np.testing.assert_allclose(d, 0.681 / (5 * np.pi / 4))
    assert p.violation(np.array([-0.681, 0.681, 0.174, 1.5])) == ""  # θ_low of thesis 3.4


def test_violation_names_the_constraint_and_samples_are_feasible() -> None:
    p = get_policy_class("spline")(CubicSpline.default_bounds)
    assert "elbow speed to waypoint" in p.violation(np.array([0.0, 1.0, 0.1, 1.0]))
    samples = p.sample(np.random.default_rng(3), 50)
    assert all(p.violation(s) == "" for s in samples)
    assert all(np.all(p.constraints(s)[0] <= 0) for s in samples)


def test_bad_settings_are_user_errors() -> None:
    with pytest.raises(UserError, match="max_speed"):
        policy(max_speed=0.0)
    with pytest.raises(UserError, match="alpha_shoulder"):
        CubicSpline({"t_wp": (0, 1), "t_f": (0, 1)})


def test_thesis_policies_of_section_3_4_are_feasible() -> None:
    """θ_low and θ_high of sec. 3.4 (reported to 3 decimals, θ_high on the rounded-down boundary)."""
    pol = CubicSpline(dict(CubicSpline.default_bounds))
    for theta in ([-0.681, 0.681, 0.174, 1.5], [-0.562, -0.562, 0.143, 1.478]):
        assert pol.violation(np.array(theta)) == ""
    # beyond the rounding tolerance the speed limit still binds
    assert pol.violation(np.array([-0.562, -0.562, 0.142, 1.478]))


def test_spline_tolerance_must_be_small() -> None:
    with pytest.raises(UserError, match="tolerance"):
        CubicSpline(dict(CubicSpline.default_bounds), tolerance=0.5)
