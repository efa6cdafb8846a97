"""The lift-hold fact (`varisk_cli.sim.lift_hold`): the firm LQR carries the bottle, a loose one does not."""

from __future__ import annotations

import math

from varisk_cli.sim.calibration import apply
from varisk_cli.sim.lift_hold import LIFT_START, held_fraction, held_poses, lift_params
from varisk_cli.sim.params import UbotParams


def test_the_lift_start_pose_is_put_on_the_right_arm() -> None:
    p = lift_params(UbotParams())
    assert (p.arm_initial[4], p.arm_initial[7]) == LIFT_START
    assert p.arm_initial[:4] == UbotParams().arm_initial[:4]


def test_the_default_lqr_holds_an_open_elbow_pose_that_a_loose_one_drops() -> None:
    pose = [(1.5, 0.8)]  # bottle held out in front, elbow opened
    firm = held_poses(UbotParams(), poses=pose, hold=2.0)[0]
    assert not firm["fell"] and math.isnan(firm["fail_time"]) and firm["pitch_end"] < 0.0  # leans back against it
    loose = held_poses(apply(UbotParams(), {"lqr_wheel_scale": 0.104}), poses=pose, hold=2.0)[0]
    assert loose["fell"] and loose["fail_time"] < 5.0
    assert held_fraction(UbotParams(), poses=pose, hold=2.0) == 1.0
