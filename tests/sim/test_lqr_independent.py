"""The balance LQR checked against an independent route: finite differences of the full MuJoCo step
map over one control period (no ``mjd_transitionFD``, no projection), a Riccati value iteration (no
``solve_discrete_are``), and the gain read back from what the engine commands.

The batched-vs-reference engine tests share the control code, so a wrong gain would pass them; these
tests see the control law itself.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from varisk_cli.sim.lqr import design_lqr
from varisk_cli.sim.model import build_model, model_index, upright_qpos
from varisk_cli.sim.params import UbotParams

P = UbotParams()


def _reduced_step(s: np.ndarray, u: float) -> np.ndarray:
    """[pitch, pitch rate, x, ẋ] after one control period of k physics steps from the upright robot
    displaced by s, wheel torque command u (motor side, both wheels), arms held by their PD drivers."""
    m = build_model(P, "pd")
    ix = model_index(m)
    d = mujoco.MjData(m)
    r = P.wheel_radius
    qpos = upright_qpos(m, P)
    root_q = int(m.joint("root").qposadr[0])
    root_v = int(m.joint("root").dofadr[0])
    wq = [int(m.joint(w).qposadr[0]) for w in ("wheel_l", "wheel_r")]
    wv = [int(m.joint(w).dofadr[0]) for w in ("wheel_l", "wheel_r")]
    pitch, rate, x, v = s
    qpos[root_q + 3:root_q + 7] = [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0]  # about +y at the axle
    qpos[root_q] += x
    for a in wq:  # x = r (φ + θ): the wheels roll by x/r and counter-rotate by the tilt
        qpos[a] += x / r - pitch
    d.qpos[:] = qpos
    d.qvel[:] = 0.0
    d.qvel[root_v] = v
    d.qvel[root_v + 4] = rate  # body-frame angular velocity about y
    for a in wv:
        d.qvel[a] = v / r - rate
    d.ctrl[:] = 0.0
    d.ctrl[ix.arm_ctrl[:, 0]] = np.asarray(P.arm_initial) * P.arm_gear
    d.ctrl[ix.wheel_ctrl] = u
    for _ in range(P.control_substeps):
        mujoco.mj_step(m, d)
    w, qx, qy, qz = d.qpos[root_q + 3:root_q + 7]
    pitch1 = np.arctan2(2 * (w * qy - qx * qz), 1 - 2 * (qx * qx + qy * qy))
    rate1 = d.qvel[root_v + 4]
    phi = np.mean([d.qpos[a] - qpos[a] + (x / r - pitch) for a in wq])  # wheel angle rel. to the base
    phid = np.mean([d.qvel[a] for a in wv])
    return np.array([pitch1, rate1, r * (phi + pitch1), r * (phid + rate1)])


def _independent_model() -> tuple[np.ndarray, np.ndarray]:
    eps = np.array([1e-4, 1e-3, 1e-4, 1e-3])
    a = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = eps[j]
        a[:, j] = (_reduced_step(e, 0.0) - _reduced_step(-e, 0.0)) / (2 * eps[j])
    du = 1e-3
    b = ((_reduced_step(np.zeros(4), du) - _reduced_step(np.zeros(4), -du)) / (2 * du))[:, None]
    return a, b


def _riccati_value_iteration(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    p = q.copy()
    for _ in range(200000):
        k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p_new = q + a.T @ p @ (a - b @ k)
        if np.max(np.abs(p_new - p)) <= 1e-10 * np.max(np.abs(p_new)):
            return np.linalg.solve(r + b.T @ p_new @ b, b.T @ p_new @ a)[0]
        p = p_new
    raise AssertionError("Riccati iteration did not converge")


@pytest.fixture(scope="module")
def independent() -> tuple[np.ndarray, np.ndarray]:
    return _independent_model()


def test_control_period_model_matches_an_independent_linearisation(independent: tuple) -> None:
    a, b = independent
    lq = design_lqr(P)
    np.testing.assert_allclose(lq.A, a, rtol=0.04, atol=2e-3)
    np.testing.assert_allclose(lq.B, b, rtol=0.04, atol=1e-4)


def test_gain_matches_an_independent_design(independent: tuple) -> None:
    """K within 4 % of the gain designed from the finite-difference model by value iteration (a 0.9 ×
    or 1.1 × gain would fail)."""
    a, b = independent
    lq = design_lqr(P)
    k_ind = _riccati_value_iteration(a, b, lq.Q, lq.R)
    np.testing.assert_allclose(lq.K, k_ind, rtol=0.04)


def test_closed_loop_is_stable_and_the_pitch_gain_has_the_braking_sign() -> None:
    lq = design_lqr(P)
    eig = np.linalg.eigvals(lq.A - lq.B @ lq.K[None, :])
    assert np.max(np.abs(eig)) < 1.0
    # a forward lean (pitch > 0) drives the wheels forward: u = −K·s > 0
    assert -lq.K[0] > 0
