"""Can the fixed LQR carry the 1 kg bottle? Slow lifts to held poses, noise-free (thesis 3.3.1, 5.3).

The thesis' balance LQR "has proved to be very robust throughout five years of frequent usage"
(3.3.1) and its lifts fell 3 times in 30 (5.3.1): a robot that cannot stand with the bottle held in
the lift's poses is not that robot. `held_poses` moves the bottle slowly from the lift's start pose
to each of `HOLD_POSES` (a straight joint-space line in three equal segments of ``move`` / 3 s,
tracked by the joint PD drivers) and holds it there for ``hold`` s, with no sensor noise and no
sway, and reports whether the robot stayed up and where it settled. The heavy-lifting study
(``experiments/ubot_heavy_lifting``) prints it; the joint calibration (`varisk_cli.sim.calibration`)
counts the poses held as one of its facts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from varisk_cli.policies.lift_spline import LiftSpline
from varisk_cli.sim.bottle import BottleParams
from varisk_cli.sim.lift import R_ELBOW, R_SHOULDER, simulate_lift
from varisk_cli.sim.lift_arms import LiftArms
from varisk_cli.sim.params import UbotParams

#: Right-arm poses (shoulder pitch, elbow; rad) along and around the lift: the straight line's from
#: the start to the goal pose, folded-elbow ones, and the goal pose itself.
HOLD_POSES: tuple[tuple[float, float], ...] = (
    (0.11, 1.78), (0.5, 1.78), (0.6, 2.2), (0.5, 1.3), (0.86, 1.3), (1.13, 1.1), (1.5, 0.8), (1.8, 1.6),
    (1.9, 0.83), (2.4, 0.6), (2.95, 0.35))
#: The lift's start pose (right shoulder, elbow; rad): the `lift_spline` policy's default.
LIFT_START = (float(LiftSpline.settings_doc["start_shoulder"][0]), float(LiftSpline.settings_doc["start_elbow"][0]))


def lift_params(p: UbotParams, start: Sequence[float] = LIFT_START) -> UbotParams:
    """``p`` with the right arm at the lift's start pose (what the `ubot_lift` task simulates)."""
    arms = list(p.arm_initial)
    arms[R_SHOULDER], arms[R_ELBOW] = float(start[0]), float(start[1])
    return dataclasses.replace(p, arm_initial=tuple(arms))


def held_poses(p: UbotParams, bottle: BottleParams | None = None, *,
               poses: Sequence[tuple[float, float]] = HOLD_POSES, start: Sequence[float] = LIFT_START,
               move: float = 3.0, hold: float = 17.0, settle: float = 6.0) -> list[dict[str, Any]]:
    """For each pose: move there in ``move`` s, hold ``hold`` s, noise-free. ``p`` is the robot with
    any arm pose (the right arm is put at ``start``). Rows: pose, fell, fail_time (s, NaN if it
    stood), pitch_end (rad), wheel_x_end (m from the start), max_wheel_current (A)."""
    bottle = BottleParams() if bottle is None else bottle
    quiet = dataclasses.replace(lift_params(p, start), sway_amplitude=0.0, pitch_noise=0.0, gyro_noise=0.0,
                                accel_noise=0.0)
    rows = []
    for sh, el in poses:
        pol = LiftSpline(dict(LiftSpline.default_bounds), start_shoulder=float(start[0]), start_elbow=float(start[1]),
                         end_shoulder=sh, end_elbow=el)
        s, e = pol.start, pol.end
        seg = move / 3.0
        th = np.array([[*(s + (e - s) / 3), *(s + 2 * (e - s) / 3), seg, seg, seg]])
        r = simulate_lift(quiet, bottle, LiftArms(th, quiet, pol), [np.random.default_rng(0)], move + hold,
                          goal_height=9.0, settle=settle)
        rows.append({"pose": [sh, el], "fell": bool(r.failed[0]), "fail_time": float(r.fail_time[0]),
                     "pitch_end": float(r.pitch[0][-1]), "wheel_x_end": float(r.wheel_x[0][-1]),
                     "max_wheel_current": float(np.abs(r.current[0][:, :2]).max())})
    return rows


def held_fraction(p: UbotParams, **kwargs: Any) -> float:
    """Fraction of the poses (`held_poses`) in which the loaded robot stays up."""
    rows = held_poses(p, **kwargs)
    return sum(not r["fell"] for r in rows) / len(rows)
