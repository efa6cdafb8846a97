"""Fall bracing of the uBot-5 (thesis 6.3): the brace configuration, the stiffness policy, its controller.

After a very large impact the robot cannot recover balance; it braces: about 50 ms after the IMU
detects the impact (`UbotParams.response_delay`) the balance LQR is switched off ("moving the arms
to specific configurations and turning off the LQR controller will produce reliable transitions to
the 4-point posture", 6.2) and both arms move at `BraceParams.reach_speed` to the brace
configuration (`BraceParams.shoulder`, `BraceParams.elbow`; roll and yaw, the belt-driven joints,
stay at 0 so they carry no torque). The configuration is fixed by the physics, as in the thesis:
the hands must meet the floor about 1/4 s after the impact, and it must be reachable within the
joint speed limit from the hanging arms; `hand_floor_gap` is the planar geometry used to check it
(tests/sim/test_brace.py) and `experiments/ubot_bracing` measures the contact time.

Once the arms reach the configuration the stiffness policy θ ∈ [0, 1] sets the joint PD
proportional gain and the motor drivers' maximum PWM (a torque ceiling), both linearly (6.3):

    k_p(θ) = k_lo + θ (k_hi − k_lo),   PWM(θ) = p_lo + θ (p_hi − p_lo)   (`stiffness_gains`),

the driver limiting its terminal voltage to PWM(θ)·13.1 V and its current to the stall current at
that PWM, so the ceiling bounds the torque also when a joint is back-driven; the damping gain stays
`UbotParams.arm_kd`.
In MuJoCo these are the arm ``dcmotor`` actuators' controller gains, so each θ runs on its own
copy of the model (`stiff_variant`; the engine's ``model_variants`` hook, `varisk_cli.sim.arms`).

`BraceArms` also measures, at every physics step, the elbow cable loads of `varisk_cli.sim.damage`
(their peaks decide the hardware damage), the time the belt-driven joints spend at their slip
torque, and, at every control tick, the height of the hands above the floor (the contact time).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields

import mujoco
import numpy as np

from varisk_cli.sim.arms import ArmObs
from varisk_cli.sim.damage import DamageParams, cable_load
from varisk_cli.sim.model import ARM_JOINTS, ArmMode, UbotIndex
from varisk_cli.sim.params import Source, UbotParams

Array = np.ndarray
#: Columns (in `ARM_JOINTS` order) of the shoulder pitch and elbow of the left and right arm.
PITCH = (0, 4)
ELBOW = (3, 7)


@dataclass(frozen=True)
class BraceParams:
    """The brace configuration and the stiffness mapping (SI units, rad). Frozen."""

    shoulder: float = 0.55
    """Shoulder pitch of the brace configuration (rad, positive forward): `brace_shoulder` for the
    elbow below and a contact pitch of 0.58 rad, the pitch measured 0.25 s after the detected 14 Ns
    impact with the LQR off (0.55-0.60 over θ and seeds, experiments/ubot_bracing); rounded."""
    elbow: float = 0.6
    """Elbow of the brace configuration (rad, positive flexes the forearm forward)."""
    reach_speed: float = 3.5
    """Speed of the reference ramp to the configuration (rad/s); below the 5π/4 = 3.93 rad/s no-load speed."""
    kp_low: float = 20.0
    """PD proportional gain at θ = 0 (N·m/rad): the low end of `UbotParams.arm_kp`'s range."""
    kp_high: float = 150.0
    """PD proportional gain at θ = 1 (N·m/rad): the high end of `UbotParams.arm_kp`'s range."""
    pwm_low: float = 0.06
    """Maximum PWM at θ = 0 (fraction of 13.1 V): a stall torque of ~5 N·m, what holds an arm out
    against gravity (2.4 kg at ~0.2 m)."""
    pwm_high: float = 0.31
    """Maximum PWM at θ = 1: the stall current then reaches the driver's 8 A limit
    (8 A · 0.502 Ω / 13.1 V = 0.307); a higher ceiling would change nothing at stall."""
    wheels_off: bool = True
    """Switch the balance LQR off when the brace starts (6.2)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool):
                continue
            if not math.isfinite(v):
                raise ValueError(f"BraceParams.{f.name} must be finite, got {v!r}")
        if not 0 < self.reach_speed:
            raise ValueError(f"BraceParams.reach_speed must be > 0, got {self.reach_speed!r}")
        if not 0 < self.kp_low <= self.kp_high:
            raise ValueError("BraceParams needs 0 < kp_low <= kp_high")
        if not 0 < self.pwm_low <= self.pwm_high <= 1.0:
            raise ValueError("BraceParams needs 0 < pwm_low <= pwm_high <= 1")


#: Every `BraceParams` field, its origin and range (tests/sim/test_brace.py checks the table).
SOURCES: dict[str, Source] = {
    "shoulder": Source("assumed", "hands on the floor ~1/4 s after the impact, reachable at the speed limit (6.3)", (-0.8, 0.8)),
    "elbow": Source("assumed", "a flexed elbow, so the elbow (the cable) takes the landing (6.3)", (0.0, 0.8)),
    "reach_speed": Source("assumed", "below the 5π/4 rad/s joint no-load speed (3.3.3)", (2.0, 5 * math.pi / 4)),
    "kp_low": Source("assumed", "low end of the arm PD gain range (UbotParams.arm_kp SOURCES)", (20.0, 20.0)),
    "kp_high": Source("assumed", "high end of the arm PD gain range (UbotParams.arm_kp SOURCES)", (150.0, 150.0)),
    "pwm_low": Source("assumed", "stall torque holding an arm out against gravity", (0.03, 0.1)),
    "pwm_high": Source("assumed", "stall current at the 8 A driver limit: 8·0.502/13.1", (0.28, 0.35)),
    "wheels_off": Source("thesis", "'turning off the LQR controller' for the 4-point transition (6.2)"),
}


def stiffness_gains(theta: float | Array, b: BraceParams) -> tuple[Array, Array]:
    """(k_p (N·m/rad), PWM fraction) of stiffness θ ∈ [0, 1], the linear maps of the module docstring."""
    th = np.asarray(theta, dtype=float)
    if np.any((th < 0.0) | (th > 1.0)) or not np.all(np.isfinite(th)):
        raise ValueError(f"stiffness θ must lie in [0, 1], got {theta!r}")
    return b.kp_low + th * (b.kp_high - b.kp_low), b.pwm_low + th * (b.pwm_high - b.pwm_low)


def _arm_ids(m: mujoco.MjModel) -> list[int]:
    return [m.actuator(j).id for j in ARM_JOINTS]


def belt_variant(m: mujoco.MjModel, p: UbotParams, damage: DamageParams) -> mujoco.MjModel:
    """A copy of ``m`` whose belt-driven arm joints pass at most the belt's slip torque."""
    out = copy.copy(m)
    ids = _arm_ids(m)
    for j in damage.belt_joints:
        limit = min(p.arm_current_limit * p.arm_motorconst, damage.belt_slip_torque / p.arm_gear)
        out.actuator_forcerange[ids[j]] = (-limit, limit)
    return out


def stiff_variant(base: mujoco.MjModel, p: UbotParams, kp: float, pwm: float) -> mujoco.MjModel:
    """A copy of ``base`` (a "pd"-mode model) whose arm drivers use the PD gain ``kp`` (joint side,
    N·m/rad), limit their voltage to ``pwm``·13.1 V and their current to the stall current at that
    PWM, pwm·13.1 V / R (at most the driver's own limit); the damping gain stays ``arm_kd``.

    The current limit is what makes the PWM ceiling "effectively a maximum torque threshold" (6.3)
    also while a joint is back-driven: a voltage ceiling alone would let the back-EMF drive the
    current, and the torque, up to the driver's 8 A whatever the PWM.
    """
    out = copy.copy(base)
    limit = min(p.arm_current_limit, pwm * p.supply_voltage / p.arm_motor_resistance) * p.arm_motorconst
    for i in _arm_ids(base):
        out.actuator_gainprm[i, 4] = kp / p.arm_gear**2
        out.actuator_gainprm[i, 7] = pwm * p.supply_voltage
        lo, hi = out.actuator_forcerange[i]
        out.actuator_forcerange[i] = (max(lo, -limit), min(hi, limit))
    return out


def voltage_variant(base: mujoco.MjModel, p: UbotParams) -> mujoco.MjModel:
    """A copy of ``base`` (a "pd"-mode model) whose arm drivers apply a commanded terminal voltage.

    With k_p = 0 and k_d = K²/R (motor side) the driver's voltage R/K·k_d·(v_ref − ω) + K·ω equals
    K·v_ref at every physics step, so a velocity reference v_c/K (motor side) commands v_c exactly:
    the "power" mode of sec. 4.4.3 inside a "pd"-mode model (`voltage_reference`).
    """
    out = copy.copy(base)
    k, r = p.arm_motorconst, p.arm_motor_resistance
    for i in _arm_ids(base):
        out.actuator_gainprm[i, 4] = 0.0
        out.actuator_gainprm[i, 6] = k * k / r
        out.actuator_gainprm[i, 7] = p.supply_voltage
    return out


def voltage_reference(power: Array, p: UbotParams) -> Array:
    """PD references (B, 2, 8) that make `voltage_variant` apply ``power`` (B, 8) · 13.1 V (joint side:
    the engine multiplies references by the gear)."""
    ref = np.zeros((power.shape[0], 2, 8))
    ref[:, 1] = np.clip(power, -1.0, 1.0) * p.supply_voltage / (p.arm_motorconst * p.arm_gear)
    return ref


def hand_floor_gap(pitch: float, shoulder: float, elbow: float, p: UbotParams) -> float:
    """Planar (sagittal) height of the bottom of a hand above the floor (m) with the torso pitched
    ``pitch`` about the axle, wheels on the floor, arm at (``shoulder``, ``elbow``), roll/yaw 0."""
    h_shoulder = p.trunk_height + p.torso_size[2] - 0.03
    # the torso's forward pitch swings a hanging arm backwards: the arm's world angle is shoulder − pitch
    z = (p.wheel_radius + h_shoulder * math.cos(pitch) - p.upper_arm_length * math.cos(shoulder - pitch)
         - p.forearm_length * math.cos(shoulder + elbow - pitch))
    return z - p.hand_radius


def brace_shoulder(contact_pitch: float, elbow: float, p: UbotParams) -> float:
    """The shoulder pitch (rad) at which the hands of an arm with this ``elbow`` just meet the floor
    when the torso has pitched ``contact_pitch``: the root of `hand_floor_gap` with the upper arm
    nearest the vertical (the hands ahead of the shoulders, so the 4-point posture is statically
    stable)."""
    h = p.wheel_radius + (p.trunk_height + p.torso_size[2] - 0.03) * math.cos(contact_pitch) - p.hand_radius
    # l_u cos(a) + l_f cos(a + e) = h with a = shoulder − pitch: R cos(a + φ) = h
    lu, lf = p.upper_arm_length, p.forearm_length
    c, s = lu + lf * math.cos(elbow), lf * math.sin(elbow)
    r, phi = math.hypot(c, s), math.atan2(s, c)
    if h > r:
        raise ValueError(f"the arms cannot reach the floor at pitch {contact_pitch} with elbow {elbow}")
    return contact_pitch - phi + math.acos(h / r)


def brace_reference(t_response: Array, start: Array, target: Array, speed: float) -> tuple[Array, Array]:
    """Rate-limited reference from ``start`` (8,) or (B, 8) to ``target`` (8,) at ``speed`` (rad/s),
    for response times (B,): positions and velocities (B, 8); holds ``start`` before the response."""
    step = target - start
    dur = np.abs(step) / speed
    tr = np.maximum(t_response, 0.0)[:, None]
    frac = np.where(dur > 0, np.clip(tr / np.where(dur > 0, dur, 1.0), 0.0, 1.0), 1.0)
    pos = start + frac * step
    moving = (t_response[:, None] >= 0.0) & (tr < dur)
    vel = np.where(moving, np.sign(step) * speed, 0.0)
    return pos, vel


def elbow_cable_loads(states: Array, sens: Array, ix: UbotIndex, p: UbotParams,
                      prev_qd: Array | None) -> tuple[Array, Array]:
    """|Elbow cable load| (B, k, 2) (left, right; N·m at the joint) at each of the k physics steps of
    one control period (``states`` (B, k, nstate), ``sens`` (B, k, nsensor)), and the arm joint
    velocities of the last step (pass them back as ``prev_qd`` next period; None at the start).

    An elastic cable (`UbotParams.elbow_cable_stiffness` > 0, its stretch a joint of the model)
    carries its spring-damper force k·s + c·ṡ; a rigid one what the drive passes to the link,
    `varisk_cli.sim.damage.cable_load` (the rigid limit of the same force).
    """
    qd = states[:, :, ix.arm_v]  # (B, k, 8)
    if ix.cable_q.size:
        s, sd = states[:, :, ix.cable_q], states[:, :, ix.cable_v]
        return np.abs(p.elbow_cable_stiffness * s + p.elbow_cable_damping * sd), qd[:, -1].copy()
    cols = list(ELBOW)
    tau = sens[:, :, ix.frc_sensor[3:]][:, :, cols] * p.arm_gear
    prev = np.zeros_like(qd[:, :1]) if prev_qd is None else prev_qd[:, None]
    qacc = np.diff(np.concatenate([prev, qd], axis=1), axis=1) / p.timestep
    load = cable_load(tau, qacc[:, :, cols], qd[:, :, cols], p.arm_rotor_inertia * p.arm_gear**2, p.joint_damping)
    return np.abs(load), qd[:, -1].copy()


class BraceArms:
    """The brace (module docstring) with stiffness θ per episode, in "pd" mode.

    Args:
        thetas: (B, 1) stiffness per episode, in [0, 1].
        params: the simulation parameters. brace: the configuration and mapping. damage: cable and belt.
        track_hands: measure the hands' height each control tick (the contact time, in ``extras``).
        strengths: (B, 2) the trials' drawn elbow cable strengths (N·m), passed through to ``extras``.
    """

    mode: ArmMode = "pd"

    def __init__(self, thetas: Array, params: UbotParams, brace: BraceParams, damage: DamageParams,
                 track_hands: bool = True, strengths: Array | None = None) -> None:
        self.thetas = np.asarray(thetas, dtype=float).reshape(-1, 1)
        stiffness_gains(self.thetas[:, 0], brace)  # raises outside [0, 1]
        self.p, self.brace, self.damage, self.track_hands = params, brace, damage, track_hands
        b = self.thetas.shape[0]
        self.start = np.asarray(params.arm_initial, dtype=float)
        self.target = self.start.copy()
        self.target[list(PITCH)] = brace.shoulder
        self.target[list(ELBOW)] = brace.elbow
        self.reach_time = float(np.max(np.abs(self.target - self.start)) / brace.reach_speed)
        self.variant = np.zeros(b, dtype=int)
        self.wheel_gate = np.ones(b)
        self.peak_cable = np.zeros((b, 2))
        self.slip_time = np.zeros(b)
        self.contact_time = np.full(b, np.nan)
        self._prev_qd: Array | None = None
        self._m: mujoco.MjModel | None = None
        self._d: mujoco.MjData | None = None
        self.strengths = np.full((b, 2), np.nan) if strengths is None else np.asarray(strengths, dtype=float)

    def take(self, idx: Array) -> BraceArms:
        i = np.asarray(idx, dtype=int)
        return BraceArms(self.thetas[i], self.p, self.brace, self.damage, self.track_hands, self.strengths[i])

    def model_variants(self, m: mujoco.MjModel) -> list[mujoco.MjModel]:
        """[hold (the belt-capped model), then one stiffness model per episode]."""
        self._m, self._d = m, mujoco.MjData(m)
        base = belt_variant(m, self.p, self.damage)
        kp, pwm = stiffness_gains(self.thetas[:, 0], self.brace)
        return [base] + [stiff_variant(base, self.p, float(k), float(w)) for k, w in zip(kp, pwm, strict=True)]

    def __call__(self, obs: ArmObs) -> Array:
        b = obs.q.shape[0]
        pos, vel = brace_reference(obs.t_response, self.start, self.target, self.brace.reach_speed)
        ref = np.empty((b, 2, 8))
        ref[:, 0], ref[:, 1] = pos, vel
        stiff = obs.t_response >= self.reach_time
        self.variant = np.where(stiff, np.arange(1, b + 1), 0)
        if self.brace.wheels_off:
            self.wheel_gate = np.where(obs.t_response >= 0.0, 0.0, 1.0)
        return ref

    def observe_steps(self, tick: int, states: Array, sens: Array, ix: UbotIndex) -> None:
        """Peak elbow cable loads and belt-slip time over the physics steps of one control period."""
        p = self.p
        load, self._prev_qd = elbow_cable_loads(states, sens, ix, p, self._prev_qd)
        self.peak_cable = np.maximum(self.peak_cable, np.nanmax(load, axis=1))
        tau = sens[:, :, ix.frc_sensor[3:]] * p.arm_gear  # (B, k, 8) joint-side arm drive torques
        belts = list(self.damage.belt_joints)
        if belts:
            at_cap = np.abs(tau[:, :, belts]) >= self.damage.belt_slip_torque * (1.0 - 1e-9)
            self.slip_time += np.sum(np.any(at_cap, axis=2), axis=1) * p.timestep
        if self.track_hands and self._m is not None and self._d is not None:
            self._hands(tick, states[:, -1])

    def _hands(self, tick: int, last: Array) -> None:
        m, d = self._m, self._d
        assert m is not None and d is not None
        t = (tick + 1) * self.p.control_dt
        sites = [m.site("l_hand").id, m.site("r_hand").id]
        for i in np.flatnonzero(np.isnan(self.contact_time)):
            mujoco.mj_setState(m, d, last[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
            mujoco.mj_kinematics(m, d)
            if min(d.site_xpos[s][2] for s in sites) - self.p.hand_radius < 2e-3:
                self.contact_time[i] = t

    def extras(self) -> dict[str, Array]:
        return {"peak_cable": self.peak_cable, "slip_time": self.slip_time, "hand_contact_time": self.contact_time,
                "strength": self.strengths}
