"""Hardware damage of the uBot-5's arms during a brace (thesis 6.3): elbow cables and belt slip.

The thesis: "All observed hardware failures were broken steel pulley cables at the elbow joints",
and some arm joints "are driven with rubber belts, since these can slip and fail to absorb the
impact". This module models both, with every number in `DamageParams` and its origin in `SOURCES`.

**Elbow cable.** The elbow motor drives the joint through a steel cable over a pulley of radius
r. The cable carries the torque the drive passes to the forearm (link side): the motor's torque
after the gear minus what accelerates the drive's own reflected inertia and its viscous losses,

    τ_cable(t) = G·τ_m(t) − J_r·G²·q̈(t) − b·q̇(t),

so a sudden back-drive on floor contact loads the cable beyond the motor's own torque. Its tension
is τ_cable / r. Each trial's two cables have a strength S (as a joint torque, N·m) drawn
independently from a normal distribution of mean μ_S = F_break · η · r and s.d. cv · μ_S (clipped
at 0): F_break the catalog breaking force, η the termination efficiency and cv the trial-to-trial
variation of a worn, crimp-terminated small cable (`SOURCES` gives each value's origin; the cable
size is the smallest catalog one the thesis' own damage-free full-power arm motions of 4.4.3 allow:
its drive passes 26.7 N·m at the 8 A current limit, and a cable weaker than that breaks whenever the
arm stalls). A cable breaks when the episode's peak
|τ_cable| exceeds its strength, so with peak loads L_l, L_r

    p(damage | L) = 1 − Π_{j∈{l,r}} (1 − Φ((L_j − μ_S) / σ_S))          (`damage_probability`),

and h = 10 of eq. 6.1 is paid with that probability. A broken cable is identified after the trial
(as in the thesis, which checked "manually ... after each trial"): it does not change the
simulated motion.

**Belt slip.** The belt-driven joints (`DamageParams.belt_joints`) cannot pass more than the belt's
slip torque: their transmitted torque is capped there (`belt_cap`, applied to the actuator's force
limit in the bracing models), and the time spent at the cap is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.stats import norm

from varisk_cli.sim.params import CABLE_PULLEY_RADIUS, Source

Array = np.ndarray


@dataclass(frozen=True)
class DamageParams:
    """Cable strength and belt slip of the arms (SI units). Frozen: change with ``dataclasses.replace``."""

    cable_breaking_force: float = 4092.0
    """Catalog minimum breaking force of the elbow cable (N): 3/32" 7x19 stainless aircraft cable, 920 lbf.
    The smallest catalog size whose strength is consistent with the thesis' damage-free 4.4.3 trials
    (see `SOURCES`; the first pass' 3/64" 7x7, 270 lbf, broke a cable in every simulated 4.4.3 trial)."""
    termination_efficiency: float = 0.8
    """Share of the breaking force a crimped/swaged termination keeps (assumed within 0.7-0.95)."""
    pulley_radius: float = CABLE_PULLEY_RADIUS
    """Elbow cable pulley radius (m); assumed for a 25-30 mm gearhead drive in a 0.21 m upper arm."""
    strength_cv: float = 0.15
    """Trial-to-trial coefficient of variation of the cable strength (wear, fraying over the pulley,
    termination); assumed within 0.05-0.25."""
    belt_joints: tuple[int, ...] = (1, 2, 5, 6)
    """Belt-driven joints, columns of `ARM_JOINTS` (shoulder roll and yaw of both arms); assumed: the
    thesis says only "a subset of the arm joints"."""
    belt_slip_torque: float = 4.0
    """Joint torque at which a rubber belt slips (N·m); assumed within 2-10 for a small timing belt."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "belt_joints":
                if any(not isinstance(j, int) or not 0 <= j < 8 for j in v):
                    raise ValueError(f"DamageParams.belt_joints must be arm joint columns 0-7, got {v!r}")
                continue
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"DamageParams.{f.name} must be a finite number > 0, got {v!r}")
        if self.termination_efficiency > 1.0:
            raise ValueError(f"DamageParams.termination_efficiency must be <= 1, got {self.termination_efficiency!r}")

    @property
    def strength_mean(self) -> float:
        """μ_S = F_break · η · r: mean cable strength as an elbow torque (N·m)."""
        return self.cable_breaking_force * self.termination_efficiency * self.pulley_radius

    @property
    def strength_sd(self) -> float:
        """σ_S = cv · μ_S (N·m)."""
        return self.strength_cv * self.strength_mean


#: Every `DamageParams` field, its origin and the range its value must lie in (tests/sim/test_damage.py).
SOURCES: dict[str, Source] = {
    "cable_breaking_force": Source(
        "class", "7x7/7x19 stainless aircraft cable, 1/32\"-3/32\": 110-920 lbf; 3/32\" 7x19 is 920 lbf. The "
        "smallest size with which the 85 full-power trials of 4.4.3 (45 learning + 40 evaluation, every one "
        "starting at τ_i = 1; no hardware failure reported) plausibly see no broken cable: P(0 of 85) = 0.44 "
        "at 920 lbf, < 0.01 at 675 (5/64\") or 480 lbf (1/16\"), ~0 at the first pass' 270 lbf, whose "
        "11.5 N·m is below the 16 N·m median peak elbow load of a 4.4.3 policy "
        "(experiments/ubot_bracing/cable_loads.py)", (490.0, 4100.0)),
    "termination_efficiency": Source("assumed", "crimped sleeves and swaged fittings keep 70-95 % of the cable strength", (0.7, 0.95)),
    "pulley_radius": Source("assumed", "elbow pulley of a 25-30 mm drive inside a 0.21 m upper arm", (0.008, 0.02)),
    "strength_cv": Source("assumed", "wear and fraying of a small cable over a pulley, termination scatter", (0.05, 0.25)),
    "belt_joints": Source("assumed", "'a subset of the arm joints that are driven with rubber belts' (6.3): shoulder roll and yaw"),
    "belt_slip_torque": Source("assumed", "slip torque of a small rubber timing belt at the joint", (2.0, 10.0)),
}


def cable_load(joint_torque: Array, qacc: Array, qvel: Array, armature: float, damping: float) -> Array:
    """Link-side torque the cable carries, G·τ_m − J_r G²·q̈ − b·q̇ (N·m), elementwise.

    Args:
        joint_torque: the actuator's torque after the gear, G·τ_m (N·m).
        qacc, qvel: the joint's acceleration (rad/s²) and velocity (rad/s).
        armature: the drive's reflected inertia J_r G² (kg·m²). damping: its viscous loss b (N·m·s/rad).
    """
    return joint_torque - armature * qacc - damping * qvel


def draw_strengths(rng: np.random.Generator, p: DamageParams) -> Array:
    """The two elbow cables' strengths of one trial (N·m), shape (2,): normal (μ_S, σ_S), clipped at 0."""
    return np.maximum(p.strength_mean + p.strength_sd * rng.standard_normal(2), 0.0)


def damage_probability(peak_loads: Array, p: DamageParams) -> Array:
    """p(damage | L) = 1 − Π_j (1 − Φ((L_j − μ_S)/σ_S)) for peak loads (…, 2) of both elbows (N·m)."""
    survive = norm.sf(np.asarray(peak_loads, dtype=float), loc=p.strength_mean, scale=p.strength_sd)
    return 1.0 - np.prod(survive, axis=-1)


def damaged(peak_loads: Array, strengths: Array) -> bool:
    """Whether a cable broke: some |peak load| (2,) above its drawn strength (2,)."""
    return bool(np.any(np.abs(np.asarray(peak_loads)) > np.asarray(strengths)))


def belt_cap(p: DamageParams) -> float:
    """Largest joint torque a belt-driven joint passes (N·m): its slip torque."""
    return p.belt_slip_torque
