"""Damage model (sim/damage.py), impact detector and switch (sim/detector.py), brace geometry (sim/brace.py)."""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
import pytest

from varisk_cli.sim import brace, damage, detector
from varisk_cli.sim.params import UbotParams

P = UbotParams()


def test_damage_probability_matches_its_formula_and_monte_carlo() -> None:
    d = damage.DamageParams()
    mu, sd = d.strength_mean, d.strength_sd
    assert math.isclose(mu, 4092.0 * 0.8 * 0.012) and math.isclose(sd, 0.15 * mu)
    loads = np.array([[mu - 2 * sd, mu - 2 * sd], [mu, mu - 10 * sd], [mu + sd, mu - sd], [0.0, 0.0]])
    phi = [0.5 * (1.0 + math.erf((x - mu) / (sd * math.sqrt(2.0)))) for x in loads.ravel()]
    by_hand = [1.0 - (1.0 - phi[2 * i]) * (1.0 - phi[2 * i + 1]) for i in range(len(loads))]
    np.testing.assert_allclose(damage.damage_probability(loads, d), by_hand, rtol=1e-12, atol=1e-15)
    rng = np.random.default_rng(0)
    n = 40_000
    strengths = np.array([damage.draw_strengths(rng, d) for _ in range(n)])
    for row, p in zip(loads, by_hand, strict=True):
        freq = np.mean([damage.damaged(row, s) for s in strengths])
        assert abs(freq - p) < 4.0 * math.sqrt(p * (1 - p) / n) + 1e-3, (row, freq, p)


def test_cable_load_subtracts_the_drive_inertia_and_losses() -> None:
    assert damage.cable_load(np.array(10.0), np.array(100.0), np.array(2.0), 0.02, 0.5) == pytest.approx(10 - 2 - 1)


def test_damage_params_are_sourced_and_in_range() -> None:
    d = damage.DamageParams()
    assert set(damage.SOURCES) == {f.name for f in dataclasses.fields(d)}
    for name, src in damage.SOURCES.items():
        if src.range is not None:
            lo, hi = src.range
            assert lo <= getattr(d, name) <= hi, name
    with pytest.raises(ValueError, match="pulley_radius"):
        damage.DamageParams(pulley_radius=-1.0)


def test_filter_and_detector_against_a_hand_computed_sequence() -> None:
    rates = [0.0, 2.0, 4.0, 2.0, 0.0]
    # f_k = 0.7 f_{k-1} + 0.3 r_k from f_{-1} = 0
    expect = [0.0, 0.6, 0.42 + 1.2, 0.7 * 1.62 + 0.6, 0.7 * (0.7 * 1.62 + 0.6)]
    np.testing.assert_allclose(detector.filter_rates(rates, 0.3), expect, rtol=1e-12)
    # |f| rises 0, 0.6, 1.62, 1.734 and first falls at k = 4: I = |f_3| = 1.734 (> 1.0)
    k, magnitude = detector.detect(rates, 0.3, 1.0)
    assert k == 4 and magnitude == pytest.approx(1.734)
    # a peak below the threshold is no impact
    assert detector.detect([0.0, 1.0, 0.0], 0.3, 1.0)[0] == -1
    # the online detector (one update per tick, a batch of two) agrees
    det = detector.ImpactDetector(2, 0.3, 1.0)
    hits = [det.update(np.array([r, -r])) for r in rates]
    assert [h.tolist() for h in hits] == [[False, False]] * 4 + [[True, True]]
    np.testing.assert_allclose(det.magnitude, [1.734, 1.734])
    assert det.tick.tolist() == [4, 4]


def test_sigmoid_switch() -> None:
    assert detector.brace_probability(1.5, 1.5) == pytest.approx(0.5)
    assert detector.brace_probability(1.6, 1.5) == pytest.approx(1.0 / (1.0 + math.exp(-5.0)))
    assert detector.brace_probability(1.4, 1.5) == pytest.approx(1.0 / (1.0 + math.exp(5.0)))
    p = detector.brace_probability(np.linspace(0, 3, 31), 1.5)
    assert np.all(np.diff(p) >= 0) and p[0] < 1e-30 and p[-1] == pytest.approx(1.0)


def test_stiffness_mapping_is_linear_and_bounded() -> None:
    b = brace.BraceParams()
    kp, pwm = brace.stiffness_gains(np.array([0.0, 0.5, 1.0]), b)
    np.testing.assert_allclose(kp, [20.0, 85.0, 150.0])
    np.testing.assert_allclose(pwm, [b.pwm_low, 0.5 * (b.pwm_low + b.pwm_high), b.pwm_high])
    # θ = 1's stall current is the driver's 8 A limit
    assert b.pwm_high * P.supply_voltage / P.arm_motor_resistance == pytest.approx(P.arm_current_limit, rel=0.02)
    for bad in (-0.1, 1.1, math.nan):
        with pytest.raises(ValueError):
            brace.stiffness_gains(bad, b)
    assert set(brace.SOURCES) == {f.name for f in dataclasses.fields(b)}
    for name, src in brace.SOURCES.items():
        if src.range is not None:
            assert src.range[0] <= getattr(b, name) <= src.range[1], name


def test_brace_configuration_meets_the_floor_in_time() -> None:
    b = brace.BraceParams()
    # the hands meet the floor at the contact pitch (0.58 rad), reached ~1/4 s after the impact
    s = brace.brace_shoulder(0.58, b.elbow, P)
    assert brace.hand_floor_gap(0.58, s, b.elbow, P) == pytest.approx(0.0, abs=1e-12)
    assert abs(s - b.shoulder) < 0.01
    assert brace.hand_floor_gap(0.0, 0.0, 0.0, P) > 0.0  # hanging arms clear the floor upright
    # reachable at the speed limit within the 0.2 s between the response and the contact
    assert max(abs(b.shoulder), abs(b.elbow)) / P.joint_speed_limit < 0.2
    pos, vel = brace.brace_reference(np.array([-1.0, 0.0, 0.1, 10.0]), np.zeros(8), np.full(8, 0.7), 3.5)
    np.testing.assert_allclose(pos[:, 0], [0.0, 0.0, 0.35, 0.7])
    np.testing.assert_allclose(vel[:, 0], [0.0, 3.5, 3.5, 0.0])


def test_voltage_variant_reproduces_power_mode() -> None:
    """A voltage command through the PD driver (k_p = 0, k_d = K²/R) equals the power mode."""
    from varisk_cli.sim.engine import simulate_batch
    from varisk_cli.sim.policy_controllers import ExponentialArms
    from varisk_cli.tasks.ubot_variable_risk import DORSAL_LATERAL

    theta = np.array([[3.0, 2.0, 8.0]])
    power = ExponentialArms(theta, P, DORSAL_LATERAL, 0.25)

    class Through:
        mode: Literal["pd", "power"] = "pd"

        def __init__(self) -> None:
            self.variant = np.zeros(1, dtype=int)

        def model_variants(self, m):
            return [brace.voltage_variant(m, P)]

        def __call__(self, obs):
            return brace.voltage_reference(power(obs), P)

    a = simulate_batch(P, power, 9.9, [np.random.default_rng(3)], 1.2)
    b = simulate_batch(P, Through(), 9.9, [np.random.default_rng(3)], 1.2)
    np.testing.assert_allclose(b.pitch, a.pitch, atol=1e-6)
    np.testing.assert_allclose(b.arm_q, a.arm_q, atol=1e-5)


def test_belt_joints_pass_at_most_their_slip_torque() -> None:
    from varisk_cli.sim.model import ARM_JOINTS, build_model

    m = build_model(P, "pd")
    d = damage.DamageParams(belt_slip_torque=3.0)
    capped = brace.belt_variant(m, P, d)
    stiff = brace.stiff_variant(capped, P, 150.0, 0.31)
    for j, name in enumerate(ARM_JOINTS):
        i = m.actuator(name).id
        limit = capped.actuator_forcerange[i][1] * P.arm_gear
        if j in d.belt_joints:
            assert limit == pytest.approx(3.0) and stiff.actuator_forcerange[i][1] * P.arm_gear == pytest.approx(3.0)
        else:
            assert limit == pytest.approx(P.arm_current_limit * P.arm_motorconst * P.arm_gear)
    # the PWM ceiling's current limit: 0.06 · 13.1 V / R at θ = 0
    soft = brace.stiff_variant(capped, P, 20.0, 0.06)
    elbow = m.actuator("l_elbow").id
    assert soft.actuator_forcerange[elbow][1] == pytest.approx(0.06 * P.supply_voltage / P.arm_motor_resistance * P.arm_motorconst)
    assert m.actuator_forcerange[elbow][1] == pytest.approx(P.arm_current_limit * P.arm_motorconst)  # the base is untouched


def test_cable_outlasts_its_drive_at_stall() -> None:
    """The elbow cable's mean strength exceeds the torque its own drive passes at the current limit
    (26.7 N·m): a weaker cable would break whenever the arm stalls, e.g. in every full-power 4.4.3
    trial (experiments/ubot_bracing/cable_loads.py), which the thesis ran without a failure."""
    d = damage.DamageParams()
    stall = P.arm_current_limit * P.arm_motorconst * P.arm_gear
    assert stall == pytest.approx(26.7, abs=0.05)
    assert d.strength_mean - d.strength_sd > stall
