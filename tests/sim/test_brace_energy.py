"""The brace's delivered arm power respects the stiffness policy's PWM ceiling (sim/brace.py)."""

from __future__ import annotations

import numpy as np

from varisk_cli.config import load_config
from varisk_cli.factory import build_task, task_spec
from varisk_cli.seeding import rng_from_seed
from varisk_cli.sim.brace import BraceArms, stiffness_gains
from varisk_cli.tasks.ubot_brace import UbotBrace


def test_delivered_power_below_the_pwm_ceiling_after_the_reach() -> None:
    """Once the stiffness applies, a motor driven (V·I > 0) at PWM p has |V| <= p·13.1 V and
    |I| <= p·13.1 V / R, so it takes at most p²·13.1²/R: 1.24 W at θ = 0. A back-driven motor
    (V·I < 0) may carry the current limit at a higher |V|: it generates, and is not counted."""
    cfg = load_config("configs/ubot_brace.yaml", ["task.params.horizon=0.8"])
    task = build_task(task_spec(cfg))
    assert isinstance(task, UbotBrace)
    p = task.sim_params
    res = task.simulate(np.zeros((2, 1)), [rng_from_seed(11), rng_from_seed(12)])
    _, pwm = stiffness_gains(0.0, task.brace)
    vmax = float(pwm) * p.supply_voltage
    reach = BraceArms(np.zeros((1, 1)), p, task.brace, task.damage).reach_time
    after = res.t[None, :] >= res.impact_time[:, None] + p.response_delay + reach + 0.02
    v, i = res.voltage[:, :, 3:], res.current[:, :, 3:]
    driven = (v * i > 0.0) & after[:, :, None]
    assert driven.any() and (v * i < 0.0)[after].any()  # both happen during a soft brace
    assert np.all(np.abs(v[driven]) <= vmax * (1 + 1e-6))
    assert np.all(np.abs(i[driven]) <= vmax / p.arm_motor_resistance * (1 + 1e-6))
    assert np.max((v * i)[driven]) <= vmax**2 / p.arm_motor_resistance * (1 + 1e-6)
