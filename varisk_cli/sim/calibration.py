"""The joint calibration of the simulated uBot-5 against every thesis fact at once.

A handful of `UbotParams` fields are not given by the thesis or a datasheet. They are identified
together, inside stated physical ranges (`FREE`), by minimising one objective over all the facts
the model must reproduce (`TARGETS`): fixed-arm recovery rates at 5.6, 6.7, 9.9 and 14 Ns, the
forward direction of the fixed-arm falls at 6.7 Ns, recovery by an arm response at 6.7 Ns (ch. 3),
the best exponential-power policy at 9.9 Ns (4.4.3, 6.2), a gamble among those policies, no
recovery at 14 Ns whatever the arms do (6.3), and the fixed LQR carrying the heavy lift's 1 kg
bottle in the lift's poses (3.3.1, 5.3; `varisk_cli.sim.lift_hold`).

`objective` has the signature of varisk's ``python`` task, so the calibration is itself a varisk
run (``configs/ubot_calibration.yaml``: CMA-ES over `FREE`): every candidate, its measured rates
and its loss are stored in the run's HDF5 like any other trial. Episodes use fixed seeds (common
random numbers): the objective is a deterministic function of the parameters, so the ``rng``
argument is not used, and differences between candidates are not sampling noise.

Each fact's loss is its distance to the target interval (0 inside); the objective is their sum.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from varisk_cli.sim.arms import ArmController, HoldArms
from varisk_cli.sim.engine import BatchResult, simulate_batch
from varisk_cli.sim.params import UbotParams
from varisk_cli.sim.policy_controllers import ExponentialArms, SplineArms

Array = np.ndarray

#: Per-arm mass split of `arm_mass` into upper arm (shoulder roll/yaw motors), forearm (elbow motor and
#: gearhead) and the spherical endpoint with its mount; assumed.
ARM_SPLIT = (0.44, 0.36, 0.20)
#: Total robot mass (kg); thesis sec. 3.3.1. The torso takes what the other bodies leave.
TOTAL_MASS = 19.0
#: The LQR's state weights at scale 1 for (pitch, pitch rate, wheel x, wheel ẋ); the wheel terms are
#: scaled by ``lqr_wheel_scale``.
LQR_Q_BASE = (200.0, 5.0, 20.0, 10.0)
#: Dorsal pitch and outward lateral arm power directions in `ARM_JOINTS` order (4.4.3).
DORSAL_LATERAL = (-1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0)


@dataclass(frozen=True)
class Free:
    """One identified parameter: its physical range and why that range."""

    low: float
    high: float
    why: str


FREE: dict[str, Free] = {
    "wheel_gear": Free(50.0, 100.0, "wheel planetary gear ratio (standard ratios of 32-42 mm gearheads); with the "
                                     "motor's 6600 rpm it sets the top speed, 0.62-1.24 m/s"),
    "wheel_motor_resistance": Free(0.3, 2.0, "terminal resistance of a 12 V 35-40 mm brushed wheel motor (Ω)"),
    "arm_mass": Free(1.5, 2.5, "mass of one 4-DoF arm with its four motors and gearheads (kg)"),
    "arm_motor_resistance": Free(0.5, 2.0, "terminal resistance of a 12 V 25-35 mm brushed arm motor (Ω)"),
    "lqr_wheel_scale": Free(0.05, 1.0, "scale of the LQR's wheel position/velocity weights (a documented design "
                                        "choice: how hard the fixed LQR holds its place)"),
    "impact_height": Free(0.40, 0.50, "bob centre height at the strike, the 'upper torso' (m)"),
}


def apply(base: UbotParams, values: Mapping[str, float]) -> UbotParams:
    """`UbotParams` with the identified values of `FREE` (names as its keys) applied."""
    p = dict(values)
    change: dict[str, Any] = {}
    if "arm_mass" in p:
        m = float(p.pop("arm_mass"))
        up, fore, hand = (m * f for f in ARM_SPLIT)
        change.update(upper_arm_mass=up, forearm_mass=fore, hand_mass=hand)
        rest = base.base_mass + 2 * base.wheel_mass + base.head_mass + 2 * m
        change["torso_mass"] = TOTAL_MASS - rest
    if "lqr_wheel_scale" in p:
        s = float(p.pop("lqr_wheel_scale"))
        change["lqr_q"] = (LQR_Q_BASE[0], LQR_Q_BASE[1], LQR_Q_BASE[2] * s, LQR_Q_BASE[3] * s)
    change.update({k: float(v) for k, v in p.items()})
    return dataclasses.replace(base, **change)


@dataclass(frozen=True)
class Target:
    """A fact as an interval of the measured fraction, and what it measures."""

    low: float
    high: float
    doc: str

    def loss(self, x: float) -> float:
        return max(0.0, self.low - x, x - self.high)


TARGETS: dict[str, Target] = {
    "fixed_5.6": Target(0.95, 1.0, "fixed arms recover from 5.6 Ns (3.3.2)"),
    "fixed_6.7": Target(0.30, 0.70, "fixed arms recover about half the time at 6.7 Ns (3.4.2: 5/10)"),
    "forward_6.7": Target(0.80, 1.0, "fixed-arm falls at 6.7 Ns are forward falls (Fig. 3.4)"),
    "arms_6.7": Target(0.90, 1.0, "an arm response recovers at 6.7 Ns (3.4.2: 10/10)"),
    "fixed_9.9": Target(0.0, 0.05, "fixed arms fail at 9.9 Ns (4.4.3)"),
    "best_9.9": Target(0.80, 1.0, "the best exponential-power policy recovers at 9.9 Ns (4.4.3, 6.2)"),
    "gamble_9.9": Target(0.30, 0.70, "some exponential-power policy is a gamble at 9.9 Ns (4.4.3)"),
    "arms_14": Target(0.0, 0.0, "no arm policy recovers at 14 Ns (6.3)"),
    "lift_hold": Target(1.0, 1.0, "the fixed LQR stands with the 1 kg bottle held in every lift pose (3.3.1, 5.3)"),
}

#: Arm responses of ch. 3 tried at 6.7 Ns: [alpha_shoulder, alpha_elbow, t_wp, t_f] as offsets from
#: the arm pose (θ_high of sec. 3.4 and two longer backward swings).
SPLINES = ((-0.562, -0.562, 0.16, 1.478), (-0.9, -0.5, 0.25, 1.2), (-1.2, -0.3, 0.32, 1.0))
#: Exponential policies [lam_left, lam_right, lam_lateral] tried at 9.9 Ns.
EXPONENTIALS = ((1, 1, 15), (2, 2, 15), (4, 4, 15), (8, 8, 15), (15, 15, 15), (8, 2, 15), (2, 2, 2), (4, 4, 1),
                (15, 15, 1), (15, 1, 3))


def forward_falls(r: BatchResult) -> np.ndarray:
    """(B,) the episode failed and fell forward (its forward pitch excursion exceeds the backward one),
    the direction of the thesis' falls (Fig. 3.4: the safety rig catches a forward fall)."""
    return r.failed & (np.nanmax(r.pitch, axis=1) > -np.nanmin(r.pitch, axis=1))


def _seeds(tag: int, n: int, seed: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in np.random.SeedSequence([seed, tag]).spawn(n)]


def _rates(p: UbotParams, ctl: ArmController, momentum: float, n_policies: int, n: int, tag: int, seed: int,
           horizon: float) -> tuple[Array, Any]:
    r = simulate_batch(p, ctl, momentum, _seeds(tag, n_policies * n, seed), horizon)
    ok = (~r.failed & ~r.diverged).reshape(n_policies, n)
    return ok.mean(axis=1), r


def measure(p: UbotParams, *, n_fixed: int = 16, n_policy: int = 6, seed: int = 0,
            horizon: float = 4.1, lift_poses: int | None = None, lift_hold: float = 7.0) -> dict[str, float]:
    """Measured fractions of every fact in `TARGETS` (fixed seeds per fact), plus details.

    ``lift_poses``: how many of `varisk_cli.sim.lift_hold.HOLD_POSES` the lift fact holds (all by
    default; the last ones are the open-elbow poses that fall first), each ``lift_hold`` s after a
    3 s move."""
    from varisk_cli.sim.lift_hold import HOLD_POSES, held_fraction

    out: dict[str, float] = {}
    for mom in (5.6, 6.7, 9.9, 14.0):
        ok, r = _rates(p, HoldArms(p), mom, 1, n_fixed, int(mom * 10), seed, horizon)
        out[f"fixed_{mom:g}"] = float(ok[0])
        if mom == 6.7:
            fails = int(r.failed.sum())
            out["forward_6.7"] = int(forward_falls(r).sum()) / fails if fails else 1.0
    nominal = np.asarray(p.arm_initial)[[0, 3]]
    th = np.repeat(np.asarray(SPLINES, dtype=float), n_policy, axis=0)
    ok, _ = _rates(p, SplineArms(th, p, nominal), 6.7, len(SPLINES), n_policy, 671, seed, horizon)
    out["arms_6.7"] = float(ok.max())
    th = np.repeat(np.asarray(EXPONENTIALS, dtype=float), n_policy, axis=0)
    ok, _ = _rates(p, ExponentialArms(th, p, DORSAL_LATERAL, 0.25), 9.9, len(EXPONENTIALS), n_policy, 991, seed,
                   horizon)
    best = np.argsort(-ok, kind="stable")[:2]
    out["best_9.9"] = float(ok[best[0]])
    out["best_9.9_policy"] = float(best[0])
    out["gamble_9.9"] = min((float(x) for x in ok), key=lambda x: TARGETS["gamble_9.9"].loss(x))
    th = np.repeat(np.asarray(EXPONENTIALS, dtype=float)[best], n_policy, axis=0)
    ok14, _ = _rates(p, ExponentialArms(th, p, DORSAL_LATERAL, 0.25), 14.0, len(best), n_policy, 1401, seed, horizon)
    out["arms_14"] = float(ok14.max())
    poses = HOLD_POSES if lift_poses is None else HOLD_POSES[len(HOLD_POSES) - lift_poses:]
    out["lift_hold"] = held_fraction(p, poses=poses, hold=lift_hold)
    out["loss"] = float(sum(t.loss(out[k]) for k, t in TARGETS.items()))
    return out


#: Cost terms the calibration run stores: the total loss, then every fact's measured fraction.
TERMS: tuple[str, ...] = ("loss", *TARGETS)


def objective(theta: Mapping[str, float], rng: np.random.Generator, *, n_fixed: int = 16, n_policy: int = 6,
              seed: int = 0, horizon: float = 4.1, base: Mapping[str, Any] | None = None,
              lift_poses: int | None = None, lift_hold: float = 7.0) -> dict[str, float]:
    """varisk ``python``-task function: θ (the `FREE` names) → {"loss", one term per fact}.

    ``rng`` is unused: episodes use fixed seeds (module docstring). ``base``: UbotParams field
    overrides applied before θ.
    """
    del rng
    unknown = sorted(set(theta) - set(FREE))
    if unknown:
        raise ValueError(f"unknown calibration parameters {unknown}; known: {sorted(FREE)}")
    p = apply(dataclasses.replace(UbotParams(), **dict(base or {})), theta)
    m = measure(p, n_fixed=n_fixed, n_policy=n_policy, seed=seed, horizon=horizon, lift_poses=lift_poses,
                lift_hold=lift_hold)
    if not math.isfinite(m["loss"]):
        raise ValueError("calibration loss is not finite")
    return {k: m[k] for k in TERMS}
