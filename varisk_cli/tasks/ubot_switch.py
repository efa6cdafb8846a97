"""Brace-or-recover switching of the uBot-5 under a κ sweep (thesis 6.4, eqs. 6.2-6.3, Fig. 6.7).

Impacts are drawn from moderate (the arm recovery succeeds) to very large (it fails): a uniform
``momentum`` ± ``momentum_spread`` (default 10.5 ± 2.5 Ns: from 8 Ns, past the fixed arms' limit,
where the default recovery policy always recovers, to 13 Ns, far past its ≈ 9.5 Ns limit) plus the usual 0.1 Ns normal variation. The
robot infers the impact's magnitude I from its filtered gyro and braces with probability
p(brace | I, θ) = 1/(1 + e^{−50(I − θ)}), θ = the policy's switching ``threshold`` (rad/s); otherwise
it runs the risk-averse arm recovery policy of a variable-risk run (4.4.3), and if that fails it
braces late (`varisk_cli.sim.switch`).

The two branches' policies come from stored runs by reference or as explicit θ (task params
``recovery`` and ``brace``): ``{run: results/ubot-variable-risk, selection: 0, kappa: 2}`` is read
once, at validation (`varisk_cli.references`): the resolved config then holds the reference with
the θ it resolved to, and the run's provenance records it (``recovery.run``, ``recovery.theta``, ...).
The recovery run must be of task ``ubot_variable_risk``, the brace run of ``ubot_brace``. A run's
own stored config (reselect, report, render) holds the resolved θ and never reads the referenced
run again; ``varisk run CFG --resume`` validates the config file again, so the referenced run must
still be there.

Cost (eq. 6.3) over T = 3.5 s after the detected impact, sampled at 100 Hz::

    J = h(x(T)) + ∫ 0.005·α̈(t)² + 5·I(t)·V(t) dt,   h = 10 if the robot braced or failed to recover,

as named terms:

    outcome   1 if the robot braced (by choice or late) or fell, else 0   weight 10
    accel     ∫ α̈² dt from the 100 Hz gyro samples (rad²/s³)            weight 0.005
    energy    ∫ Σ_arm max(V_j·I_j, 0) dt over the 8 arm motors: the energy   weight 5
              the drivers deliver (`varisk_cli.tasks.ubot_brace.arm_power`) (J)
    diverged  1 if the simulation diverged                               weight 100

``info``: ``magnitude`` I (rad/s, NaN if no impact was inferred), ``p_brace``, ``braced`` (the
switch chose the brace), ``late_brace`` (a recovery failed and the robot braced late), ``fell``.
``failed`` = the recovery was attempted and failed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.sim.arms import ArmController
from varisk_cli.sim.brace import BraceParams
from varisk_cli.sim.damage import DamageParams
from varisk_cli.sim.detector import BETA, GAIN, THRESHOLD
from varisk_cli.sim.engine import BatchResult, simulate_batch
from varisk_cli.sim.model import ArmMode
from varisk_cli.sim.switch import BRACE, RECOVER, SwitchArms
from varisk_cli.tasks._ubot import UbotTask, UbotTaskParams, Window
from varisk_cli.tasks.base import Rollout
from varisk_cli.tasks.registry import register_task
from varisk_cli.tasks.ubot_brace import arm_power, dataclass_overrides, pitch_accel
from varisk_cli.tasks.ubot_variable_risk import DORSAL_LATERAL

Array = np.ndarray

#: The recovery policy when none is referenced: λ = [13.25, 2.76, 14.91], the κ = 2 (risk-averse) pick
#: of `configs/ubot_variable_risk.yaml` seed 0 at the 4.4.3 impact of 9.1 Ns on the engine before
#: 2026-12-24 (numpy's SIMD atan2/exp), rounded (recovers 16/16 up to 9.0 Ns, 7/16 at 9.5 and 0/16
#: from 10 Ns; experiments/ubot_switching). That run's pick is now [11.20, 2.71, 13.48], which
#: recovers alike; the constant is kept so the stored switching study stays reproducible.
DEFAULT_RECOVERY = (13.25, 2.76, 14.91)
#: Keys of a reference after it was resolved (what the resolved config stores).
RESOLVED_KEYS = ("run", "selection", "row", "kappa", "theta", "criterion", "config_hash", "retract_below")


@dataclass(frozen=True)
class SwitchTaskParams(UbotTaskParams):
    """Parameters of `ubot_switch` (see `UbotTaskParams`)."""

    momentum: float = field(default=10.5, metadata={"doc": "centre of the impact momenta (Ns)"})
    momentum_spread: float | None = field(default=2.5, metadata={
        "doc": "half-width of the uniform momentum draw (Ns): 10.5 ± 2.5 spans arm-recoverable (≤ ~9.3 Ns with "
               "the default recovery policy; fixed arms fail from ~8) to far beyond"})
    horizon: float = field(default=3.5, metadata={"doc": "cost window T after the detected impact (s); thesis 6.4: 3.5"})
    recovery: Any = field(default=DEFAULT_RECOVERY, metadata={
        "doc": "the recovery branch's exponential policy: explicit [lam_left, lam_right, lam_lateral], or a "
               "reference {run: RUN, selection: ID, kappa: K} to a ubot_variable_risk run (resolved at validation)"})
    brace: Any = field(default=0.5, metadata={
        "doc": "the brace branch's stiffness: explicit θ in [0, 1], or a reference {run: RUN, selection: ID, kappa: K} "
               "to a ubot_brace run (resolved at validation)"})
    retract_below: float = field(default=0.25, metadata={
        "doc": "the recovery policy's retraction level r (4.4.3); a referenced run's own setting replaces it"})
    power_direction: tuple[float, ...] = field(default=DORSAL_LATERAL, metadata={
        "doc": "the recovery branch's voltage sign per arm joint (as ubot_variable_risk)"})
    beta: float = field(default=BETA, metadata={"doc": "gyro filter coefficient β (6.4: 0.3)"})
    threshold_rate: float = field(default=THRESHOLD, metadata={"doc": "detector threshold on |α̇_filt| (rad/s; 6.4: 1.0)"})
    switch_gain: float = field(default=GAIN, metadata={"doc": "slope of the switch's sigmoid, eq. 6.2 (6.4: 50)"})
    brace_params: dict[str, Any] = field(default_factory=dict, metadata={
        "doc": "overrides of varisk_cli.sim.brace.BraceParams"})
    damage: dict[str, Any] = field(default_factory=dict, metadata={
        "doc": "overrides of varisk_cli.sim.damage.DamageParams (belt slip)"})


def _theta_of(value: Any, n: int, field_name: str) -> np.ndarray:
    """θ (n,) of an explicit value or a resolved reference; UserError naming the field."""
    raw = value.get("theta") if isinstance(value, Mapping) else value
    arr = np.atleast_1d(np.asarray(raw, dtype=float)) if _numbers(raw) else None
    if arr is None or arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise UserError(field_name, f"needs {n} finite number(s) or a reference {{run, selection, kappa}}",
                        "e.g. [2.0, 2.0, 15.0]" if n == 3 else "e.g. 0.5", value)
    return arr


def _numbers(raw: Any) -> bool:
    if isinstance(raw, bool):
        return False
    if isinstance(raw, int | float):
        return True
    return isinstance(raw, list | tuple) and all(isinstance(v, int | float) and not isinstance(v, bool) for v in raw)


def resolve_reference(value: Any, field_name: str, task: str) -> Any:
    """An explicit θ as it is; an unresolved reference read from its run (kept with the θ it resolved to)."""
    from varisk_cli.references import resolve

    if not isinstance(value, Mapping | str) or (isinstance(value, Mapping) and "theta" in value):
        if isinstance(value, Mapping):
            unknown = sorted(set(value) - set(RESOLVED_KEYS))
            if unknown:
                raise UserError(f"{field_name}.{unknown[0]}", "unknown key in a resolved policy reference",
                                f"known keys: {', '.join(RESOLVED_KEYS)}")
        return value
    stored = resolve(value, field_name)
    if stored.task != task:
        raise UserError(f"{field_name}.run", f"the referenced run is of task {stored.task!r}, not {task!r}",
                        f"reference a run of task {task!r}", stored.run)
    out = stored.as_config()
    out.update(criterion=stored.criterion, config_hash=stored.config_hash)
    settings = dict(stored.policy.get("settings") or {})
    if "retract_below" in settings:
        out["retract_below"] = float(settings["retract_below"])
    return out


@register_task
class UbotSwitch(UbotTask):
    """uBot-5 chooses between bracing and arm recovery by a threshold on the sensed impact (thesis 6.4)."""

    name = "ubot_switch"
    summary = "uBot-5 braces or recovers by a threshold on the gyro-sensed impact magnitude (thesis 6.4, eq. 6.3)"
    cost_terms: ClassVar[dict[str, str]] = {
        "outcome": "h: 1 if the robot braced (chosen or late) or fell, else 0",
        "accel": "∫ α̈(t)² dt from the 100 Hz gyro samples, 3.5 s after the impact (rad²/s³)",
        "energy": "∫ Σ_arm max(V_j(t)·I_j(t), 0) dt, the electrical energy delivered to the 8 arm motors, 3.5 s after the impact (J)",
        "diverged": "1 if the simulation diverged (numerically unstable), else 0",
    }
    #: eq. 6.3: h = 10, 0.005 on ∫α̈², 5 on ∫I·V over the arm joints; a diverged episode costs 100.
    default_weights: ClassVar[dict[str, float]] = {"outcome": 10.0, "accel": 0.005, "energy": 5.0, "diverged": 100.0}
    policy_kinds = ("scalar",)
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = {"threshold": (1.0, 2.5)}
    Params = SwitchTaskParams
    arm_mode: ArmMode = "pd"

    @classmethod
    def resolve_params(cls, params: dict[str, Any]) -> dict[str, Any]:
        """Validation hook (`varisk_cli.config`): resolve ``recovery``/``brace`` references once."""
        out = dict(params)
        if "recovery" in out:
            out["recovery"] = resolve_reference(out["recovery"], "task.params.recovery", "ubot_variable_risk")
        if "brace" in out:
            out["brace"] = resolve_reference(out["brace"], "task.params.brace", "ubot_brace")
        return out

    def __init__(self, params: Any, policy: Policy) -> None:
        super().__init__(params, policy)
        if params.fixed_arms:
            raise UserError("task.params.fixed_arms", "the switch always moves the arms", "remove fixed_arms")
        if isinstance(params.recovery, str) or (isinstance(params.recovery, Mapping) and "theta" not in params.recovery):
            params = type(params)(**{**params.__dict__, **self.resolve_params({"recovery": params.recovery})})
        if isinstance(params.brace, str) or (isinstance(params.brace, Mapping) and "theta" not in params.brace):
            params = type(params)(**{**params.__dict__, **self.resolve_params({"brace": params.brace})})
        self.params = params
        self.recovery = _theta_of(params.recovery, 3, "task.params.recovery")
        if np.any(self.recovery <= 0.0):
            raise UserError("task.params.recovery", "the exponential rates λ must be > 0 (1/s)",
                            "e.g. [2.0, 2.0, 15.0]", [float(x) for x in self.recovery])
        stiffness = _theta_of(params.brace, 1, "task.params.brace")[0]
        if not 0.0 <= stiffness <= 1.0:
            raise UserError("task.params.brace", "the bracing stiffness θ must lie in [0, 1]",
                            "give a stiffness in [0.0, 1.0] or reference a ubot_brace run", float(stiffness))
        self.stiffness = float(stiffness)
        rb = params.recovery.get("retract_below", params.retract_below) if isinstance(params.recovery, Mapping) \
            else params.retract_below
        self.retract_below = float(rb)
        direction = np.asarray(params.power_direction, dtype=float)
        if direction.shape != (8,) or not np.all(np.abs(direction) <= 1.0):
            raise UserError("task.params.power_direction", "needs 8 values in [-1, 1], one per arm joint",
                            "e.g. [-1, 1, 1, -1, -1, 1, 1, -1]", value=list(params.power_direction))
        self.direction = direction
        for name in ("beta", "threshold_rate", "switch_gain"):
            v = getattr(params, name)
            if not v > 0 or (name == "beta" and v > 1):
                raise UserError(f"task.params.{name}", "must be > 0" + (" and <= 1" if name == "beta" else ""), value=v)
        self.brace = dataclass_overrides(BraceParams, params.brace_params, "task.params.brace_params")
        self.damage = dataclass_overrides(DamageParams, params.damage, "task.params.damage")

    def controller(self, thetas: Array) -> ArmController:  # pragma: no cover - simulate builds it with the draws
        return self._controller(thetas, np.ones(len(thetas)))

    def _controller(self, thetas: Array, uniforms: Array) -> SwitchArms:
        p = self.params
        return SwitchArms(thetas, uniforms, self.sim_params, self.brace, self.damage, self.recovery, self.stiffness,
                          self.direction, self.retract_below, p.beta, p.threshold_rate, p.switch_gain)

    def simulate(self, thetas: Array, rngs: Sequence[np.random.Generator], *,
                 engine: Callable[..., BatchResult] = simulate_batch) -> BatchResult:
        """Draw each trial's switch uniform from its own rng (first), then simulate the batch."""
        thetas = np.asarray(thetas, dtype=float).reshape(len(rngs), self.policy.dim)
        for th in thetas:
            self.policy.check(th)
        uniforms = np.array([rng.uniform() for rng in rngs])
        return engine(self.sim_params, self._controller(thetas, uniforms), self.params.momentum, rngs,
                      self.sim_horizon, record_hz=self.params.record_hz)

    def terms(self, w: Window, res: BatchResult, i: int) -> dict[str, float]:
        p = self.params
        dt = 1.0 / p.record_hz
        acc = pitch_accel(res, p.record_hz)[i]
        braced = res.extras["branch"][i] == BRACE or res.extras["late_brace"][i] > 0
        return {"outcome": float(braced or w.failed[i]),
                "accel": float(np.sum(acc**2 * w.mask[i]) * dt),
                "energy": float(np.sum(arm_power(res)[i] * w.mask[i]) * dt),
                "diverged": float(res.diverged[i])}

    def rollouts(self, res: BatchResult) -> list[Rollout]:
        out = super().rollouts(res)
        ex = res.extras
        acc = pitch_accel(res, self.params.record_hz)
        power = arm_power(res)
        for i, r in enumerate(out):
            r.series["accel"] = acc[i]
            r.series["arm_power"] = power[i]
            chose_brace = ex["branch"][i] == BRACE
            r.info.update({"magnitude": float(ex["magnitude"][i]), "p_brace": float(ex["p_brace"][i]),
                           "braced": float(chose_brace), "late_brace": float(ex["late_brace"][i]),
                           "recovered": float(ex["branch"][i] == RECOVER and not r.failed),
                           "fell": float(r.failed)})
            r.failed = bool(r.failed and not chose_brace)
        return out

    def provenance(self) -> dict[str, str]:
        """`UbotTask.provenance` plus each referenced branch policy (run, selection, row, κ, θ)."""
        out = super().provenance()
        for name in ("recovery", "brace"):
            ref = getattr(self.params, name)
            if isinstance(ref, Mapping) and "run" in ref:
                for key in ("run", "selection", "row", "kappa", "criterion", "config_hash"):
                    out[f"{name}.{key}"] = str(ref.get(key))
                out[f"{name}.theta"] = repr([float(x) for x in ref["theta"]])
        return out


def describe(value: Any) -> str:
    """One line for a branch policy: explicit θ, or ``RUN:SELECTION (κ=K) → θ``."""
    if isinstance(value, Mapping) and "run" in value:
        kappa = value.get("kappa")
        k = "" if kappa is None or (isinstance(kappa, float) and math.isnan(kappa)) else f" (κ={kappa:g})"
        return f"{value['run']}:{value['selection']}{k} → {value.get('theta')}"
    return repr(value)
