"""What the two uBot-5 impact tasks share: parameters, the batched rollout, the cost window.

An episode (`varisk_cli.sim.engine`): the robot balances on its fixed LQR, the pendulum bob is
released at t = 0 with a momentum drawn around ``momentum`` (normal, s.d. `UbotParams.momentum_sd` =
0.1 Ns: the thesis' pendulum "varied very little between trials"; plus an optional uniform
± ``momentum_spread``) and strikes the
torso's back ~0.55 s later; the IMU detects the impact at t_d and the arm controller takes over
`UbotParams.response_delay` (~50 ms, sec. 3.3.2) later. The simulation runs ``pre_impact + horizon``
seconds and is sampled at ``record_hz`` (thesis: 100 Hz).

The cost window is the thesis' T = ``horizon`` seconds from the detected impact,
W = {t_k : t_d <= t_k < t_d + T} on the 100 Hz sample grid (t_d = ``pre_impact`` if no impact was
detected), cut at the end of the simulation if the impact came later than ``pre_impact``. Every
cost integral is the rectangle rule over W with step 1/record_hz, so it is recomputable from the
stored series: ``∫ f dt = Σ_k f(t_k)·in_window_k / record_hz``.

A diverged episode (NaN state, MuJoCo instability warning) keeps the integrals of its finite
samples, reports the term ``diverged`` = 1 (weighted by a finite penalty), the flag
``Rollout.diverged`` and the engine's warning in ``Rollout.error``; the run goes on.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from abc import abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.sim.arms import ArmController, HoldArms
from varisk_cli.sim.engine import BatchResult, simulate_batch
from varisk_cli.sim.model import ArmMode, ubot_xml
from varisk_cli.sim.params import UbotParams
from varisk_cli.tasks.base import Rollout, Task

Array = np.ndarray

_UBOT_FIELDS = {f.name: f for f in dataclasses.fields(UbotParams)}


def ubot_params(overrides: dict[str, Any], momentum_spread: float | None) -> UbotParams:
    """`UbotParams` with ``overrides`` (``field -> value``; lists become tuples) and the spread.

    Raises:
        ValueError: an unknown field or a value `UbotParams` rejects (message names the field).
    """
    unknown = sorted(set(overrides) - set(_UBOT_FIELDS))
    if unknown:
        raise ValueError(f"sim: unknown UbotParams field(s) {unknown}; known: {', '.join(sorted(_UBOT_FIELDS))}")
    values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    if momentum_spread is not None:
        values["momentum_spread"] = momentum_spread
    for k, v in values.items():
        if k == "control_substeps" and isinstance(v, float) and v.is_integer():
            values[k] = int(v)
    try:
        return dataclasses.replace(UbotParams(), **values)
    except (TypeError, ValueError) as err:
        raise ValueError(f"sim: {err}") from None


@dataclass(frozen=True)
class UbotTaskParams:
    """Parameters shared by the uBot-5 impact tasks (each task sets its own ``momentum`` default)."""

    momentum: float = field(default=5.6, metadata={
        "doc": "target impact momentum of the pendulum bob (Ns); thesis: 5.6 (low), 6.7 (high), 9.9 (4.4.3); "
               "each task's default is its study config's"})
    momentum_spread: float | None = field(default=None, metadata={
        "doc": "half-width of a uniform momentum draw added to the normal one of s.d. UbotParams.momentum_sd "
               "(0.1 Ns) (Ns); null: UbotParams.momentum_spread (0). The thesis' ±0.8/±1.0 Ns is the video "
               "estimate's measurement error, not a trial-to-trial spread"})
    horizon: float = field(default=3.5, metadata={"doc": "cost window T after the detected impact (s); thesis: 3.5"})
    pre_impact: float = field(default=0.6, metadata={
        "doc": "simulated time from the bob's release to the start of the nominal window (s); "
               "must exceed the bob's travel time (~0.57 s with the default pendulum)"})
    record_hz: float = field(default=100.0, metadata={
        "doc": "sampling rate of the stored series and of the cost sums (Hz); thesis: 100; must divide the control rate"})
    fixed_arms: bool = field(default=False, metadata={
        "doc": "ignore θ and hold the arms at UbotParams.arm_initial with the PD drivers: the thesis' control policy"})
    sim: dict[str, Any] = field(default_factory=dict, metadata={
        "doc": "overrides of varisk_cli.sim.params.UbotParams fields, e.g. {fail_pitch: 0.5, arm_kp: 40}"})

    def __post_init__(self) -> None:
        ubot_params(self.sim, self.momentum_spread)


@dataclass(frozen=True)
class Window:
    """Per-episode cost-window integrals of a batch, shapes (B,), and the (B, R) mask."""

    mask: Array
    start: Array
    wheel: Array
    energy: Array
    energy_failed: Array
    energy_terminal: Array
    failed: Array


def window_integrals(res: BatchResult, horizon: float, pre_impact: float, record_hz: float) -> Window:
    """Rectangle-rule integrals over the cost window (module docstring) of every episode of ``res``.

    wheel = Σ_W (x_wheel² + ẋ_wheel²)/f (m²·s + m²/s), energy = Σ_W V·Σ|I| / f (J),
    energy_failed = the part of energy with t_k >= t_fail (J), energy_terminal = Σ_W Σ_motors |v|·|i| / f
    with each motor's terminal voltage (J, eq. 4.43); failed = the detector latched inside W. NaN
    samples (after a divergence) count as 0.
    """
    dt = 1.0 / record_hz
    eps = 1e-9
    start = np.where(np.isfinite(res.impact_time), res.impact_time, pre_impact)
    t = res.t[None, :]
    mask = (t >= start[:, None] - eps) & (t < start[:, None] + horizon - eps)
    end = start + horizon
    failed = res.failed & (res.fail_time < end - eps)
    after_fail = failed[:, None] & (t >= np.nan_to_num(res.fail_time, nan=np.inf)[:, None] - eps)
    square = np.nan_to_num(res.wheel_x**2 + res.wheel_v**2)
    power = np.nan_to_num(res.power)
    return Window(
        mask=mask, start=start,
        wheel=np.sum(square * mask, axis=1) * dt,
        energy=np.sum(power * mask, axis=1) * dt,
        energy_failed=np.sum(power * (mask & after_fail), axis=1) * dt,
        energy_terminal=np.sum(np.nan_to_num(res.terminal_power) * mask, axis=1) * dt,
        failed=failed,
    )


class UbotTask(Task):
    """Base of the uBot-5 impact tasks: one `simulate_batch` call per batch (module docstring).

    Subclasses set `arm_mode`, and implement `controller` (θ → `ArmController`) and `terms` (the
    cost terms of episode i from the window integrals).

    ``rollout`` series (R samples at ``record_hz`` from the release): ``t`` (s), ``pitch`` (rad,
    positive forward), ``pitch_rate`` (rad/s), ``wheel_x`` (m), ``wheel_v`` (m/s), ``arm_q`` (R, 8)
    arm joint angles in `ARM_JOINTS` order (rad), ``current`` (R, 11) motor currents in `MOTORS`
    order (A), ``power`` V·Σ|I| (W), ``terminal_power`` Σ|v|·|i| with each motor's terminal voltage (W),
    ``failure`` (the latched failure bit, 0/1), ``in_window`` (0/1).
    ``info``: ``momentum`` drawn (Ns), ``impact_time`` (detection, s, NaN if none), ``fail_time``
    (s, NaN if none), ``window_start`` (s), ``sway_phase`` (rad), ``energy_total`` (J over the whole
    simulation, integrated at the physics rate).
    """

    Params = UbotTaskParams
    arm_mode: ArmMode = "pd"

    def __init__(self, params: Any, policy: Policy) -> None:
        super().__init__(params, policy)
        if policy.kind not in self.policy_kinds:
            raise UserError("policy.kind", f"{self.name} runs {self.policy_kinds[0]} policies only", value=policy.kind)
        try:
            self.sim_params = ubot_params(params.sim, params.momentum_spread)
        except ValueError as err:
            raise UserError("task.params.sim", str(err), "use field names of varisk_cli.sim.params.UbotParams") from None
        positive = {"horizon": params.horizon, "pre_impact": params.pre_impact, "record_hz": params.record_hz}
        for name, value in positive.items():
            if not value > 0:
                raise UserError(f"task.params.{name}", "must be positive", value=value)
        if not params.momentum >= 0:
            raise UserError("task.params.momentum", "must be >= 0 Ns", value=params.momentum)
        per = 1.0 / (params.record_hz * self.sim_params.control_dt)
        if abs(per - round(per)) > 1e-9 or round(per) < 1:
            raise UserError("task.params.record_hz", "must divide the control rate",
                            f"use a divisor of {1.0 / self.sim_params.control_dt:g} Hz", value=params.record_hz)

    @property
    def sim_horizon(self) -> float:
        """Simulated time per episode, pre_impact + horizon (s)."""
        return float(self.params.pre_impact + self.params.horizon)

    @property
    def mode(self) -> ArmMode:
        """Arm actuation mode of the model actually simulated ("pd" when ``fixed_arms``)."""
        return "pd" if self.params.fixed_arms else self.arm_mode

    @abstractmethod
    def controller(self, thetas: Array) -> ArmController:
        """The arm controller executing the policies θ (B, D) of a batch."""

    @abstractmethod
    def terms(self, w: Window, res: BatchResult, i: int) -> dict[str, float]:
        """Cost terms of episode i."""

    def arm_controller(self, thetas: Array) -> ArmController:
        """`controller`, or `HoldArms` when ``fixed_arms``."""
        return HoldArms(self.sim_params) if self.params.fixed_arms else self.controller(thetas)

    def simulate(self, thetas: Array, rngs: Sequence[np.random.Generator], *,
                 engine: Callable[..., BatchResult] = simulate_batch) -> BatchResult:
        """Check every θ (raises `InfeasibleTheta` before simulating), then run the batch together.

        Args:
            thetas: (B, D) policies. rngs: B generators, one per episode.
            engine: `simulate_batch`, or its per-step reference `simulate_reference` (same result;
                `varisk_cli.report.filmstrip` replays through it to see every physics step).
        """
        thetas = np.asarray(thetas, dtype=float).reshape(len(rngs), self.policy.dim)
        for th in thetas:
            self.policy.check(th)
        return engine(self.sim_params, self.arm_controller(thetas), self.params.momentum, rngs,
                      self.sim_horizon, record_hz=self.params.record_hz)

    def rollout(self, theta: Array, rng: np.random.Generator) -> Rollout:
        """One episode of θ (shape (D,)); see `rollout_batch`."""
        return self.rollout_batch(np.asarray(theta, dtype=float)[None, :], [rng])[0]

    def rollout_batch(self, thetas: Array, rngs: Sequence[np.random.Generator]) -> list[Rollout]:
        """B episodes in one `simulate_batch` call; thetas (B, D), each episode draws from its own rng."""
        return self.rollouts(self.simulate(thetas, rngs))

    def rollouts(self, res: BatchResult) -> list[Rollout]:
        """The `Rollout` (terms, series, flags, info) of every episode of a simulated batch."""
        p = self.params
        w = window_integrals(res, p.horizon, p.pre_impact, p.record_hz)
        out = []
        for i in range(len(res.failed)):
            failure = (res.t >= res.fail_time[i]) if w.failed[i] else np.zeros(res.t.shape, dtype=bool)
            series = {
                "t": res.t, "pitch": res.pitch[i], "pitch_rate": res.pitch_rate[i], "wheel_x": res.wheel_x[i],
                "wheel_v": res.wheel_v[i], "arm_q": res.arm_q[i], "current": res.current[i], "power": res.power[i],
                "terminal_power": res.terminal_power[i],
                "failure": failure.astype(np.uint8), "in_window": w.mask[i].astype(np.uint8),
            }
            info = {"momentum": float(res.momentum[i]), "impact_time": float(res.impact_time[i]),
                    "fail_time": float(res.fail_time[i]) if w.failed[i] else math.nan,
                    "window_start": float(w.start[i]), "sway_phase": float(res.sway_phase[i]),
                    "energy_total": float(res.energy[i])}
            out.append(Rollout(terms=self.terms(w, res, i), series=series, failed=bool(w.failed[i]),
                               diverged=bool(res.diverged[i]), error=res.warning[i], info=info))
        return out

    def provenance(self) -> dict[str, str]:
        """SHA-256 of the generated MJCF and the full `UbotParams` used (the simulator is calibrated
        separately, so a run records the exact physics it saw)."""
        xml = ubot_xml(self.sim_params, self.mode)
        return {"mjcf_sha256": hashlib.sha256(xml.encode()).hexdigest(),
                "ubot_params": json.dumps(dataclasses.asdict(self.sim_params), sort_keys=True)}
