"""Dynamic heavy lifting with a sloshing bottle on the uBot-5 (thesis 5.3, eq. 5.16).

The balancing robot (fixed LQR) lifts the 1 kg, partially filled detergent bottle of
`varisk_cli.sim.bottle` from the floor with its right arm along the 7-parameter joint-space spline
of `varisk_cli.policies.lift_spline` (start and end poses fixed, via velocities by the tangent
method), tracked by the fixed joint PD drivers; `varisk_cli.sim.lift` runs the episodes.

**Goal.** The thesis lifts to 120 cm. The simulated uBot-5 is ~60 cm tall (thesis 3.3.1) with its
shoulder 0.48 m above the floor and a 0.42 m arm, so its hand cannot rise above ~0.90 m and a
bottle hanging below it not above ~0.75 m: 120 cm is out of reach of this robot (and of a ~60 cm
robot with these arms generally). The goal is therefore where the fixed end pose puts the bottle
(``goal_height: null``: the bottle's centre at the end pose, upright, hanging; 0.738 m with the
defaults). An episode ends early when the bottle's centre is at least ``goal_height −
goal_tolerance`` high and moves at most ``goal_speed`` (5 cm/s, the thesis' "maintained low
translational velocity"). T = 6 s, 100 Hz.

**Fall.** |pitch| > `UbotParams.fail_pitch` latches a failure and ends the episode: the thesis'
emergency stop (3 of its 30 learning trials). From the stop to T the robot is taken as held by the
rig where it was caught, its motors still on: the pose terms (x_wheel, α_body, h_error) and the
motor power keep their values at the stop, the rate terms (ẋ_wheel, α̇_body) are 0. So a fall costs
at least what standing still in the fall pose would, and never less for falling early.

**Cost (eq. 5.16)**, J = ∫₀^T xᵀQx + c·I·V dt with x = [x_wheel, ẋ_wheel, α_body, α̇_body, h_error],
stored term by term (rectangle rule over the 100 Hz samples, SI units), so that eq. 5.17 (the
energy- and translation-averse contexts) is a change of `cost.weights` only::

    wheel_x       ∫ x_wheel² dt      (m²·s; x from the position at t = 0)   weight Q₁₁ = 0.001
    wheel_v       ∫ ẋ_wheel² dt      (m²/s)                                weight Q₂₂ = 0.001
    pitch         ∫ α_body² dt       (rad²·s)                              weight Q₃₃ = 0.5
    pitch_rate    ∫ α̇_body² dt       (rad²/s)                              weight Q₄₄ = 0.5
    height_error  ∫ (h_goal − h)² dt (m²·s; h the bottle centre's height)  weight Q₅₅ = 0.05
    power         ∫ I·V dt           (J; I the total absolute current of all 11 motors, V = 13.1 V)  weight c = 0.01
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.policies.lift_spline import LiftSpline
from varisk_cli.sim.bottle import BottleParams
from varisk_cli.sim.lift import R_ELBOW, R_SHOULDER, LiftResult, lift_xml, pose_bottle_height, simulate_lift
from varisk_cli.sim.lift_arms import LiftArms
from varisk_cli.sim.params import UbotParams
from varisk_cli.tasks._ubot import ubot_params
from varisk_cli.tasks.base import Rollout, Task
from varisk_cli.tasks.registry import register_task

Array = np.ndarray
_BOTTLE_FIELDS = {f.name for f in dataclasses.fields(BottleParams)}
TERMS = ("wheel_x", "wheel_v", "pitch", "pitch_rate", "height_error", "power")
#: Terms that are 0 while the rig holds a fallen robot (module docstring).
_RATES = frozenset({"wheel_v", "pitch_rate"})


def bottle_params(overrides: dict[str, Any]) -> BottleParams:
    """`BottleParams` with ``overrides``; ValueError naming the field."""
    unknown = sorted(set(overrides) - _BOTTLE_FIELDS)
    if unknown:
        raise ValueError(f"bottle: unknown BottleParams field(s) {unknown}; known: {', '.join(sorted(_BOTTLE_FIELDS))}")
    try:
        return dataclasses.replace(BottleParams(), **overrides)
    except (TypeError, ValueError) as err:
        raise ValueError(f"bottle: {err}") from None


@dataclass(frozen=True)
class LiftParams:
    """Parameters of `ubot_lift`."""

    horizon: float = field(default=6.0, metadata={"doc": "episode length T (s); thesis: 6"})
    record_hz: float = field(default=100.0, metadata={
        "doc": "sampling rate of the series, the end tests and the cost sums (Hz); thesis: 100"})
    goal_height: float | None = field(default=None, metadata={
        "doc": "height of the bottle's centre that ends the lift (m); null: where the fixed end pose puts it. "
               "The thesis' 120 cm is out of this robot's reach (module docstring)"})
    goal_tolerance: float = field(default=0.02, metadata={"doc": "the goal counts from goal_height − this (m)"})
    goal_speed: float = field(default=0.05, metadata={
        "doc": "largest bottle speed at the goal (m/s); thesis: 'maintained low translational velocity (≤ 5 cm/s)'"})
    settle: float = field(default=6.0, metadata={
        "doc": "noise-free balancing with the bottle on the floor before t = 0 (s), so every lift starts at rest"})
    sim: dict[str, Any] = field(default_factory=dict, metadata={
        "doc": "overrides of varisk_cli.sim.params.UbotParams fields (the right arm's start pose comes from the policy)"})
    bottle: dict[str, Any] = field(default_factory=dict, metadata={
        "doc": "overrides of varisk_cli.sim.bottle.BottleParams fields, e.g. {kinematic_viscosity: 1.0e-6}"})

    def __post_init__(self) -> None:
        ubot_params(self.sim, None)
        bottle_params(self.bottle)


@register_task
class UbotLift(Task):
    """uBot-5 lifts a sloshing 1 kg bottle from the floor while balancing (thesis 5.3, eq. 5.16)."""

    name = "ubot_lift"
    summary = "uBot-5 lifts a sloshing 1 kg bottle with a right-arm spline while balancing (thesis 5.3, eq. 5.16)"
    cost_terms: ClassVar[dict[str, str]] = {
        "wheel_x": "∫ x_wheel² dt, wheel position from its place at t = 0 (m²·s)",
        "wheel_v": "∫ ẋ_wheel² dt (m²/s)",
        "pitch": "∫ α_body² dt, torso pitch (rad²·s)",
        "pitch_rate": "∫ α̇_body² dt (rad²/s)",
        "height_error": "∫ (h_goal − h_bottle)² dt, bottle centre below/above the goal height (m²·s)",
        "power": "∫ I(t)·V dt, the total absolute current of all 11 motors at the 13.1 V supply (J)",
    }
    #: Eq. 5.16: Q = diag(0.001, 0.001, 0.5, 0.5, 0.05), c = 0.01.
    default_weights: ClassVar[dict[str, float]] = {"wheel_x": 0.001, "wheel_v": 0.001, "pitch": 0.5,
                                                  "pitch_rate": 0.5, "height_error": 0.05, "power": 0.01}
    policy_kinds = ("lift_spline",)
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = dict(LiftSpline.default_bounds)
    Params = LiftParams

    def __init__(self, params: Any, policy: Policy) -> None:
        super().__init__(params, policy)
        if not isinstance(policy, LiftSpline):
            raise UserError("policy.kind", "ubot_lift runs lift_spline policies only", value=policy.kind)
        try:
            base = ubot_params(params.sim, None)
        except ValueError as err:
            raise UserError("task.params.sim", str(err), "use field names of varisk_cli.sim.params.UbotParams") from None
        try:
            self.bottle = bottle_params(params.bottle)
        except ValueError as err:
            raise UserError("task.params.bottle", str(err), "use field names of varisk_cli.sim.bottle.BottleParams") from None
        for name in ("horizon", "record_hz", "goal_tolerance", "goal_speed", "settle"):
            if not getattr(params, name) > 0:
                raise UserError(f"task.params.{name}", "must be positive", value=getattr(params, name))
        per = 1.0 / (params.record_hz * base.control_dt)
        if abs(per - round(per)) > 1e-9 or round(per) < 1:
            raise UserError("task.params.record_hz", "must divide the control rate",
                            f"use a divisor of {1.0 / base.control_dt:g} Hz", value=params.record_hz)
        arms = list(base.arm_initial)
        arms[R_SHOULDER], arms[R_ELBOW] = (float(v) for v in policy.start)
        self.sim_params: UbotParams = dataclasses.replace(base, arm_initial=tuple(arms))
        self.goal_height = (pose_bottle_height(self.sim_params, self.bottle, *map(float, policy.end))
                            if params.goal_height is None else float(params.goal_height))

    def controller(self, thetas: Array) -> LiftArms:
        assert isinstance(self.policy, LiftSpline)
        return LiftArms(thetas, self.sim_params, self.policy)

    def simulate(self, thetas: Array, rngs: Sequence[np.random.Generator], *, keep_states: bool = False) -> LiftResult:
        """Check every θ, then run the batch together (`varisk_cli.sim.lift.simulate_lift`;
        ``keep_states``: also the full state at every sample, for rendering)."""
        thetas = np.asarray(thetas, dtype=float).reshape(len(rngs), self.policy.dim)
        for th in thetas:
            self.policy.check(th)
        p = self.params
        return simulate_lift(self.sim_params, self.bottle, self.controller(thetas), rngs, p.horizon,
                             goal_height=self.goal_height, goal_tolerance=p.goal_tolerance,
                             goal_speed=p.goal_speed, record_hz=p.record_hz, settle=p.settle,
                             keep_states=keep_states)

    def rollout(self, theta: Array, rng: np.random.Generator) -> Rollout:
        return self.rollout_batch(np.asarray(theta, dtype=float)[None, :], [rng])[0]

    def rollout_batch(self, thetas: Array, rngs: Sequence[np.random.Generator]) -> list[Rollout]:
        res = self.simulate(thetas, rngs)
        return [self.episode(res, i) for i in range(len(rngs))]

    def episode(self, res: LiftResult, i: int) -> Rollout:
        """The `Rollout` of episode i: terms (module docstring), series, flags, info."""
        dt = 1.0 / self.params.record_hz
        n = int(res.n[i])
        stopped = bool(res.failed[i] or res.diverged[i])
        # from a fall (or a divergence) to T: pose and power held, rates 0 (module docstring)
        n_total = max(n, round(self.params.horizon * self.params.record_hz)) if stopped else n
        h = res.bottle[i][:, 2]
        integrands = {
            "wheel_x": res.wheel_x[i] ** 2, "wheel_v": res.wheel_v[i] ** 2, "pitch": res.pitch[i] ** 2,
            "pitch_rate": res.pitch_rate[i] ** 2, "height_error": (self.goal_height - h) ** 2, "power": res.power[i],
        }
        terms = {}
        for name, f in integrands.items():
            f = np.nan_to_num(np.asarray(f, dtype=float))
            held = float(f[-1]) * (n_total - n) if n and name not in _RATES else 0.0
            terms[name] = float(np.sum(f) + held) * dt
        failure = np.zeros(n, dtype=np.uint8)
        if res.failed[i] and n:
            failure[-1] = 1
        series = {"t": res.t[:n], "pitch": res.pitch[i], "pitch_rate": res.pitch_rate[i], "wheel_x": res.wheel_x[i],
                  "wheel_v": res.wheel_v[i], "bottle": res.bottle[i], "bottle_speed": res.bottle_speed[i],
                  "slosh": res.slosh[i], "grasp": res.grasp[i], "arm_q": res.arm_q[i], "current": res.current[i],
                  "power": res.power[i], "failure": failure}
        info = {"end_time": float(res.end_time[i]), "reached": float(res.reached[i]),
                "fail_time": float(res.fail_time[i]) if res.failed[i] else math.nan,
                "sway_phase": float(res.sway_phase[i]), "goal_height": self.goal_height,
                "max_height": float(np.max(h)) if n else math.nan}
        return Rollout(terms=terms, series=series, failed=bool(res.failed[i]), diverged=bool(res.diverged[i]),
                       error=res.warning[i], info=info)

    def provenance(self) -> dict[str, str]:
        """SHA-256 of the generated MJCF and the full robot and bottle parameters used."""
        xml = lift_xml(self.sim_params, self.bottle)
        return {"mjcf_sha256": hashlib.sha256(xml.encode()).hexdigest(),
                "ubot_params": json.dumps(dataclasses.asdict(self.sim_params), sort_keys=True),
                "bottle_params": json.dumps(dataclasses.asdict(self.bottle), sort_keys=True)}
