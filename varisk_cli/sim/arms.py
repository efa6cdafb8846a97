"""The arm-controller interface of the batched engine, and the two controllers the simulator owns.

An `ArmController` is evaluated once per control tick for the whole batch. Policies (cubic-spline
reference trajectories, sec. 3.3.3; exponential power profiles, sec. 4.4.3) implement it on top of
this module; the engine holds the arms at `UbotParams.arm_initial` until it calls them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from varisk_cli.sim.model import ArmMode
from varisk_cli.sim.params import UbotParams

Array = np.ndarray


@dataclass(frozen=True)
class ArmObs:
    """What an arm controller sees at a control tick, for a batch of B episodes.

    Attributes:
        t: (B,) time since the episode started (s).
        t_response: (B,) time since the arm response began (s): the impact detection time plus
            `UbotParams.response_delay`; ``-inf`` until an impact is detected. Negative: hold.
        q: (B, 8) arm joint angles in `ARM_JOINTS` order (rad).
        qd: (B, 8) arm joint velocities (rad/s).
    """

    t: Array
    t_response: Array
    q: Array
    qd: Array


class ArmController(Protocol):
    """Arm commands for a batch, one call per control tick.

    ``mode == "pd"``: return (B, 2, 8): joint position references (rad) in ``[:, 0]`` and velocity
    references (rad/s) in ``[:, 1]``, tracked by the fixed joint PD controllers in the motor drivers.
    ``mode == "power"``: return (B, 8) commanded motor power as a signed fraction of the supply voltage
    in [-1, 1] (clipped), applied as terminal voltage (sec. 4.4.3).

    A controller may also define ``take(idx) -> controller``: the same controller for the episodes
    ``idx`` (int array) alone, in that order. The engine then splits a batch into one group per
    thread (`varisk_cli.sim.engine.simulate_batch`); without it the batch runs as one group.

    Optional, for controllers that change more than the arm commands (fall bracing and switching,
    sec. 6.3-6.4, `varisk_cli.sim.brace`); a controller without them runs exactly as before:

    * ``model_variants(m) -> list[MjModel]`` and an int array ``variant`` (B,), set by each call:
      episode i's next control period is simulated with ``variants[variant[i]]`` (the same model
      with other actuator gains, e.g. a stiffness policy's PD gains and PWM ceiling);
    * ``wheel_gate`` (B,): multiplies the balance LQR's wheel torque command (0: LQR off);
    * ``observe_steps(tick, states, sensors, ix)``: sees every physics step of each control period;
    * ``extras() -> {name: (B, ...)}``: what it measured, returned in ``BatchResult.extras``.
    """

    mode: ArmMode

    def __call__(self, obs: ArmObs) -> Array: ...


class HoldArms:
    """The fixed-arm policy: PD references at `UbotParams.arm_initial`, zero velocity."""

    mode: ArmMode = "pd"

    def __init__(self, params: UbotParams) -> None:
        self.params = params
        self._ref: dict[int, Array] = {}  # batch size -> the (read-only) references, built once

    def take(self, idx: Array) -> HoldArms:
        return self  # the same for every episode

    def __call__(self, obs: ArmObs) -> Array:
        b = obs.q.shape[0]
        ref = self._ref.get(b)
        if ref is None:
            ref = np.zeros((b, 2, 8))
            ref[:, 0] = np.asarray(self.params.arm_initial)
            ref.flags.writeable = False
            self._ref[b] = ref
        return ref


def retraction_power(q: Array, qd: Array, q_nominal: Array, params: UbotParams, *, kp: float | None = None,
                     kd: float | None = None) -> Array:
    """The fixed low-gain linear position controller that retracts the arms in power mode (sec. 4.4.3),
    as power-mode commands (B, 8) in [-1, 1].

    Joint torque τ = k_p (q_nominal − q) − k_d q̇ (`retract_kp`, `retract_kd`, or ``kp``/``kd``: the
    drivers' own `arm_kp`/`arm_kd` hold the pose before a response) is produced by the terminal
    voltage v = R·τ/(K·G) + K·G·q̇ (current τ/(K·G) plus back-EMF), divided by the supply voltage.
    Shapes: q, qd (B, 8); q_nominal (8,) or (B, 8).
    """
    kp = params.retract_kp if kp is None else kp
    kd = params.retract_kd if kd is None else kd
    kg = params.arm_motorconst * params.arm_gear
    tau = kp * (q_nominal - q) - kd * qd
    volts = params.arm_motor_resistance * tau / kg + kg * qd
    volts /= params.supply_voltage
    # np.clip's values without its Python wrapper (max then min, NaN propagated, as np.clip does)
    return np.minimum(np.maximum(volts, -1.0, out=volts), 1.0, out=volts)


def hold_power(q: Array, qd: Array, q_nominal: Array, params: UbotParams) -> Array:
    """Power-mode commands (B, 8) that hold the arms at ``q_nominal`` the way the pd-mode drivers do
    (τ = `arm_kp`·(q_nominal − q) − `arm_kd`·q̇): before an arm response the robot stands in the same
    `varisk_cli.sim.model.rest_pose` whichever mode its arm motors are driven in."""
    return retraction_power(q, qd, q_nominal, params, kp=params.arm_kp, kd=params.arm_kd)
