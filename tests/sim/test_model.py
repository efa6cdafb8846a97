"""The generated uBot-5 model: compiles, ~19 kg, ~60 cm, 11 DC motors, sensible release angles."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from varisk_cli.sim.model import ARM_JOINTS, MOTORS, build_model, model_index, release_angle, upright_qpos
from varisk_cli.sim.params import UbotParams


def test_model_compiles_with_thesis_mass_and_height() -> None:
    p = UbotParams()
    m = build_model(p)
    robot_mass = float(m.body_subtreemass[m.body("base").id])
    assert robot_mass == pytest.approx(19.0, abs=0.5)
    d = mujoco.MjData(m)
    d.qpos[:] = upright_qpos(m, p)
    mujoco.mj_forward(m, d)
    top = d.geom("head").xpos[2] + p.head_radius
    assert top == pytest.approx(0.60, abs=0.03)
    assert m.nu == len(MOTORS) - 9 + 9 * 2 + 1  # wheels: 1 input; trunk + arms: pos, vel; bob catch


def test_power_mode_has_voltage_inputs() -> None:
    m = build_model(UbotParams(), "power")
    ix = model_index(m)
    assert ix.arm_ctrl.shape == (len(ARM_JOINTS), 1)


def test_arm_no_load_speed_is_the_thesis_limit() -> None:
    p = UbotParams()
    assert p.supply_voltage / (p.arm_motorconst * p.arm_gear) == pytest.approx(5 * np.pi / 4)


def test_release_angle_gives_the_momentum() -> None:
    p = UbotParams()
    for mom in (5.6, 6.7, 9.9, 14.0):
        a = release_angle(p, mom)
        v = np.sqrt(2 * 9.81 * p.pendulum_length * (1 - np.cos(a)))
        assert p.bob_mass * v == pytest.approx(mom)
    with pytest.raises(ValueError, match="pendulum_length"):
        release_angle(dataclasses.replace(p, pendulum_length=0.3), 14.0)


def test_params_validate() -> None:
    with pytest.raises(ValueError, match="bob_mass"):
        UbotParams(bob_mass=-1.0)
    with pytest.raises(ValueError, match="arm_initial"):
        UbotParams(arm_initial=(0.0,))
