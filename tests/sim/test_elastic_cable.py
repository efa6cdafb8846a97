"""The elastic elbow cable: a sourced stiffness, a stretch joint that carries the elbow's load, the
rest pose with the stretch in equilibrium, and the brace's load readout of it."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from varisk_cli.config import load_config
from varisk_cli.errors import UserError
from varisk_cli.sim.brace import ELBOW, elbow_cable_loads
from varisk_cli.sim.damage import DamageParams
from varisk_cli.sim.model import ARM_JOINTS, build_model, model_index, rest_pose, ubot_xml
from varisk_cli.sim.params import (
    CABLE_FREE_LENGTH,
    CABLE_METALLIC_AREA,
    CABLE_MODULUS,
    CABLE_PULLEY_RADIUS,
    ELBOW_CABLE_STIFFNESS,
    SOURCES,
    UbotParams,
)

HELD = (0.3, 0.0, 0.0, 1.2, 0.3, 0.0, 0.0, 1.2)  # forearms held out, so the elbows carry a gravity torque


def test_stiffness_is_the_closed_loop_formula_and_in_range() -> None:
    assert CABLE_PULLEY_RADIUS == DamageParams().pulley_radius
    k = 2.0 * CABLE_MODULUS * CABLE_METALLIC_AREA * CABLE_PULLEY_RADIUS**2 / CABLE_FREE_LENGTH
    assert ELBOW_CABLE_STIFFNESS == pytest.approx(k) and 300.0 < k < 350.0
    lo, hi = SOURCES["elbow_cable_stiffness"].range  # type: ignore[misc]
    assert lo <= ELBOW_CABLE_STIFFNESS <= hi


def test_rigid_model_has_no_stretch_joint_and_elastic_one_has_two() -> None:
    rigid = build_model(UbotParams())
    assert model_index(rigid).cable_q.size == 0
    elastic = build_model(dataclasses.replace(UbotParams(), elbow_cable_stiffness=ELBOW_CABLE_STIFFNESS))
    ix = model_index(elastic)
    assert ix.cable_q.size == 2 and elastic.nq == rigid.nq + 2
    j = elastic.joint("l_elbow_cable").id
    assert elastic.jnt_stiffness[j] == pytest.approx(ELBOW_CABLE_STIFFNESS)
    # the stretch joint carries no rotor inertia: that is the drive's (the elbow joint's armature)
    assert elastic.dof_armature[elastic.jnt_dofadr[j]] == 0.0
    assert elastic.dof_armature[elastic.jnt_dofadr[elastic.joint("l_elbow").id]] > 0.0


def test_rest_pose_stretch_carries_the_forearms_gravity_torque() -> None:
    """At rest the cable's spring torque k·s equals the forearm + hand weight's moment about the elbow
    (by hand from the bodies' positions) and the elbow drive's torque."""
    p = dataclasses.replace(UbotParams(), elbow_cable_stiffness=ELBOW_CABLE_STIFFNESS, arm_initial=HELD)
    m = mujoco.MjModel.from_xml_string(ubot_xml(p, "pd", pitch0=rest_pose(p).pitch))
    ix = model_index(m)
    d = mujoco.MjData(m)
    d.qpos[:] = rest_pose(p).qpos
    d.ctrl[ix.arm_ctrl[:, 0]] = np.asarray(HELD) * p.arm_gear
    mujoco.mj_forward(m, d)
    for side, col in (("l", 0), ("r", 1)):
        s = d.qpos[ix.cable_q[col] - 1]
        elbow = d.xpos[m.body(f"{side}_forearm").id]
        link = m.body(f"{side}_forearm_link").id
        moment = 9.81 * m.body_mass[link] * (d.xipos[link][0] - elbow[0])  # weight's moment about the y axis
        assert abs(s) > 1e-3
        assert ELBOW_CABLE_STIFFNESS * abs(s) == pytest.approx(abs(moment), rel=1e-6)
        drive = d.qfrc_actuator[ix.arm_v[ARM_JOINTS.index(f"{side}_elbow")] - ix.qvel]
        assert abs(drive) == pytest.approx(abs(moment), rel=1e-3)
    rigid = dataclasses.replace(p, elbow_cable_stiffness=0.0)
    # the same sag to within the stretch and the 1 g pulley body: 1e-4 rad
    assert rest_pose(rigid).arm_q == pytest.approx(rest_pose(p).arm_q, abs=1e-4)


def test_brace_load_readout_is_the_springs_force() -> None:
    p = dataclasses.replace(UbotParams(), elbow_cable_stiffness=200.0, elbow_cable_damping=0.1)
    ix = model_index(build_model(p))
    states = np.zeros((1, 3, ix.nstate))
    states[0, :, ix.cable_q[0]] = [0.01, -0.02, 0.03]
    states[0, :, ix.cable_v[1]] = [1.0, 2.0, -3.0]
    sens = np.zeros((1, 3, 200))
    load, last = elbow_cable_loads(states, sens, ix, p, None)
    assert load[0, :, 0] == pytest.approx([2.0, 4.0, 6.0]) and load[0, :, 1] == pytest.approx([0.1, 0.2, 0.3])
    assert last.shape == (1, 8) and list(ELBOW) == [3, 7]


def test_sim_overrides_reach_the_task_and_unknown_fields_are_named() -> None:
    root = Path(__file__).resolve().parents[2] / "configs"
    cfg = load_config(root / "ubot_brace.yaml", ["task.params.sim.elbow_cable_stiffness=324", "task.params.sim.hand_contact_timeconst=0.005"])
    sim = cfg.task.params["sim"]
    assert sim["elbow_cable_stiffness"] == 324 and sim["hand_contact_timeconst"] == 0.005 and sim["pendulum_length"] == 1.5
    with pytest.raises(Exception, match="nosuch"):
        load_config(root / "ubot_brace.yaml", ["task.params.sim.nosuch=1"])
    with pytest.raises(UserError):
        load_config(root / "ubot_brace.yaml", ["task.params.nosuch.deep=1"])
    assert math.isfinite(ELBOW_CABLE_STIFFNESS)


def test_hand_contact_softness_is_written_only_when_not_mujocos_default() -> None:
    """The default model's MJCF stays what it was (its hash is in every run's provenance)."""
    default = ubot_xml(UbotParams())
    assert 'geom2="l_hand"/>' in default and "elbow_cable" not in default
    hard = ubot_xml(dataclasses.replace(UbotParams(), hand_contact_timeconst=0.005))
    assert 'geom2="l_hand" solref="0.005 1"/>' in hard
    m = mujoco.MjModel.from_xml_string(hard)
    pair = next(i for i in range(m.npair) if m.pair_geom2[i] == m.geom("l_hand").id)
    assert m.pair_solref[pair][0] == pytest.approx(0.005)
