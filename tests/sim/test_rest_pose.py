"""The rest pose: a robot holding its arms forward stands in static equilibrium at t = 0."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from varisk_cli.sim.arms import ArmObs, HoldArms, hold_power
from varisk_cli.sim.engine import simulate_batch
from varisk_cli.sim.lqr import design_lqr
from varisk_cli.sim.model import build_model, initial_state, model_index, rest_pose, upright_qpos
from varisk_cli.sim.params import UbotParams
from varisk_cli.sim.policy_controllers import ExponentialArms

FORWARD = dataclasses.replace(UbotParams(), arm_initial=(0.9, 0.0, 0.0, 0.8, 0.9, 0.0, 0.0, 0.8))


def test_hanging_arms_stand_upright_without_sag() -> None:
    r = rest_pose(UbotParams())
    assert r.pitch == 0.0 and r.arm_q == UbotParams().arm_initial


def test_forward_arms_lean_the_robot_back_into_static_equilibrium() -> None:
    p = FORWARD
    r = rest_pose(p)
    assert -0.4 < r.pitch < -0.1  # arms forward: the robot leans back
    sag = np.asarray(p.arm_initial) - np.asarray(r.arm_q)
    assert np.all(sag[[0, 4]] > 0.01)  # the shoulders sag under the arms' weight
    m = build_model(p)
    ix = model_index(m)
    d = mujoco.MjData(m)
    d.qpos[:] = upright_qpos(m, p)
    d.ctrl[ix.arm_ctrl[:, 0]] = np.asarray(p.arm_initial) * p.arm_gear
    mujoco.mj_forward(m, d)
    assert np.abs(d.qacc).max() < 1e-8  # nothing moves: a static equilibrium
    base = m.body("base").id
    assert abs(d.subtree_com[base][0] - d.xpos[base][0]) < 1e-12  # centre of mass over the axle
    assert {(m.geom(c.geom1).name, m.geom(c.geom2).name) for c in d.contact[:d.ncon]} == {
        ("floor", "wheel_l"), ("floor", "wheel_r")}  # the bob hangs clear of the tilted torso


def test_power_mode_hold_is_the_drivers_static_law() -> None:
    """Before a response the power-mode hold gives the pd-mode drivers' torque at rest, so both
    modes share the rest pose; the engine's pitch is measured from it."""
    p = FORWARD
    m = build_model(p, "power")
    ix = model_index(m)
    r = rest_pose(p)
    q = np.asarray(r.arm_q)[None]
    cmd = hold_power(q, np.zeros_like(q), np.asarray(p.arm_initial), p)
    d = mujoco.MjData(m)
    d.qpos[:] = upright_qpos(m, p)
    d.ctrl[ix.arm_ctrl[:, 0]] = cmd[0] * p.supply_voltage
    mujoco.mj_forward(m, d)
    assert np.abs(d.qacc).max() < 1e-6  # the voltage path rounds at ~1e-8 rad/s²
    ctl = ExponentialArms(np.array([[2.0, 2.0, 15.0]]), p, np.ones(8), 0.25)
    obs = ArmObs(t=np.zeros(1), t_response=np.array([-np.inf]), q=q, qd=np.zeros_like(q))
    np.testing.assert_allclose(ctl(obs), cmd)


def test_lqr_designed_at_the_lean_and_standing_still_without_impact() -> None:
    p = FORWARD
    k = design_lqr(p).K
    k0 = design_lqr(UbotParams()).K
    assert np.all(np.sign(k) == np.sign(k0)) and np.allclose(k, k0, rtol=0.3)
    res = simulate_batch(dataclasses.replace(p, sway_amplitude=0.0, pitch_noise=0.0, gyro_noise=0.0,
                                             accel_noise=0.0), HoldArms(p), 0.0, [np.random.default_rng(0)], 1.0)
    assert np.nanmax(np.abs(res.pitch)) < 1e-3  # pitch is measured from the lean
    assert not np.isfinite(res.impact_time[0])  # the lean does not read as an impact
    assert not res.failed[0]


def test_initial_state_uses_the_rest_pose() -> None:
    p = FORWARD
    m = build_model(p)
    s = initial_state(m, p, 0.0)
    np.testing.assert_array_equal(s[1:1 + m.nq], upright_qpos(m, p))
    with pytest.raises(ValueError, match="nq"):
        upright_qpos(mujoco.MjModel.from_xml_string("<mujoco/>"), p)
