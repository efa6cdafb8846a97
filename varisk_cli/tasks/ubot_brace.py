"""Risk-averse fall bracing of the uBot-5 (thesis 6.3, eq. 6.1, Figs. 6.3-6.4).

The simulated robot is struck by the pendulum with 14 ± 2 Ns (normal s.d. 0.1 Ns plus a uniform
± 2 Ns: "the drop height was varied randomly in a small range"), far beyond what any arm motion
recovers from. ~50 ms after the IMU detects the impact it braces (`varisk_cli.sim.brace`): the
LQR is switched off, the arms move to the brace configuration, the hands meet the floor about 1/4 s
after the impact and the robot comes to rest in the 4-point posture. The policy is one stiffness
θ ∈ [0, 1], mapped linearly to the arm PD gain and the drivers' maximum PWM. Each trial draws the
strengths of both elbow cables (`varisk_cli.sim.damage`); a peak cable load above its strength is
hardware damage.

Cost (eq. 6.1) over T = 2.0 s after the detected impact, sampled at 100 Hz (`_ubot`)::

    J = h(x(T)) + ∫ 0.1·α̈(t)² + 5·I(t)·V(t) dt,   h = 10 if hardware was damaged, else 0,

as named terms (J = Σ_k w_k·term_k with the default weights):

    damage    1 if an elbow cable broke (peak cable load above the trial's strength)   weight 10
    accel     ∫ α̈² dt, α̈ the body pitch acceleration from the 100 Hz gyro samples,
              (α̇_k − α̇_{k−1})·100 (rad²/s³)                                           weight 0.1
    energy    ∫ Σ_arm max(V_j(t)·I_j(t), 0) dt over the 8 arm motors, each at its own terminal
              voltage: the electrical energy the drivers deliver (`arm_power`) (J)     weight 5
    diverged  1 if the simulation diverged                                            weight 100

``info`` adds what decides the damage: ``peak_cable_l/r`` (N·m), the drawn ``strength_l/r``
(N·m), ``damage_probability`` (p(damage | peak loads), `damage_probability`), ``slip_time`` (s
the belt-driven joints spent at their slip torque) and ``hand_contact`` (s from the detected
impact to the first hand-floor contact; NaN if none) and ``fell`` (the pitch detector fired: every
brace falls on purpose). ``Rollout.failed`` is the hardware damage, so `varisk ls` and the report
count broken cables, the red points of Figs. 6.3-6.4.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.sim.arms import ArmController
from varisk_cli.sim.brace import BraceArms, BraceParams
from varisk_cli.sim.damage import DamageParams, damage_probability, damaged, draw_strengths
from varisk_cli.sim.engine import BatchResult, simulate_batch
from varisk_cli.sim.model import ArmMode
from varisk_cli.tasks._ubot import UbotTask, UbotTaskParams, Window
from varisk_cli.tasks.base import Rollout
from varisk_cli.tasks.registry import register_task

Array = np.ndarray


def dataclass_overrides(cls: type[Any], values: dict[str, Any], field_name: str) -> Any:
    """``cls()`` with ``values`` replaced (lists become tuples); UserError naming ``field_name.key``."""
    known = {f.name for f in dataclasses.fields(cls)}
    for key in values:
        if key not in known:
            raise UserError(f"{field_name}.{key}", f"unknown {cls.__name__} field", f"known: {', '.join(sorted(known))}")
    try:
        return dataclasses.replace(cls(), **{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
    except (TypeError, ValueError) as err:
        raise UserError(field_name, str(err), f"see varisk_cli.sim {cls.__name__} for each field's range") from None


def pitch_accel(res: BatchResult, record_hz: float) -> Array:
    """Body pitch acceleration (B, R) from the recorded pitch rate: (α̇_k − α̇_{k−1})·f, 0 at k = 0 (rad/s²)."""
    rate = np.nan_to_num(res.pitch_rate)
    acc = np.zeros_like(rate)
    acc[:, 1:] = np.diff(rate, axis=1) * record_hz
    return acc


def arm_power(res: BatchResult) -> Array:
    """Electrical power the drivers deliver to the 8 arm motors, Σ_j max(V_j·I_j, 0) (B, R) (W), each
    at its own terminal voltage V_j = I_j·R + K·ω_j.

    Only power flowing into a motor is energy "used by the arms" (6.4): a motor back-driven by the
    landing (V_j·I_j < 0) is a generator, turning the fall's kinetic energy into current; that power
    is not drawn from the battery, so it is not counted (nor credited: a driver may dissipate it
    rather than return it). |V_j|·|I_j| would count it as drawn: 7.7 of the 17.5 J of a θ = 0
    brace (experiments/ubot_bracing/README.md).
    """
    vi = res.voltage[:, :, 3:] * res.current[:, :, 3:]
    return np.nan_to_num(np.sum(np.maximum(vi, 0.0), axis=2))


@dataclass(frozen=True)
class BraceTaskParams(UbotTaskParams):
    """Parameters of `ubot_brace` (see `UbotTaskParams`)."""

    momentum: float = field(default=14.0, metadata={"doc": "target impact momentum (Ns); thesis 6.3: 14 ± 2"})
    momentum_spread: float | None = field(default=2.0, metadata={
        "doc": "half-width of the uniform momentum draw (Ns); thesis 6.3: the drop height varied, 14 ± 2 Ns"})
    horizon: float = field(default=2.0, metadata={"doc": "cost window T after the detected impact (s); thesis 6.3: 2.0"})
    pre_impact: float = field(default=0.75, metadata={
        "doc": "simulated time from the bob's release to the start of the nominal window (s); the 1.5 m pendulum "
               "takes ~0.65 s from a high release"})
    sim: dict[str, Any] = field(default_factory=lambda: {"pendulum_length": 1.5}, metadata={
        "doc": "overrides of varisk_cli.sim.params.UbotParams; default a 1.5 m pendulum (its SOURCES range is "
               "1.0-2.0 m): at 1.2 m, 16 Ns would need a release beyond horizontal. The elbow cable is rigid "
               "unless elbow_cable_stiffness is set (the sourced elastic cable: 324 N·m/rad, ELBOW_CABLE_STIFFNESS; "
               "experiments/ubot_bracing/load_paths.py compares both)"})
    brace_params: dict[str, Any] = field(default_factory=dict, metadata={
        "doc": "overrides of varisk_cli.sim.brace.BraceParams (configuration, k_p and PWM ranges), e.g. {elbow: 0.5}"})
    damage: dict[str, Any] = field(default_factory=dict, metadata={
        "doc": "overrides of varisk_cli.sim.damage.DamageParams (cable strength, belt slip), e.g. {strength_cv: 0.1}"})


def check_stiffness_bounds(policy: Policy) -> None:
    """A stiffness policy's bounds must lie in [0, 1] (exit 2 naming the field)."""
    lo, hi = float(policy.lower[0]), float(policy.upper[0])
    if lo < 0.0 or hi > 1.0:
        raise UserError(f"policy.bounds.{policy.names[0]}", "the stiffness θ maps [0, 1] onto the PD gain and PWM "
                        "ranges; bounds outside [0, 1] have no meaning", "use bounds inside [0.0, 1.0]", [lo, hi])


@register_task
class UbotBrace(UbotTask):
    """uBot-5 braces for a 14 ± 2 Ns fall with one arm stiffness θ ∈ [0, 1] (thesis 6.3, eq. 6.1)."""

    name = "ubot_brace"
    summary = "uBot-5 braces for a 14 ± 2 Ns fall; arm stiffness θ ∈ [0, 1], elbow-cable damage (thesis 6.3, eq. 6.1)"
    cost_terms: ClassVar[dict[str, str]] = {
        "damage": "h: 1 if an elbow cable broke (peak cable load above the trial's drawn strength), else 0",
        "accel": "∫ α̈(t)² dt, the body pitch acceleration from the 100 Hz gyro samples, 2 s after the impact (rad²/s³)",
        "energy": "∫ Σ_arm max(V_j(t)·I_j(t), 0) dt, the electrical energy delivered to the 8 arm motors, 2 s after the impact (J)",
        "diverged": "1 if the simulation diverged (numerically unstable), else 0",
    }
    #: eq. 6.1: h = 10 on damage, 0.1 on ∫α̈², 5 on ∫I·V over the arm joints; a diverged episode costs 100.
    default_weights: ClassVar[dict[str, float]] = {"damage": 10.0, "accel": 0.1, "energy": 5.0, "diverged": 100.0}
    policy_kinds = ("scalar",)
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = {"stiffness": (0.0, 1.0)}
    Params = BraceTaskParams
    arm_mode: ArmMode = "pd"

    def __init__(self, params: Any, policy: Policy) -> None:
        super().__init__(params, policy)
        if params.fixed_arms:
            raise UserError("task.params.fixed_arms", "bracing always moves the arms", "remove fixed_arms")
        check_stiffness_bounds(policy)
        self.brace = dataclass_overrides(BraceParams, params.brace_params, "task.params.brace_params")
        self.damage = dataclass_overrides(DamageParams, params.damage, "task.params.damage")

    def controller(self, thetas: Array) -> ArmController:
        return BraceArms(thetas, self.sim_params, self.brace, self.damage)

    def simulate(self, thetas: Array, rngs: Sequence[np.random.Generator], *,
                 engine: Callable[..., BatchResult] = simulate_batch) -> BatchResult:
        """Draw each trial's two cable strengths from its own rng (first), then simulate the batch;
        the strengths come back in ``res.extras["strength"]``."""
        thetas = np.asarray(thetas, dtype=float).reshape(len(rngs), self.policy.dim)
        for th in thetas:
            self.policy.check(th)
        strengths = np.array([draw_strengths(rng, self.damage) for rng in rngs]).reshape(len(rngs), 2)
        ctl = BraceArms(thetas, self.sim_params, self.brace, self.damage, strengths=strengths)
        return engine(self.sim_params, ctl, self.params.momentum, rngs, self.sim_horizon, record_hz=self.params.record_hz)

    def terms(self, w: Window, res: BatchResult, i: int) -> dict[str, float]:
        p = self.params
        dt = 1.0 / p.record_hz
        acc = pitch_accel(res, p.record_hz)[i]
        return {"damage": float(damaged(res.extras["peak_cable"][i], res.extras["strength"][i])),
                "accel": float(np.sum(acc**2 * w.mask[i]) * dt),
                "energy": float(np.sum(arm_power(res)[i] * w.mask[i]) * dt),
                "diverged": float(res.diverged[i])}

    def rollouts(self, res: BatchResult) -> list[Rollout]:
        """`UbotTask.rollouts` with the damage as the failure flag, and the brace series and info."""
        out = super().rollouts(res)
        acc = pitch_accel(res, self.params.record_hz)
        power = arm_power(res)
        ex = res.extras
        for i, r in enumerate(out):
            r.series["accel"] = acc[i]
            r.series["arm_power"] = power[i]
            contact = float(ex["hand_contact_time"][i] - res.impact_time[i])
            r.info.update({
                "peak_cable_l": float(ex["peak_cable"][i, 0]), "peak_cable_r": float(ex["peak_cable"][i, 1]),
                "strength_l": float(ex["strength"][i, 0]), "strength_r": float(ex["strength"][i, 1]),
                "damage_probability": float(damage_probability(ex["peak_cable"][i], self.damage)),
                "slip_time": float(ex["slip_time"][i]),
                "hand_contact": contact if math.isfinite(contact) else math.nan,
                "fell": float(r.failed),
            })
            r.failed = bool(r.terms["damage"])
        return out
