"""The joint calibration objective: parameterisation, targets, a tiny measurement, and its run config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from varisk_cli.config import load_config
from varisk_cli.sim.calibration import (
    ARM_SPLIT,
    FIXED_GRID,
    FREE,
    HIGH_IMPACT,
    TARGETS,
    TERMS,
    TOTAL_MASS,
    VR_IMPACT,
    Target,
    apply,
    failure_order,
    half_point,
    objective,
)
from varisk_cli.sim.params import UbotParams

ROOT = Path(__file__).resolve().parents[2]


def test_target_loss_is_the_distance_to_the_interval() -> None:
    t = Target(0.3, 0.7, "")
    assert t.loss(0.5) == 0.0 and t.loss(0.2) == pytest.approx(0.1) and t.loss(1.0) == pytest.approx(0.3)
    assert TARGETS["arms_14"].loss(0.0) == 0.0 and TARGETS["arms_14"].loss(0.25) == 0.25


def test_facts_sit_inside_the_thesis_measurement_errors() -> None:
    # 6.7 ± 1.0 Ns (3.3.2) and 9.9 ± 0.8 Ns (4.4.3): the calibration's tolerance (issue 24)
    assert 5.7 <= HIGH_IMPACT <= 7.7 and 9.1 <= VR_IMPACT <= 10.7
    assert HIGH_IMPACT in FIXED_GRID and list(FIXED_GRID) == sorted(FIXED_GRID)
    cfg = load_config(ROOT / "configs" / "ubot_variable_risk.yaml", [])
    assert cfg.task.params["momentum"] == VR_IMPACT
    assert load_config(ROOT / "configs" / "ubot_impact_high.yaml", []).task.params["momentum"] == HIGH_IMPACT


def test_half_point_interpolates_the_first_crossing() -> None:
    grid = (7.0, 7.5, 8.0, 8.5)
    assert half_point(grid, np.array([1.0, 0.75, 0.25, 0.0])) == pytest.approx(7.75)
    assert half_point(grid, np.array([1.0, 0.5, 0.4, 0.0])) == pytest.approx(7.5)  # exactly half at 7.5
    assert half_point(grid, np.ones(4)) == 8.5 and half_point(grid, np.zeros(4)) == 7.0


def test_failure_order_counts_the_pairs_in_fig_4_6_order() -> None:
    costs = np.array([21.0, 23.0, 11.0, 22.5, 12.0])
    failed = np.array([True, True, False, False, False])
    frac, cheapest_failure, dearest_recovery = failure_order(costs, failed)
    # failures 21, 23 against recoveries 11, 22.5, 12: 21 < 22.5 breaks one of six pairs
    assert frac == pytest.approx(5 / 6) and cheapest_failure == 21.0 and dearest_recovery == 22.5
    assert failure_order(costs, np.zeros(5, dtype=bool))[0] == 1.0


def test_apply_keeps_19_kg_and_splits_the_arm() -> None:
    p = apply(UbotParams(), {"arm_mass": 2.0, "lqr_wheel_scale": 0.5, "wheel_gear": 60.0})
    arm = p.upper_arm_mass + p.forearm_mass + p.hand_mass
    assert arm == pytest.approx(2.0)
    assert (p.upper_arm_mass, p.forearm_mass, p.hand_mass) == pytest.approx(tuple(2.0 * f for f in ARM_SPLIT))
    total = p.base_mass + 2 * p.wheel_mass + p.torso_mass + p.head_mass + 2 * arm
    assert total == pytest.approx(TOTAL_MASS)
    assert p.lqr_q == pytest.approx((200.0, 5.0, 10.0, 5.0)) and p.wheel_gear == 60.0


def test_objective_measures_every_fact_on_a_tiny_budget() -> None:
    theta = {k: 0.5 * (f.low + f.high) for k, f in FREE.items()}
    out = objective(theta, np.random.default_rng(0), n_fixed=1, n_policy=1, horizon=1.0, lift_poses=1, lift_hold=0.5)
    assert set(out) == set(TERMS)
    assert all(0.0 <= out[k] <= 1.0 for k in TARGETS)
    assert {"fixed_vr", "best_vr", "failures_cost_more", "fixed_high"} <= set(TERMS)
    assert out["loss"] == pytest.approx(sum(t.loss(out[k]) for k, t in TARGETS.items()))
    with pytest.raises(ValueError, match="unknown calibration parameters"):
        objective({"wheel_radius": 0.1}, np.random.default_rng(0))


def test_calibration_config_searches_exactly_the_free_parameters() -> None:
    cfg = load_config(ROOT / "configs" / "ubot_calibration.yaml", [])
    bounds = cfg.policy.bounds
    assert bounds is not None
    assert set(bounds) == set(FREE)
    for k, (lo, hi) in bounds.items():
        assert (lo, hi) == (FREE[k].low, FREE[k].high)
    assert list(cfg.task.params["terms"]) == list(TERMS)
