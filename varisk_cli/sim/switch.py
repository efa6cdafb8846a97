"""Brace-or-recover switching of the uBot-5 (thesis 6.4): the controller that runs both branches.

Before anything is decided the arms hold the rest pose as the recovery policy holds it before its
response (`varisk_cli.sim.policy_controllers.ExponentialArms`: the drivers' PD law as terminal
voltages, `varisk_cli.sim.arms.hold_power`), so the robot stands as in `ubot_variable_risk`. Each control tick
the gyro's pitch rate (of the last physics step) updates the impact detector
(`varisk_cli.sim.detector`); when it infers an impact of magnitude I the episode braces with
probability p(brace | I, θ) (eq. 6.2), decided by the uniform draw it was given. The chosen branch
starts at the later of the inference and the usual response time (detection + 50 ms):

* **recover**: the exponential arm power policy of a variable-risk run (4.4.3,
  `varisk_cli.sim.policy_controllers.ExponentialArms`), the LQR on;
* **brace**: the LQR off, the arms to the brace configuration, then the bracing stiffness
  (`varisk_cli.sim.brace`).

Once recovery is chosen a detected failure (|pitch| > `UbotParams.fail_pitch`) still starts a brace,
from wherever the arms are: a late brace, which the arms' speed limit makes too late to cushion
the fall (6.4). Everything runs on "pd"-mode models: the recovery's terminal voltages through
`voltage_variant`, the brace's PD gains and PWM ceiling through `stiff_variant`.
"""

from __future__ import annotations

import copy
import math

import mujoco
import numpy as np

from varisk_cli.sim.arms import ArmObs
from varisk_cli.sim.brace import (
    ELBOW,
    PITCH,
    BraceParams,
    belt_variant,
    brace_reference,
    stiff_variant,
    stiffness_gains,
    voltage_reference,
    voltage_variant,
)
from varisk_cli.sim.damage import DamageParams
from varisk_cli.sim.detector import ImpactDetector, brace_probability
from varisk_cli.sim.model import ArmMode, UbotIndex
from varisk_cli.sim.params import UbotParams
from varisk_cli.sim.policy_controllers import ExponentialArms

Array = np.ndarray
#: Variants: 0 voltage (hold, recovery), 1 nominal PD (the brace's reach), 2 the bracing stiffness.
VOLTAGE, REACH, STIFF = 0, 1, 2
#: Branch codes in ``extras["branch"]``.
UNDECIDED, RECOVER, BRACE = 0, 1, 2


class SwitchArms:
    """Both branches of 6.4 for B episodes with switching thresholds θ (B, 1).

    Args:
        thetas: (B, 1) thresholds (rad/s). uniforms: (B,) the episodes' uniform draws in [0, 1):
            brace when u < p(brace | I, θ).
        params, brace, damage: simulation, brace configuration, belt slip.
        recovery: (3,) the exponential policy [λ_left, λ_right, λ_lateral] of the recovery branch.
        stiffness: the brace branch's stiffness θ_b ∈ [0, 1].
        direction: (8,) voltage signs of the recovery branch (`ExponentialArms`). retract_below: r.
        beta, threshold, gain: the detector's filter, its threshold and the switch's slope.
    """

    mode: ArmMode = "pd"

    def __init__(self, thetas: Array, uniforms: Array, params: UbotParams, brace: BraceParams,
                 damage: DamageParams, recovery: Array, stiffness: float, direction: Array,
                 retract_below: float, beta: float, threshold: float, gain: float) -> None:
        self.thetas = np.asarray(thetas, dtype=float).reshape(-1, 1)
        self.uniforms = np.asarray(uniforms, dtype=float).reshape(-1)
        b = self.thetas.shape[0]
        self.p, self.brace, self.damage = params, brace, damage
        self.recovery = np.asarray(recovery, dtype=float).reshape(3)
        self.stiffness = float(stiffness)
        stiffness_gains(self.stiffness, brace)
        self.direction = np.asarray(direction, dtype=float)
        self.retract_below, self.beta, self.threshold, self.gain = retract_below, beta, threshold, gain
        self.arms = ExponentialArms(np.tile(self.recovery, (b, 1)), params, self.direction, retract_below)
        self.target = np.asarray(params.arm_initial, dtype=float).copy()
        self.target[list(PITCH)] = brace.shoulder
        self.target[list(ELBOW)] = brace.elbow
        self.detector = ImpactDetector(b, beta, threshold)
        self.branch = np.full(b, UNDECIDED)
        self.p_brace = np.full(b, np.nan)
        self.t_decide = np.full(b, np.nan)
        self.t_start = np.full(b, np.inf)  # when the chosen branch's arm motion starts
        self.brace_start = np.full(b, np.inf)  # when a brace (chosen or late) starts
        self.brace_from = np.tile(self.target, (b, 1))
        self.late = np.zeros(b, dtype=bool)
        self.rate = np.zeros(b)
        self.pitch = np.zeros(b)
        self.variant = np.full(b, VOLTAGE)
        self.wheel_gate = np.ones(b)
        self._tick_seen = -1

    def take(self, idx: Array) -> SwitchArms:
        i = np.asarray(idx, dtype=int)
        return SwitchArms(self.thetas[i], self.uniforms[i], self.p, self.brace, self.damage, self.recovery,
                          self.stiffness, self.direction, self.retract_below, self.beta, self.threshold, self.gain)

    def model_variants(self, m: mujoco.MjModel) -> list[mujoco.MjModel]:
        base = belt_variant(m, self.p, self.damage)
        kp, pwm = stiffness_gains(self.stiffness, self.brace)
        return [voltage_variant(base, self.p), copy.copy(base), stiff_variant(base, self.p, float(kp), float(pwm))]

    def observe_steps(self, tick: int, states: Array, sens: Array, ix: UbotIndex) -> None:
        """Keep the last physics step's gyro pitch rate and pitch: what the next tick's decision sees."""
        last = sens[:, -1]
        qs = ix.quat_sensor
        w, x, y, z = last[:, qs], last[:, qs + 1], last[:, qs + 2], last[:, qs + 3]
        self.pitch = np.arctan2(2.0 * (w * y - x * z), 1.0 - 2.0 * (x * x + y * y))
        self.rate = last[:, ix.gyro_sensor + 1]

    def __call__(self, obs: ArmObs) -> Array:
        p = self.p
        b = obs.q.shape[0]
        t = obs.t
        new = self.detector.update(self.rate)
        if new.any():
            prob = brace_probability(self.detector.magnitude[new], self.thetas[new, 0], self.gain)
            self.p_brace[new] = prob
            self.branch[new] = np.where(self.uniforms[new] < prob, BRACE, RECOVER)
            self.t_decide[new] = t[new]
            response = t[new] - obs.t_response[new]  # detection time + response delay (inf before)
            start = np.where(np.isfinite(response), np.maximum(t[new], response), t[new])
            self.t_start[new] = start
            braced = self.branch[new] == BRACE
            self.brace_start[np.flatnonzero(new)[braced]] = start[braced]
            self.brace_from[np.flatnonzero(new)[braced]] = np.asarray(p.arm_initial, dtype=float)
        fell = (self.branch == RECOVER) & ~self.late & (np.abs(self.pitch) > p.fail_pitch)
        if fell.any():  # a detected failure after a recovery attempt: brace late, from where the arms are
            self.late |= fell
            self.brace_start[fell] = t[fell]
            self.brace_from[fell] = obs.q[fell]
        # recovery, and the hold before anything is decided or before the recovery starts: the
        # exponential policy exactly as in `ubot_variable_risk`, with its response time at t_start
        # (before it `ExponentialArms` holds the rest pose with the drivers' PD law, `hold_power`;
        # after its powered phase it retracts with the low-gain controller)
        since = np.where(self.branch == RECOVER, t - self.t_start, -np.inf)
        ref = voltage_reference(self.arms(ArmObs(t=t, t_response=since, q=obs.q, qd=obs.qd)), p)
        # brace (chosen or late)
        bracing = t >= self.brace_start
        if bracing.any():
            tb = np.where(bracing, t - self.brace_start, -1.0)
            pos, vel = brace_reference(tb, self.brace_from, self.target, self.brace.reach_speed)
            reach = np.max(np.abs(self.target - self.brace_from), axis=1) / self.brace.reach_speed
            ref[bracing, 0] = pos[bracing]
            ref[bracing, 1] = vel[bracing]
            self.variant = np.where(bracing, np.where(tb >= reach, STIFF, REACH), VOLTAGE)
        else:
            self.variant = np.full(b, VOLTAGE)
        if self.brace.wheels_off:
            self.wheel_gate = np.where(bracing, 0.0, 1.0)
        return ref

    def extras(self) -> dict[str, Array]:
        return {"magnitude": self.detector.magnitude, "p_brace": self.p_brace,
                "branch": self.branch.astype(float), "late_brace": self.late.astype(float),
                "decide_time": self.t_decide,
                "brace_time": np.where(np.isfinite(self.brace_start), self.brace_start, math.nan)}
