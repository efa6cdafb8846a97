"""Batched closed-loop lifting episodes of the uBot-5 with the sloshing bottle (thesis 5.3).

The model is the uBot-5 of `varisk_cli.sim.model` with `varisk_cli.sim.bottle.add_bottle` in the
right claw. An episode:

1. **Start** (deterministic, cached per parameter set): the arms at `UbotParams.arm_initial` (the
   task sets the right arm's start pose there), the bottle hanging upright in the claw with its
   base on the floor, the fixed LQR (`varisk_cli.sim.lqr.design_lqr_upright`, designed for the robot
   alone about upright with the arms at that pose — not its rest pose: the thesis' "fixed
   closed-loop balancing controller", as the heavy-lifting study measured it) balancing
   without noise for `settle` seconds, so the robot, the bottle and the liquid start at rest at
   the balance point they find together. Time is then reset to 0.
2. **Lift**: the arm controller's references are tracked by the fixed joint PD drivers; the LQR
   sees the same IMU noise, encoder quantisation and slow sway bias as in the impact episodes
   (`varisk_cli.sim.engine`), drawn from the episode's own generator in a fixed order (sway phase,
   then the noise of every tick), so an episode does not depend on its batch.
3. **End**, checked on the ``record_hz`` sample grid: the goal, when the bottle's centre is within
   ``goal_tolerance`` below ``goal_height`` or above it and its speed is at most ``goal_speed``
   (thesis: "reached the goal configuration with maintained low translational velocity (≤ 5
   cm/s)"); a fall, |pitch| > `UbotParams.fail_pitch` (latched: the thesis' emergency stop); a
   divergence; or the horizon. An ended episode stops being simulated.

`simulate_lift` returns the sampled series up to each episode's end. Everything is computed from
``mujoco.rollout`` steps of `UbotParams.control_substeps` physics steps per control tick.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import mujoco.rollout
import numpy as np

from varisk_cli.sim.arms import ArmController, ArmObs
from varisk_cli.sim.bottle import BottleParams, add_bottle
from varisk_cli.sim.lqr import BalanceLqr, design_lqr_upright
from varisk_cli.sim.model import ARM_JOINTS, UbotIndex, model_index, ubot_xml, upright_unpowered_qpos
from varisk_cli.sim.motors import motor_current, supply_power
from varisk_cli.sim.params import UbotParams

Array = np.ndarray
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: Columns of the right shoulder pitch and right elbow in `ARM_JOINTS` order.
R_SHOULDER, R_ELBOW = 4, 7


def lift_xml(p: UbotParams, bottle: BottleParams) -> str:
    """MJCF of the uBot-5 (PD arms) with the bottle in its right claw."""
    return add_bottle(ubot_xml(p, "pd"), bottle, p.forearm_length)


@functools.lru_cache(maxsize=8)
def lift_model(p: UbotParams, bottle: BottleParams) -> mujoco.MjModel:
    """The compiled lifting model (cached; treat as read-only)."""
    return mujoco.MjModel.from_xml_string(lift_xml(p, bottle))


@dataclass(frozen=True)
class LiftIndex:
    """Addresses of the bottle's state and sensors, on top of the robot's `UbotIndex`."""

    robot: UbotIndex
    grasp_q: int
    slosh_q: np.ndarray
    bottle_pos: int
    bottle_vel: int


def lift_index(m: mujoco.MjModel) -> LiftIndex:
    ix = model_index(m)
    return LiftIndex(robot=ix, grasp_q=ix.qpos + int(m.joint("grasp").qposadr[0]),
                     slosh_q=np.array([ix.qpos + int(m.joint(j).qposadr[0]) for j in ("slosh_x", "slosh_y")]),
                     bottle_pos=int(m.sensor("bottle_pos").adr[0]), bottle_vel=int(m.sensor("bottle_vel").adr[0]))


@dataclass(frozen=True)
class LiftStart:
    """The settled start of every lifting episode (module docstring, step 1).

    Attributes:
        state: FULLPHYSICS state at t = 0 (nstate,). sensors: sensor values there.
        bottle_gap: height of the bottle's base above the floor before settling (m; ≤ 0: touching).
        bottle_height: height of the bottle's centre at t = 0 (m).
        pitch: torso pitch at t = 0 (rad). wheel_x: LQR wheel position at t = 0 (m).
        speed: largest |qvel| at t = 0 (rad/s or m/s): how settled the start is.
    """

    state: Array
    sensors: Array
    bottle_gap: float
    bottle_height: float
    pitch: float
    wheel_x: float
    speed: float


def _pitch(sens: Array, ix: UbotIndex) -> Array:
    qs = ix.quat_sensor
    w, x, y, z = sens[..., qs], sens[..., qs + 1], sens[..., qs + 2], sens[..., qs + 3]
    return np.arctan2(2.0 * (w * y - x * z), 1.0 - 2.0 * (x * x + y * y))


def hanging_qpos(m: mujoco.MjModel, p: UbotParams) -> Array:
    """`upright_unpowered_qpos` with the bottle hanging upright in the claw: grasp = −(shoulder + elbow)."""
    qpos = upright_unpowered_qpos(m, p)
    q = np.asarray(p.arm_initial)
    qpos[int(m.joint("grasp").qposadr[0])] = -(q[R_SHOULDER] + q[R_ELBOW])
    return qpos


@functools.lru_cache(maxsize=8)
def settled_start(p: UbotParams, bottle: BottleParams, settle: float) -> LiftStart:
    """Settle the robot with the bottle on the floor for ``settle`` s, noise-free (cached)."""
    m = lift_model(p, bottle)
    lx = lift_index(m)
    ix = lx.robot
    d = mujoco.MjData(m)
    d.qpos[:] = hanging_qpos(m, p)
    mujoco.mj_forward(m, d)
    base = m.geom("bottle")
    gap = float(d.geom_xpos[base.id][2] - bottle.height / 2.0)
    lqr = design_lqr_upright(p)
    r = p.wheel_radius
    prev_x = None
    arm_ref = np.asarray(p.arm_initial) * p.arm_gear
    ctrl = np.zeros(m.nu)
    ctrl[ix.arm_ctrl[:, 0]] = arm_ref
    wq = ix.wheel_q - ix.qpos
    for _ in range(round(settle / p.control_dt)):
        sens = d.sensordata
        pitch = float(_pitch(sens, ix))
        rate = float(sens[ix.gyro_sensor + 1])
        x = r * (0.5 * (d.qpos[wq[0]] + d.qpos[wq[1]]) + pitch)
        v = 0.0 if prev_x is None else (x - prev_x) / p.control_dt
        prev_x = x
        k = lqr.K
        u = -(k[0] * pitch + k[1] * rate + k[2] * x + k[3] * v)
        turn = p.yaw_damping * float(sens[ix.gyro_sensor + 2])
        ctrl[ix.wheel_ctrl[0]], ctrl[ix.wheel_ctrl[1]] = u + turn, u - turn
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d, nstep=p.control_substeps)
    d.time = 0.0
    mujoco.mj_forward(m, d)
    state = np.empty(ix.nstate)
    mujoco.mj_getState(m, d, state, _FULL)
    pitch = float(_pitch(d.sensordata, ix))
    return LiftStart(state=state, sensors=d.sensordata.copy(), bottle_gap=gap,
                     bottle_height=float(d.sensordata[lx.bottle_pos + 2]), pitch=pitch,
                     wheel_x=r * (0.5 * (d.qpos[wq[0]] + d.qpos[wq[1]]) + pitch),
                     speed=float(np.max(np.abs(d.qvel))))


def pose_bottle_height(p: UbotParams, bottle: BottleParams, shoulder: float, elbow: float) -> float:
    """Height of the bottle's centre (m) with the robot upright, the right arm at (shoulder, elbow)
    and the bottle hanging upright: where the goal pose puts it."""
    q = list(p.arm_initial)
    q[R_SHOULDER], q[R_ELBOW] = shoulder, elbow
    pp = dataclasses.replace(p, arm_initial=tuple(q))
    m = lift_model(pp, bottle)
    d = mujoco.MjData(m)
    d.qpos[:] = hanging_qpos(m, pp)
    mujoco.mj_forward(m, d)
    return float(d.site("bottle").xpos[2])


@dataclass
class LiftResult:
    """B lifting episodes sampled at ``record_hz`` from t = 0; every series is cut at the episode's
    end sample (index ``n[i] - 1``), so series ``i`` have ``n[i]`` samples.

    Attributes:
        t: (T,) the sample grid (s) of the longest possible episode.
        n: (B,) samples of each episode.
        pitch, pitch_rate, wheel_x, wheel_v: lists of (n_i,) true torso pitch (rad), rate (rad/s),
            wheel position relative to t = 0 (m) and wheel velocity (m/s).
        bottle: list of (n_i, 3) bottle-centre positions (m); bottle_speed: (n_i,) its speed (m/s).
        slosh: list of (n_i, 2) slosh pendulum angles (rad); grasp: (n_i,) handle angle in the claw (rad).
        arm_q: list of (n_i, 8) arm joint angles (rad); current: (n_i, 11) motor currents (A).
        power: list of (n_i,) V·Σ|I| over all motors (W).
        reached: (B,) the goal was reached; end_time: (B,) time of the last sample (s).
        failed: (B,) fell (latched); fail_time: (B,) NaN if not. diverged: (B,); warning: B strings.
        sway_phase: (B,) phase of the sway bias (rad).
        states: with ``keep_states``, list of (n_i, nstate) FULLPHYSICS states at the samples (for
            rendering); else empty.
    """

    t: Array
    n: Array
    pitch: list[Array]
    pitch_rate: list[Array]
    wheel_x: list[Array]
    wheel_v: list[Array]
    bottle: list[Array]
    bottle_speed: list[Array]
    slosh: list[Array]
    grasp: list[Array]
    arm_q: list[Array]
    current: list[Array]
    power: list[Array]
    reached: Array
    end_time: Array
    failed: Array
    fail_time: Array
    diverged: Array
    warning: list[str]
    sway_phase: Array
    states: list[Array] = dataclasses.field(default_factory=list)


def simulate_lift(params: UbotParams, bottle: BottleParams, controller: ArmController,
                  rngs: Sequence[np.random.Generator], horizon: float, *, goal_height: float,
                  goal_tolerance: float = 0.02, goal_speed: float = 0.05, record_hz: float = 100.0,
                  settle: float = 3.0, keep_states: bool = False) -> LiftResult:
    """Run B = len(rngs) lifting episodes together (module docstring).

    Args:
        params: robot parameters (``arm_initial`` holds the start pose). bottle: the bottle.
        controller: "pd" arm controller; ``obs.t`` and ``obs.t_response`` are both the time since
            the start. rngs: one generator per episode. horizon: T (s).
        goal_height, goal_tolerance, goal_speed: the goal test (m, m, m/s).
        record_hz: sample rate of the series and of the end tests (must divide the control rate).
        settle: noise-free settling before t = 0 (s).
        keep_states: also return the full state at every sample (`LiftResult.states`).
    """
    if controller.mode != "pd" or not hasattr(controller, "take"):
        raise ValueError("simulate_lift: the lifting arm controller must be a 'pd' controller with take(idx)")
    take = controller.take
    p = params
    per = round(1.0 / (record_hz * p.control_dt))
    if per < 1 or abs(per * record_hz * p.control_dt - 1.0) > 1e-9:
        raise ValueError(f"record_hz={record_hz} must divide the control rate {1.0 / p.control_dt:g} Hz")
    m = lift_model(p, bottle)
    lx = lift_index(m)
    ix = lx.robot
    start = settled_start(p, bottle, settle)
    lqr: BalanceLqr = design_lqr_upright(p)
    b = len(rngs)
    n_ticks = math.ceil(round(horizon / p.control_dt, 9))
    n_rec = (n_ticks - 1) // per + 1
    t_rec = np.arange(n_rec) * per * p.control_dt
    sway_phase = np.empty(b)
    noise = np.empty((b, n_ticks, 3))
    for i, rng in enumerate(rngs):
        sway_phase[i] = rng.uniform(0.0, 2.0 * math.pi)
        noise[i] = rng.standard_normal((n_ticks, 3))
    noise *= np.array([p.pitch_noise, p.gyro_noise, p.accel_noise])

    rec: dict[str, Array] = {name: np.full((b, n_rec, *shape), np.nan) for name, shape in (
        ("pitch", ()), ("pitch_rate", ()), ("wheel_x", ()), ("wheel_v", ()), ("bottle", (3,)),
        ("bottle_speed", ()), ("slosh", (2,)), ("grasp", ()), ("arm_q", (8,)), ("frc", (len(ix.frc_sensor),)),
        *((("state", (ix.nstate,)),) if keep_states else ()))}
    n = np.zeros(b, dtype=int)
    active = np.ones(b, dtype=bool)
    reached = np.zeros(b, dtype=bool)
    failed = np.zeros(b, dtype=bool)
    fail_time = np.full(b, np.nan)
    diverged = np.zeros(b, dtype=bool)
    warning = [""] * b
    state = np.tile(start.state, (b, 1))
    sens = np.tile(start.sensors, (b, 1))
    prev_x = np.zeros(b)
    x0 = start.wheel_x
    k = p.control_substeps
    ctrl = np.zeros((b, ix.nu))
    arm_pd = ix.arm_ctrl.T.ravel()
    wq, wv = ix.wheel_q, ix.wheel_v
    data = [mujoco.MjData(m)]
    pool = mujoco.rollout.Rollout(nthread=0)
    try:
        for tick in range(n_ticks):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            t = tick * p.control_dt
            st, se = state[idx], sens[idx]
            pitch = _pitch(se, ix)
            rate = se[:, ix.gyro_sensor + 1]
            if tick % per == 0:
                j = tick // per
                qw, vw = st[:, wq], st[:, wv]
                bvel = se[:, lx.bottle_vel:lx.bottle_vel + 3]
                vals = {
                    "pitch": pitch, "pitch_rate": rate,
                    "wheel_x": p.wheel_radius * (0.5 * (qw[:, 0] + qw[:, 1]) + pitch) - x0,
                    "wheel_v": p.wheel_radius * (0.5 * (vw[:, 0] + vw[:, 1]) + rate),
                    "bottle": se[:, lx.bottle_pos:lx.bottle_pos + 3], "bottle_speed": np.linalg.norm(bvel, axis=1),
                    "slosh": st[:, lx.slosh_q], "grasp": st[:, lx.grasp_q], "arm_q": st[:, ix.arm_q],
                    "frc": se[:, ix.frc_sensor],
                }
                if keep_states:
                    vals["state"] = st
                for name, v in vals.items():
                    rec[name][idx, j] = v
                n[idx] = j + 1
                fell = np.abs(pitch) > p.fail_pitch
                goal = ((vals["bottle"][:, 2] >= goal_height - goal_tolerance)
                        & (vals["bottle_speed"] <= goal_speed))
                failed[idx[fell]] = True
                fail_time[idx[fell]] = t
                reached[idx[goal & ~fell]] = True
                active[idx[fell | goal]] = False
                keep = ~(fell | goal)
                idx, st, se, pitch, rate = idx[keep], st[keep], se[keep], pitch[keep], rate[keep]
                if idx.size == 0:
                    break
            nz = noise[idx, tick]
            sway = p.sway_amplitude * np.sin(2.0 * math.pi * p.sway_frequency * t + sway_phase[idx])
            pitch_m = pitch + nz[:, 0] + sway
            rate_m = rate + nz[:, 1]
            enc = np.round(st[:, wq] / p.encoder_resolution) * p.encoder_resolution
            x_m = p.wheel_radius * (0.5 * (enc[:, 0] + enc[:, 1]) + pitch_m)
            v_m = (x_m - prev_x[idx]) / p.control_dt if tick > 0 else np.zeros_like(x_m)
            prev_x[idx] = x_m
            gain = lqr.K
            u = -(gain[0] * pitch_m + gain[1] * rate_m + gain[2] * x_m + gain[3] * v_m)
            turn = p.yaw_damping * se[:, ix.gyro_sensor + 2]
            c = ctrl[idx]
            c[:, ix.wheel_ctrl[0]] = u + turn
            c[:, ix.wheel_ctrl[1]] = u - turn
            tt = np.full(idx.size, t)
            cmd = np.asarray(take(idx)(ArmObs(t=tt, t_response=tt, q=st[:, ix.arm_q],
                                                         qd=st[:, ix.arm_v])))
            c[:, arm_pd] = (cmd * p.arm_gear).reshape(idx.size, -1)
            bad = ~np.isfinite(c).all(axis=1)
            c[bad] = 0.0
            states = np.empty((idx.size, k, ix.nstate))
            sensors = np.empty((idx.size, k, m.nsensordata))
            pool.rollout([m] * idx.size, data, st, np.repeat(c[:, None, :], k, axis=1), nstep=k, state=states,
                         sensordata=sensors, skip_checks=True, control_spec=mujoco.mjtState.mjSTATE_CTRL.value,
                         initial_warmstart=None)
            last = states[:, -1]
            t_end = (tick + 1) * p.control_dt
            bad |= ~np.isfinite(last).all(axis=1) | ~(np.abs(last[:, 0] - t_end) <= 1e-6)
            for i in idx[bad]:
                warning[i] = f"unstable simulation near t={t_end:.3f} s (non-finite control or state); episode stopped"
            diverged[idx[bad]] = True
            active[idx[bad]] = False
            state[idx], sens[idx] = last, sensors[:, -1]
    finally:
        pool.close()
    end_time = np.where(n > 0, (n - 1) * per * p.control_dt, 0.0)
    current = motor_current(rec.pop("frc"), ix.motorconst)
    power = supply_power(current, p.supply_voltage)

    def cut(a: Array) -> list[Array]:
        return [a[i, :n[i]].copy() for i in range(b)]

    return LiftResult(t=t_rec, n=n, pitch=cut(rec["pitch"]), pitch_rate=cut(rec["pitch_rate"]),
                      wheel_x=cut(rec["wheel_x"]), wheel_v=cut(rec["wheel_v"]), bottle=cut(rec["bottle"]),
                      bottle_speed=cut(rec["bottle_speed"]), slosh=cut(rec["slosh"]), grasp=cut(rec["grasp"]),
                      arm_q=cut(rec["arm_q"]), current=cut(current), power=cut(power), reached=reached,
                      end_time=end_time, failed=failed, fail_time=fail_time, diverged=diverged, warning=warning,
                      sway_phase=sway_phase, states=cut(rec["state"]) if keep_states else [])


__all__ = ["ARM_JOINTS", "LiftResult", "LiftStart", "lift_model", "lift_xml", "pose_bottle_height",
           "settled_start", "simulate_lift"]
