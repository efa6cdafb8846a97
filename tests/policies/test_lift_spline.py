"""The heavy-lifting spline (`varisk_cli.policies.lift_spline`) against a hand computation."""

from __future__ import annotations

import numpy as np
import pytest

from varisk_cli.policies.lift_spline import LiftSpline, reference, tangent_velocities

START, END = np.array([-0.2, 1.6]), np.array([2.6, 0.4])


def test_tangent_method_by_hand() -> None:
    theta = np.array([0.5, 1.0, 1.8, 1.2, 0.3, 0.3, 0.4])
    # knots at t = 0, 0.3, 0.6, 1.0; shoulder -0.2, 0.5, 1.8, 2.6; elbow 1.6, 1.0, 1.2, 0.4
    # shoulder slopes 0.7/0.3, 1.3/0.3, 0.8/0.4: same sign, so the averages
    v1_s, v2_s = (0.7 / 0.3 + 1.3 / 0.3) / 2, (1.3 / 0.3 + 0.8 / 0.4) / 2
    # elbow slopes -0.6/0.3, +0.2/0.3, -0.8/0.4: the sign changes at both via points, so 0
    pos = np.array([[-0.2, 1.6], [0.5, 1.0], [1.8, 1.2], [2.6, 0.4]])
    vel = tangent_velocities(pos, np.array([0.0, 0.3, 0.6, 1.0]))
    np.testing.assert_allclose(vel, np.array([[0, 0], [v1_s, 0], [v2_s, 0], [0, 0]]), atol=1e-12)
    # the middle segment's shoulder cubic at its midpoint: Hermite with ends (0.5, v1), (1.8, v2), Δt 0.3
    dt, s = 0.3, 0.15
    c = (3 * 1.3 - (2 * v1_s + v2_s) * dt) / dt**2
    d = (-2 * 1.3 + (v1_s + v2_s) * dt) / dt**3
    q_mid = 0.5 + v1_s * s + c * s**2 + d * s**3
    q, v = reference(theta, 0.45, START, END)
    assert q[0, 0] == pytest.approx(q_mid, abs=1e-12)
    assert v[0, 0] == pytest.approx(v1_s + 2 * c * s + 3 * d * s**2, abs=1e-12)
    # at the knots the positions and the tangent velocities
    for t, (qk, vk) in zip((0.3, 0.6), ((pos[1], vel[1]), (pos[2], vel[2])), strict=True):
        for eps in (-1e-9, 1e-9):
            qq, vv = reference(theta, t + eps, START, END)
            np.testing.assert_allclose(qq[0], qk, atol=1e-7)
            np.testing.assert_allclose(vv[0], vk, atol=1e-6)


def test_start_and_end_poses_are_held() -> None:
    theta = np.array([[0.5, 1.0, 1.8, 1.2, 0.3, 0.3, 0.4], [0.1, 1.5, 2.0, 0.8, 0.5, 0.2, 0.2]])
    for t, want in ((-1.0, START), (0.0, START), (1.0, END), (5.0, END)):
        q, v = reference(theta, t, START, END)
        np.testing.assert_allclose(q, [want, want])
        np.testing.assert_allclose(v, 0.0)
    q, v = reference(theta, 0.9 - 1e-9, START, END)  # second policy ends at 0.9 s with zero velocity
    np.testing.assert_allclose(q[1], END, atol=1e-7)
    np.testing.assert_allclose(v[1], 0.0, atol=1e-5)


def test_policy_names_and_durations() -> None:
    pol = LiftSpline(LiftSpline.default_bounds)
    assert pol.dim == 7 and pol.label("t1") == "t1 (s)" and pol.label("wp1_elbow") == "wp1_elbow (rad)"
    assert pol.duration(np.array([0, 0, 0, 0, 0.2, 0.3, 0.4])) == pytest.approx(0.9)
    from varisk_cli.errors import UserError

    with pytest.raises(UserError) as e:
        LiftSpline({**LiftSpline.default_bounds, "t1": (0.0, 1.0)})
    assert e.value.field == "policy.bounds.t1"
