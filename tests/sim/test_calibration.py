"""The joint calibration objective: parameterisation, targets, a tiny measurement, and its run config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from varisk_cli.config import load_config
from varisk_cli.sim.calibration import ARM_SPLIT, FREE, TARGETS, TERMS, TOTAL_MASS, Target, apply, objective
from varisk_cli.sim.params import UbotParams

ROOT = Path(__file__).resolve().parents[2]


def test_target_loss_is_the_distance_to_the_interval() -> None:
    t = Target(0.3, 0.7, "")
    assert t.loss(0.5) == 0.0 and t.loss(0.2) == pytest.approx(0.1) and t.loss(1.0) == pytest.approx(0.3)
    assert TARGETS["arms_14"].loss(0.0) == 0.0 and TARGETS["arms_14"].loss(0.25) == 0.25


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
