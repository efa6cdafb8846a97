"""The parameter table of `varisk_cli.sim.params`: every field sourced, every value in its range."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from varisk_cli.sim.calibration import FREE, TOTAL_MASS, apply
from varisk_cli.sim.params import SOURCES, UbotParams

P = UbotParams()


def test_every_field_has_a_source() -> None:
    names = {f.name for f in dataclasses.fields(UbotParams)}
    assert names == set(SOURCES)
    assert all(s.origin in {"thesis", "class", "assumed", "identified", "numerics"} for s in SOURCES.values())


@pytest.mark.parametrize("name", sorted(n for n, s in SOURCES.items() if s.range is not None))
def test_value_lies_in_its_stated_range(name: str) -> None:
    lo, hi = SOURCES[name].range  # type: ignore[misc]
    value = getattr(P, name)
    assert lo - 1e-12 <= value <= hi + 1e-12, f"{name} = {value} outside [{lo}, {hi}]"


def test_total_mass_is_the_thesis_19_kg() -> None:
    total = P.base_mass + 2 * P.wheel_mass + P.torso_mass + P.head_mass + 2 * (
        P.upper_arm_mass + P.forearm_mass + P.hand_mass)
    assert total == pytest.approx(TOTAL_MASS, abs=1e-9)


def test_defaults_are_the_calibration_applied_to_themselves() -> None:
    """The identified defaults are one point of the calibration's parameterisation."""
    arm = P.upper_arm_mass + P.forearm_mass + P.hand_mass
    scale = P.lqr_q[2] / 20.0
    values = {"wheel_gear": P.wheel_gear, "wheel_motor_resistance": P.wheel_motor_resistance, "arm_mass": arm,
              "arm_motor_resistance": P.arm_motor_resistance, "lqr_wheel_scale": scale,
              "impact_height": P.impact_height}
    assert set(values) == set(FREE)
    for k, v in values.items():
        assert FREE[k].low <= v <= FREE[k].high, k
    again = apply(P, values)
    for f in dataclasses.fields(UbotParams):
        assert np.allclose(getattr(again, f.name), getattr(P, f.name), rtol=1e-12, atol=0), f.name


def test_motor_constants_are_consistent() -> None:
    """k_t = k_e, and the no-load speeds at 13.1 V are V/k_e: 5π/4 rad/s at the arm joints (3.3.3)."""
    assert P.supply_voltage / (P.arm_motorconst * P.arm_gear) == pytest.approx(5 * np.pi / 4)
    assert P.supply_voltage / P.wheel_motorconst == pytest.approx(P.wheel_motor_no_load_speed)
    assert P.wheel_no_load_speed == pytest.approx(P.wheel_motor_no_load_speed / P.wheel_gear)
