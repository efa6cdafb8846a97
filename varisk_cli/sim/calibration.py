"""The joint calibration of the simulated uBot-5 against every thesis fact at once.

A handful of `UbotParams` fields are not given by the thesis or a datasheet. They are identified
together, inside stated physical ranges (`FREE`), by minimising one objective over all the facts
the model must reproduce (`TARGETS`). The thesis gives its impacts with measurement errors, 6.7 ±
1.0 Ns (3.3.2) and 9.9 ± 0.8 Ns (4.4.3), and those errors are the calibration's tolerance: the
facts are stated at impacts inside them. So: fixed arms recover from 5.6 Ns; their 50 %-survival
impact (3.4.2: 5/10 at "6.7" Ns) lies inside 5.7-7.7 Ns; their falls are forward falls (Fig. 3.4);
an arm response recovers at the ch. 3 high impact (`HIGH_IMPACT`); at the 4.4.3 impact
(`VR_IMPACT`, the lower bound of 9.9 ± 0.8 Ns) fixed arms fail, the best exponential-power policy
recovers nearly always and some policy is a gamble; every failure there costs more than every
recovery (Fig. 4.6: the shaded top region holds all failed trials); no arm policy recovers at
14 Ns (6.3); and the fixed LQR carries the heavy lift's 1 kg bottle in the lift's poses (3.3.1,
5.3; `varisk_cli.sim.lift_hold`).

`objective` has the signature of varisk's ``python`` task, so the calibration is itself a varisk
run (``configs/ubot_calibration.yaml``: CMA-ES over `FREE`): every candidate, its measured rates
and its loss are stored in the run's HDF5 like any other trial. Episodes use fixed seeds (common
random numbers): the objective is a deterministic function of the parameters, so the ``rng``
argument is not used, and differences between candidates are not sampling noise.

Each fact's loss is its distance to the target interval (0 inside); the objective is their sum.
`measure` also reports the fixed arms' 50 % point (``fixed_half``, Ns), which the thesis' errors
place inside 5.7-7.7 Ns.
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


#: The ch. 3 high impact (Ns): the thesis' 6.7 ± 1.0 Ns at the model's measured fixed-arm 50 % point,
#: which lies at the upper bound of that error (experiments/ubot_calibration; configs/ubot_impact_high.yaml).
HIGH_IMPACT = 7.7
#: The 4.4.3 impact (Ns): the lower bound of the thesis' 9.9 ± 0.8 Ns, where the model's arms have
#: the authority the experiment needs (configs/ubot_variable_risk.yaml).
VR_IMPACT = 9.1
#: Momenta (Ns) of the fixed-arm recovery curve whose 50 % crossing is `fixed_half`: dense around
#: the model's transition (≈ 7.5-8.0 Ns), a coarse point at each end.
FIXED_GRID = (6.7, 7.3, 7.5, 7.6, 7.7, 7.8, 7.9, 8.1, 8.5)

TARGETS: dict[str, Target] = {
    "fixed_5.6": Target(0.95, 1.0, "fixed arms recover from 5.6 Ns (3.3.2)"),
    "fixed_high": Target(0.30, 0.70, f"fixed arms recover about half the time at the high impact, {HIGH_IMPACT:g} Ns "
                                     "inside 6.7 ± 1.0 (3.3.2, 3.4.2: 5/10)"),
    "forward_falls": Target(0.80, 1.0, "fixed-arm falls near the 50 % point are forward falls (Fig. 3.4)"),
    "arms_high": Target(0.90, 1.0, f"an arm response recovers at the high impact, {HIGH_IMPACT:g} Ns (3.4.2: 10/10)"),
    "fixed_vr": Target(0.0, 0.05, f"fixed arms fail at the 4.4.3 impact, {VR_IMPACT:g} Ns (4.4.3)"),
    "best_vr": Target(0.95, 1.0, f"the best exponential-power policy recovers at {VR_IMPACT:g} Ns (4.4.3, 6.2; "
                                 "CB(2) prefers it to a certain failure only above ~80 %)"),
    "gamble_vr": Target(0.30, 0.70, f"some exponential-power policy is a gamble at {VR_IMPACT:g} Ns (4.4.3)"),
    "failures_cost_more": Target(1.0, 1.0, f"every failure costs more than every recovery at {VR_IMPACT:g} Ns "
                                           "(Fig. 4.6): the fraction of (failure, recovery) pairs so ordered"),
    "arms_14": Target(0.0, 0.0, "no arm policy recovers at 14 Ns (6.3)"),
    "lift_hold": Target(1.0, 1.0, "the fixed LQR stands with the 1 kg bottle held in every lift pose (3.3.1, 5.3)"),
}

#: Arm responses of ch. 3 tried at 6.7 Ns: [alpha_shoulder, alpha_elbow, t_wp, t_f] as offsets from
#: the arm pose (θ_high of sec. 3.4 and two longer backward swings).
SPLINES = ((-0.562, -0.562, 0.16, 1.478), (-0.9, -0.5, 0.25, 1.2), (-1.2, -0.3, 0.32, 1.0))
#: The symmetric grid λ = [a, a, b] (both arms' dorsal power a, the lateral b) where
#: `experiments/ubot_calibration/authority.py --window` maps the policy space; the gamble fact looks
#: for its policy here as well as in `EXPONENTIALS` (chosen at 9.9 Ns, where the gambles were
#: low-λ; at 9.1 Ns the band of gambles lies at a ≈ 8).
WINDOW_DORSAL = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 8.0, 15.0)
WINDOW_LATERAL = (1.0, 3.0, 8.0, 15.0)
WINDOW = tuple((d, d, lat) for d in WINDOW_DORSAL for lat in WINDOW_LATERAL)
#: Exponential policies [lam_left, lam_right, lam_lateral] tried at the 4.4.3 impact.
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


def half_point(momenta: tuple[float, ...], rates: Array) -> float:
    """The momentum (Ns) where a recovery curve first falls below 1/2, linearly interpolated between
    the grid points around the crossing; the grid's ends when the curve does not cross inside it
    (so the loss stays finite: a value at an end means "at or beyond")."""
    r = np.asarray(rates, dtype=float)
    below = np.flatnonzero(r < 0.5)
    if below.size == 0:
        return float(momenta[-1])
    k = int(below[0])
    if k == 0:
        return float(momenta[0])
    m0, m1, r0, r1 = momenta[k - 1], momenta[k], r[k - 1], r[k]
    return float(m0 + (r0 - 0.5) / (r0 - r1) * (m1 - m0))


def impact_costs(r: BatchResult, pre_impact: float = 0.6, horizon: float = 3.5, record_hz: float = 100.0) -> Array:
    """(B,) eq. 4.43's cost of each episode, J = 5·h + (1/10)·∫ Σ|v|·|i| dt over the T = 3.5 s after the
    detected impact: the default weights of the ``ubot_variable_risk`` task, through its own window."""
    from varisk_cli.tasks._ubot import window_integrals
    from varisk_cli.tasks.ubot_variable_risk import UbotVariableRisk

    w = window_integrals(r, horizon, pre_impact, record_hz)
    weights = UbotVariableRisk.default_weights
    return weights["energy"] * w.energy_terminal + weights["failure"] * w.failed.astype(float)


def failure_order(costs: Array, failed: Array) -> tuple[float, float, float]:
    """Fig. 4.6's ordering: (the fraction of (failure, recovery) pairs in which the failure costs more,
    the cheapest failure's cost, the dearest recovery's); 1.0 when either set is empty."""
    c = np.asarray(costs, dtype=float)
    f = np.asarray(failed, dtype=bool)
    cf, cr = c[f], c[~f]
    if cf.size == 0 or cr.size == 0:
        return 1.0, float(cf.min()) if cf.size else float("nan"), float(cr.max()) if cr.size else float("nan")
    return float(np.mean(cf[:, None] > cr[None, :])), float(cf.min()), float(cr.max())


def measure(p: UbotParams, *, n_fixed: int = 16, n_policy: int = 6, seed: int = 0,
            horizon: float = 4.1, lift_poses: int | None = None, lift_hold: float = 7.0) -> dict[str, float]:
    """Measured value of every fact in `TARGETS` (fixed seeds per fact), plus details.

    ``fixed_half`` is the fixed arms' 50 % point over `FIXED_GRID` (``fixed_curve_<m>``: the rate at
    each grid momentum; ``fixed_high`` is the one at `HIGH_IMPACT`, a grid point); ``forward_falls`` the share of the fixed-arm falls on that grid that fell
    forward. ``failures_cost_more`` orders the eq. 4.43 costs of the `EXPONENTIALS` rollouts at
    `VR_IMPACT` (``failure_cost_min``, ``recovery_cost_max``: the two ends that decide it).
    ``gamble_vr`` is the rate nearest 30-70 % over `EXPONENTIALS` and `WINDOW` (``gamble_vr_listed``:
    over `EXPONENTIALS` alone; ``gamble_vr_policy``: the index into their concatenation).
    ``lift_poses``: how many of `varisk_cli.sim.lift_hold.HOLD_POSES` the lift fact holds (all by
    default; the last ones are the open-elbow poses that fall first), each ``lift_hold`` s after a
    3 s move."""
    from varisk_cli.sim.lift_hold import HOLD_POSES, held_fraction

    out: dict[str, float] = {}
    ok, _ = _rates(p, HoldArms(p), 5.6, 1, n_fixed, 56, seed, horizon)
    out["fixed_5.6"] = float(ok[0])
    curve, falls, forward = [], 0, 0
    for mom in FIXED_GRID:
        ok, r = _rates(p, HoldArms(p), mom, 1, n_fixed, round(mom * 10), seed, horizon)
        curve.append(float(ok[0]))
        out[f"fixed_curve_{mom:g}"] = float(ok[0])
        falls += int(r.failed.sum())
        forward += int(forward_falls(r).sum())
    out["fixed_half"] = half_point(FIXED_GRID, np.asarray(curve))
    out["fixed_high"] = out[f"fixed_curve_{HIGH_IMPACT:g}"]
    out["forward_falls"] = forward / falls if falls else 1.0
    ok, _ = _rates(p, HoldArms(p), VR_IMPACT, 1, n_fixed, round(VR_IMPACT * 10), seed, horizon)
    out["fixed_vr"] = float(ok[0])
    nominal = np.asarray(p.arm_initial)[[0, 3]]
    th = np.repeat(np.asarray(SPLINES, dtype=float), n_policy, axis=0)
    ok, _ = _rates(p, SplineArms(th, p, nominal), HIGH_IMPACT, len(SPLINES), n_policy, 671, seed, horizon)
    out["arms_high"] = float(ok.max())
    th = np.repeat(np.asarray(EXPONENTIALS, dtype=float), n_policy, axis=0)
    ok, r = _rates(p, ExponentialArms(th, p, DORSAL_LATERAL, 0.25), VR_IMPACT, len(EXPONENTIALS), n_policy, 991,
                   seed, horizon)
    best = np.argsort(-ok, kind="stable")[:2]
    out["best_vr"] = float(ok[best[0]])
    out["best_vr_policy"] = float(best[0])
    order, cf, cr = failure_order(impact_costs(r), r.failed | r.diverged)
    out["gamble_vr_listed"] = min((float(x) for x in ok), key=lambda x: TARGETS["gamble_vr"].loss(x))
    thw = np.repeat(np.asarray(WINDOW, dtype=float), n_policy, axis=0)
    okw, _ = _rates(p, ExponentialArms(thw, p, DORSAL_LATERAL, 0.25), VR_IMPACT, len(WINDOW), n_policy, 992,
                    seed, horizon)
    gambles = np.concatenate([ok, okw])
    pick = min(range(len(gambles)), key=lambda k: TARGETS["gamble_vr"].loss(float(gambles[k])))
    out["gamble_vr"] = float(gambles[pick])
    out["gamble_vr_policy"] = float(pick)  # an index into EXPONENTIALS + WINDOW
    out["failures_cost_more"], out["failure_cost_min"], out["recovery_cost_max"] = order, cf, cr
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
