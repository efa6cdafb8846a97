"""The bottle, its slosh model and the claw (`varisk_cli.sim.bottle`) against their closed forms."""

from __future__ import annotations

import dataclasses
import itertools
import math

import mujoco
import numpy as np
import pytest

from varisk_cli.sim.bottle import SOURCES, XI_11, BottleParams, fixed_bottle_xml
from varisk_cli.sim.lift import hanging_qpos, lift_model
from varisk_cli.sim.params import UbotParams


def test_every_field_has_a_source_and_lies_in_its_range() -> None:
    p = BottleParams()
    names = {f.name for f in dataclasses.fields(p)}
    assert names == set(SOURCES)
    for name, src in SOURCES.items():
        assert src.range is not None, name
        lo, hi = src.range
        assert lo <= getattr(p, name) <= hi, name
    assert p.mass == pytest.approx(1.0)  # the thesis' 1 kg bottle
    assert 0.3 < p.fill_fraction < 0.7  # "partially filled"


def test_equivalent_mechanical_model_keeps_mass_and_centroid() -> None:
    p = BottleParams()
    assert p.rigid_mass + p.slosh_mass == pytest.approx(p.liquid_mass)
    assert p.rigid_mass * p.rigid_height + p.slosh_mass * p.slosh_height == pytest.approx(0.0, abs=1e-15)
    # deep-liquid limit of the sloshing mass: m1/mL -> 2R/(ξ(ξ²-1)h)
    deep = dataclasses.replace(p, liquid_mass=0.95, radius=0.04, height=0.3)
    r, h = deep.radius, deep.fill_depth
    assert deep.slosh_mass / deep.liquid_mass == pytest.approx(2 * r / (XI_11 * (XI_11**2 - 1) * h), rel=1e-3)
    assert p.pendulum_length * p.slosh_omega**2 == pytest.approx(9.81)


def _free_oscillation(p: BottleParams, axis: int, angle: float = 0.02) -> tuple[float, float]:
    """(angular frequency, log decrement) of the slosh pendulum released at ``angle`` in a fixed bottle."""
    m = mujoco.MjModel.from_xml_string(fixed_bottle_xml(p))
    d = mujoco.MjData(m)
    d.qpos[axis] = angle
    q, t = [], []
    for _ in range(int(3.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        q.append(d.qpos[axis])
        t.append(d.time)
    qa, ta = np.array(q), np.array(t)
    up = np.flatnonzero((qa[:-1] < 0) & (qa[1:] >= 0))
    cross = ta[up] - qa[up] * (ta[up + 1] - ta[up]) / (qa[up + 1] - qa[up])
    peaks = [qa[a:b].max() for a, b in itertools.pairwise(up)]
    return 2 * math.pi / float(np.mean(np.diff(cross))), float(np.mean(np.log(np.array(peaks[:-1]) / peaks[1:])))


@pytest.mark.parametrize("viscosity", [1.0e-6, 2.0e-4])
def test_slosh_frequency_and_damping_match_the_analytic_first_mode(viscosity: float) -> None:
    p = dataclasses.replace(BottleParams(), kinematic_viscosity=viscosity)
    r, h = p.radius, p.fill_depth
    omega = math.sqrt(9.81 * XI_11 / r * math.tanh(XI_11 * h / r))  # small-amplitude first mode
    zeta = p.damping_ratio
    for axis in (0, 1):
        w, dec = _free_oscillation(p, axis)
        assert w == pytest.approx(omega * math.sqrt(1 - zeta**2), rel=2e-3)
        assert dec == pytest.approx(2 * math.pi * zeta / math.sqrt(1 - zeta**2), rel=0.02)
    # ~3 Hz for a 10 cm wide bottle half full; water is nearly undamped, detergent a few %
    assert 2.5 < omega / (2 * math.pi) < 3.5
    assert (zeta < 0.01) == (viscosity < 1e-5)


def test_bottle_in_the_claw_hangs_upright_and_weighs_one_kilogram() -> None:
    arms = [0.0] * 8
    arms[4], arms[7] = -0.19, 1.78
    up = dataclasses.replace(UbotParams(), arm_initial=tuple(arms))
    b = BottleParams()
    m = lift_model(up, b)
    d = mujoco.MjData(m)
    d.qpos[:] = hanging_qpos(m, up)
    mujoco.mj_forward(m, d)
    hand, centre = d.site("r_hand").xpos, d.site("bottle").xpos
    assert centre[0] == pytest.approx(hand[0], abs=1e-9) and centre[1] == pytest.approx(hand[1], abs=1e-9)
    assert hand[2] - centre[2] == pytest.approx(b.centre_below_pivot)
    mass = m.body_mass[m.body("bottle").id] + m.body_mass[m.body("slosh").id]
    assert mass == pytest.approx(b.mass)


def test_bad_bottle_values_are_refused() -> None:
    with pytest.raises(ValueError, match="radius"):
        BottleParams(radius=-1.0)
    with pytest.raises(ValueError, match="fills"):
        BottleParams(liquid_mass=5.0)
