"""The compiled episode loop of the uBot-5 engine: sensors, detectors, LQR, arm controller and
energy bookkeeping of one impact episode in machine code, stepping MuJoCo's C ``mj_step`` directly.

The numpy engine (`varisk_cli.sim.engine`) spends a control tick's Python (the measurement, the
LQR, the controller, the energy sums, the ``mujoco.rollout`` call) beside ~30 µs of physics; at
batch 1 (a q = 1 VBO loop) that Python is a third of the time. Here one numba function runs a whole
episode: per tick it evaluates exactly the arithmetic of `engine._Loop` for one episode (the same
IEEE-754 operations in the same order, ``math.atan2`` and ``math.exp`` as there) and calls
``mj_step`` ``control_substeps`` times on one ``MjData``, as the per-step reference
(`engine.simulate_reference`) does. So an episode's result is bit-identical to the reference and
to the numpy engine (tested in tests/sim/test_compiled.py).

It covers the controllers the learning studies run episode after episode: `HoldArms` (fixed
arms, pd mode), `SplineArms` (sec. 3.3.3, pd mode: the spline's cubic coefficients depend on θ
only, so they are computed once per episode by `varisk_cli.policies.spline` itself and the loop
evaluates eq. 3.5 from them) and `ExponentialArms` (sec. 4.4.3, power mode), exactly those classes
(a subclass may change the commands). Everything else runs on the numpy engine. An episode whose
physics or controls stop being finite, whose MuJoCo step warns, or whose time drifts is handed
back (`BAIL`): the engine then runs it again from its own generator on the numpy path, which
flags the divergence as always, so the rare path keeps one implementation.

``VARISK_SIM_JIT=0`` turns the compiled loop off (the numpy engine runs every episode). The
machine code is cached by numba next to this module (or in its user-wide cache when that folder is
read-only; compiled per process where neither is writable): a fresh checkout compiles once, in
~1-1.5 s (the 45-trial uBot run: 5.4 s cold, 4.0 s after); an unreadable cache is compiled afresh
with a warning (`_call_episode`), and an unimportable numba leaves every episode to the numpy
engine (`engine._compiled_module`).
"""

from __future__ import annotations

import ctypes
import glob
import math
import os
from dataclasses import dataclass
from typing import Any

import mujoco
import numba
import numpy as np

Array = np.ndarray

BAIL = -2
"""Kernel return value: the episode needs the numpy engine (non-finite, a MuJoCo warning, time drift)."""

_FULL = int(mujoco.mjtState.mjSTATE_FULLPHYSICS.value)
_N_WARNING = len(mujoco.mjtWarning.__members__) - 1  # mjNWARNING


def _library() -> ctypes.CDLL:
    """libmujoco as the Python bindings loaded it (the same path, so the same handle and symbols)."""
    here = os.path.dirname(mujoco.__file__)
    names = sorted(glob.glob(os.path.join(here, "libmujoco.so*")) + glob.glob(os.path.join(here, "libmujoco*.dylib")))
    if not names:
        raise ImportError(f"no libmujoco shared library next to {mujoco.__file__}")
    return ctypes.CDLL(names[0])


_lib = _library()
_mj_step = _lib.mj_step
_mj_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
_mj_step.restype = None
_mj_get_state = _lib.mj_getState
_mj_get_state.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
_mj_get_state.restype = None

def _jit(**options: Any) -> Any:
    """``numba.njit(nogil=True, cache=True, **options)`` with numpy's error model (a float division
    by zero gives inf or NaN, as in the numpy engine, instead of raising); without the on-disk cache
    where numba finds no writable place for it (a read-only install without a user cache folder):
    compiled per process."""
    def wrap(fn: Any) -> Any:
        try:
            return numba.njit(nogil=True, cache=True, error_model="numpy", **options)(fn)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            return numba.njit(nogil=True, error_model="numpy", **options)(fn)
    return wrap


# fparams layout
(F_DT, F_PITCH0, F_ACC_REST, F_FAIL_PITCH, F_IMPACT_THR, F_RESPONSE_DELAY, F_CATCH_DELAY, F_ENC_RES,
 F_WHEEL_R, F_YAW_DAMP, F_CATCH_DAMP, F_SUPPLY_V, F_ENERGY_SCALE, F_ARM_GEAR, F_K0, F_K1, F_K2, F_K3,
 F_KP_HOLD, F_KD_HOLD, F_KP_RET, F_KD_RET, F_KG, F_R, F_RETRACT_BELOW, F_RETRACT_AT) = range(26)
N_F = 26
# iparams layout
(I_QS, I_GY, I_ACC, I_BOB_CTRL, I_BOB_V, I_W0, I_W1, I_WQ0, I_WQ1, I_WV0, I_WV1, I_SUBSTEPS, I_PER_RECORD,
 I_TICKS, I_POWER, I_NWARN, I_SPEC) = range(17)
N_I = 17
# out (float) layout
O_FAIL_TIME, O_DETECT_TIME = range(2)


@_jit(inline="always")
def _clip1(v: float) -> float:
    # np.minimum(np.maximum(v, -1), 1): NaN propagates, as there
    if v != v:
        return v
    if v < -1.0:
        v = -1.0
    if v > 1.0:
        v = 1.0
    return v


#: spl layout: per joint (shoulder, elbow) the out segment's a, b, c, d and the back segment's,
#: then t_wp, t_f and the nominal angles
N_SPLINE = 2 * 8 + 4


@_jit(inline="always")
def _npmax(a: float, b: float) -> float:
    return a if a != a else (a if a > b else b)  # numpy's maximum: NaN propagates


@_jit(inline="always")
def _npmin(a: float, b: float) -> float:
    return a if a != a else (a if a < b else b)


@_jit()
def _spline_at(spl: Array, j: int, t: float) -> tuple[float, float]:
    """(angle, velocity) reference of pitch joint j (0 shoulder, 1 elbow) at response time t >= 0:
    `SplineArms._pitch` / `spline.reference` operation by operation, from the coefficients."""
    o = 8 * j
    a1, b1, c1, d1, a2, b2, c2, d2 = spl[o], spl[o + 1], spl[o + 2], spl[o + 3], spl[o + 4], spl[o + 5], \
        spl[o + 6], spl[o + 7]
    t_wp, t_f, home = spl[16], spl[17], spl[18 + j]
    s1 = _npmin(_npmax(t, 0.0), t_wp)  # np.clip(tt, 0.0, t_wp)
    out_pos = a1 + s1 * (b1 + s1 * (c1 + s1 * d1))
    out_vel = b1 + s1 * (2.0 * c1 + s1 * 3.0 * d1)
    s2 = _npmin(_npmax(t - t_wp, 0.0), t_f - t_wp)
    back_pos = a2 + s2 * (b2 + s2 * (c2 + s2 * d2))
    back_vel = b2 + s2 * (2.0 * c2 + s2 * 3.0 * d2)
    first = t <= t_wp
    pos = out_pos if first else back_pos
    vel = out_vel if first else back_vel
    if not (t > 0.0 and t < t_f):
        pos, vel = 0.0, 0.0
    return pos + home, vel


@_jit()
def _episode(step: Any, get_state: Any, m_addr: int, d_addr: int, d_ctrl: Array, d_sens: Array, d_warn: Array,
             fp: Array, ip: Array, arm_q: Array, arm_v: Array, arm_ctrl: Array, frc: Array, vel: Array,
             motorconst: Array, noise: Array, sway: Array, nominal: Array, lam: Array, direction: Array,
             group: Array, spl: Array, state: Array, sens: Array, ctrl: Array, cmd: Array, total: Array,
             rec_pitch: Array, rec_rate: Array, rec_wq: Array, rec_wv: Array, rec_aq: Array, rec_av: Array,
             rec_frc: Array, rec_vel: Array, motor_energy: Array, energy_after: Array, out: Array) -> int:
    """One episode (see the module docstring); ``state``/``sens`` hold the initial state (nstate,)
    and the sensors (nsensordata,) seen at tick 0 and ``d`` that state. Returns the number of ticks
    run, or `BAIL`. Shapes: arm_q, arm_v (8,) state addresses; arm_ctrl (8, 2) ctrl addresses of
    [position, velocity] (pd) or [voltage, ·] (power); frc, vel (n_motor,) sensor addresses;
    noise (ticks, 3) scaled; sway (ticks,); rec_* (n_rec, …); spl (`N_SPLINE`,): the spline
    (`_spline_row`), or empty for the other controllers."""
    dt = fp[F_DT]
    qs, gy, acc_i = ip[I_QS], ip[I_GY], ip[I_ACC]
    k_sub, per_record, n_ticks = ip[I_SUBSTEPS], ip[I_PER_RECORD], ip[I_TICKS]
    power_mode = ip[I_POWER] != 0
    n_motor = frc.shape[0]
    pitch0, acc_rest = fp[F_PITCH0], fp[F_ACC_REST]
    res, wheel_r = fp[F_ENC_RES], fp[F_WHEEL_R]
    k0, k1, k2, k3 = fp[F_K0], fp[F_K1], fp[F_K2], fp[F_K3]
    supply_v = fp[F_SUPPLY_V]
    failed = False
    undetected = True
    response_at = math.inf
    catch_at = math.inf
    first_catch = math.inf
    prev_x = 0.0
    tau0 = tau1 = tau2 = 0.0
    for tick in range(n_ticks):
        t = tick * dt
        # --- the measurement, the detectors and the LQR (engine._Loop._measure_one) ---
        w, x, y, z = sens[qs], sens[qs + 1], sens[qs + 2], sens[qs + 3]
        pitch = math.atan2(2.0 * (w * y - x * z), 1.0 - 2.0 * (x * x + y * y))
        if pitch0 != 0.0:
            pitch = pitch - pitch0
        rate = sens[gy + 1]
        n0, n1, n2 = noise[tick, 0], noise[tick, 1], noise[tick, 2]
        if not failed and abs(pitch) > fp[F_FAIL_PITCH]:
            out[O_FAIL_TIME] = t
            failed = True
        if undetected and sens[acc_i] - acc_rest + n2 > fp[F_IMPACT_THR]:
            out[O_DETECT_TIME] = t
            response_at = t + fp[F_RESPONSE_DELAY]
            catch_at = t + fp[F_CATCH_DELAY]
            first_catch = t + fp[F_CATCH_DELAY]
            undetected = False
        pitch_m = pitch + n0 + sway[tick]
        rate_m = rate + n1
        e0, e1 = state[ip[I_WQ0]] / res, state[ip[I_WQ1]] / res
        if not (math.isfinite(e0) and math.isfinite(e1)):
            return BAIL
        e0, e1 = np.rint(e0) * res, np.rint(e1) * res
        x_m = wheel_r * (0.5 * (e0 + e1) + pitch_m)
        v_m = (x_m - prev_x) / dt if tick > 0 else 0.0
        prev_x = x_m
        u = -(k0 * pitch_m + k1 * rate_m + k2 * x_m + k3 * v_m)
        turn = sens[gy + 2] * fp[F_YAW_DAMP]
        ctrl[ip[I_W0]] = u + turn
        ctrl[ip[I_W1]] = u - turn

        # --- the arm controller (HoldArms / ExponentialArms, policy_controllers.py) ---
        t_resp = t - response_at
        if not power_mode:  # HoldArms: references nominal, 0, times the gear
            for j in range(8):
                ctrl[arm_ctrl[j, 0]] = nominal[j] * fp[F_ARM_GEAR]
                ctrl[arm_ctrl[j, 1]] = 0.0 * fp[F_ARM_GEAR]
            if spl.shape[0]:  # SplineArms: the pitch joints at the nominal pose, then on eq. 3.5
                for jj in range(2):
                    if t_resp >= 0.0:
                        ref_pos, ref_vel = _spline_at(spl, jj, t_resp)
                    else:
                        ref_pos, ref_vel = spl[18 + jj], 0.0
                    for col in (jj * 3, 4 + jj * 3):  # shoulder pitch 0, 4; elbow 3, 7 (SHOULDER_PITCH, ELBOW)
                        ctrl[arm_ctrl[col, 0]] = ref_pos * fp[F_ARM_GEAR]
                        ctrl[arm_ctrl[col, 1]] = ref_vel * fp[F_ARM_GEAR]
        else:
            if t_resp >= 0.0 and t_resp >= fp[F_RETRACT_AT]:
                kp, kd, drive = fp[F_KP_RET], fp[F_KD_RET], False
            elif t_resp >= 0.0:
                kp, kd = fp[F_KP_RET], fp[F_KD_RET]
                tau0 = math.exp(-lam[0] * t_resp)
                tau1 = math.exp(-lam[1] * t_resp)
                tau2 = math.exp(-lam[2] * t_resp)
                r = fp[F_RETRACT_BELOW]
                drive = tau0 >= r or tau1 >= r or tau2 >= r
            else:  # before the response: the drivers' own PD law holds the rest pose (hold_power)
                kp, kd, drive = fp[F_KP_HOLD], fp[F_KD_HOLD], False
            kg, res_arm = fp[F_KG], fp[F_R]
            for j in range(8):
                if drive:
                    g = group[j]
                    tau_g = tau0 if g == 0 else (tau1 if g == 1 else tau2)
                    cmd[j] = direction[j] * tau_g
                else:  # retraction_power
                    qj, qdj = state[arm_q[j]], state[arm_v[j]]
                    torque = kp * (nominal[j] - qj) - kd * qdj
                    volts = res_arm * torque / kg + kg * qdj
                    volts /= supply_v
                    cmd[j] = _clip1(volts)
                ctrl[arm_ctrl[j, 0]] = _clip1(cmd[j]) * supply_v
        if t >= first_catch:
            ctrl[ip[I_BOB_CTRL]] = -fp[F_CATCH_DAMP] * state[ip[I_BOB_V]] if t >= catch_at else 0.0
        s_ctrl = 0.0
        for j in range(ctrl.shape[0]):
            s_ctrl += ctrl[j]
        if not math.isfinite(s_ctrl):
            return BAIL

        # --- the record (engine._Loop._record) ---
        if tick % per_record == 0:
            jr = tick // per_record
            rec_pitch[jr] = pitch
            rec_rate[jr] = rate
            rec_wq[jr, 0], rec_wq[jr, 1] = state[ip[I_WQ0]], state[ip[I_WQ1]]
            rec_wv[jr, 0], rec_wv[jr, 1] = state[ip[I_WV0]], state[ip[I_WV1]]
            for j in range(8):
                rec_aq[jr, j] = state[arm_q[j]]
                rec_av[jr, j] = state[arm_v[j]]
            for j in range(n_motor):
                rec_frc[jr, j] = sens[frc[j]]
                rec_vel[jr, j] = sens[vel[j]]

        # --- the physics: control_substeps mj_step calls (engine.simulate_reference) ---
        for j in range(ctrl.shape[0]):
            d_ctrl[j] = ctrl[j]
        for sub in range(k_sub):
            warned = 0
            for wi in range(ip[I_NWARN]):
                warned += d_warn[wi]
            step(m_addr, d_addr)
            for j in range(n_motor):
                a = abs(d_sens[frc[j]])
                total[j] = a if sub == 0 else total[j] + a
            now = 0
            for wi in range(ip[I_NWARN]):
                now += d_warn[wi]
            if now > warned:
                return BAIL
        get_state(m_addr, d_addr, state.ctypes.data, ip[I_SPEC])
        for j in range(sens.shape[0]):
            sens[j] = d_sens[j]

        # --- the energy and the divergence checks (engine._Loop.advance) ---
        t_end = (tick + 1) * dt
        check = 0.0
        for j in range(state.shape[0]):
            check += state[j]
        for j in range(n_motor):
            pm = total[j] / motorconst[j]
            pm *= fp[F_ENERGY_SCALE]
            total[j] = pm
            check += pm
        if not (math.isfinite(check) and state[0] - t_end <= 1e-6 and t_end - state[0] <= 1e-6):
            return BAIL
        for j in range(n_motor):
            motor_energy[j] += total[j]
        if failed:
            for j in range(n_motor):
                energy_after[j] += total[j]
    return n_ticks


@dataclass
class KernelSpec:
    """What the kernel needs of a controller: the mode and the per-episode arrays."""

    power: bool
    nominal: Array  # (8,) pd: arm_initial; power: the nominal pose
    lam: Array  # (B, 3) exponential rates (power) or zeros
    retract_at: Array  # (B,) `ExponentialArms._retracted_after`, inf for pd
    direction: Array  # (8,)
    group: Array  # (8,) joint group (power)
    retract_below: float
    spline: Array | None = None  # (B, N_SPLINE) `_spline_row` of each episode (SplineArms), else None


def enabled() -> bool:
    """The compiled loop is on unless ``VARISK_SIM_JIT=0``."""
    return os.environ.get("VARISK_SIM_JIT", "1").strip().lower() not in ("0", "false", "no", "off")


def spec_for(controller: object) -> KernelSpec | None:
    """The kernel's view of ``controller``, or None when it must run on the numpy engine (any class
    other than exactly `HoldArms` or `ExponentialArms`, or the compiled loop switched off)."""
    from varisk_cli.sim.arms import HoldArms
    from varisk_cli.sim.policy_controllers import POWER_GROUP, ExponentialArms, SplineArms

    if not enabled():
        return None
    if type(controller) is HoldArms:
        nominal = np.asarray(controller.params.arm_initial, dtype=float)
        return KernelSpec(False, nominal, np.zeros((0, 3)), np.zeros(0), np.zeros(8), np.zeros(8, dtype=np.int64), 0.0)
    if type(controller) is SplineArms:
        th = controller.thetas
        if th.ndim != 2 or th.shape[1] != 4 or controller.nominal.shape != (2,) or controller.hold.shape != (8,):
            return None
        return KernelSpec(False, np.asarray(controller.hold, dtype=float), np.zeros((0, 3)), np.zeros(0), np.zeros(8),
                          np.zeros(8, dtype=np.int64), 0.0, np.stack([_spline_row(row, controller.nominal) for row in th])
                          if len(th) else np.zeros((0, N_SPLINE)))
    if type(controller) is ExponentialArms:
        th = controller.thetas
        if th.ndim != 2 or th.shape[1] != 3 or controller.direction.shape != (8,):
            return None
        return KernelSpec(True, np.ascontiguousarray(controller.nominal, dtype=float), np.ascontiguousarray(th, dtype=float),
                     np.asarray(controller._retracted_after(), dtype=float), np.asarray(controller.direction, dtype=float),
                     np.asarray(POWER_GROUP, dtype=np.int64), controller.retract_below)
    return None


_CACHE_CHECKED = False
_IP_ARG = 8  # position of ``ip`` among `_episode`'s arguments


def _call_episode(*args: Any) -> int:
    """`_episode` (*args), surviving a corrupt machine-code cache. The first call in a process first
    runs the loop for zero ticks (no side effects) to load the cache; an index or data file numba
    cannot read (bit rot, a copy cut short: a pickle error, an empty file) would otherwise fail
    every uBot rollout with a traceback. Then caching is switched off for this process and the loop
    compiled afresh (~1 s), with a warning."""
    global _CACHE_CHECKED
    if not _CACHE_CHECKED:
        dry = list(args)
        ip = np.array(dry[_IP_ARG], copy=True)
        ip[I_TICKS] = 0
        dry[_IP_ARG] = ip
        try:
            _episode(*dry)
        except Exception as err:  # whatever reading the cache raised
            import warnings

            from numba.core.caching import NullCache

            where = getattr(_episode._cache, "_cache_path", "numba's cache folder")
            for fn in (_episode, _spline_at, _clip1, _npmax, _npmin):
                fn._cache = NullCache()  # this process compiles without reading or writing the cache
            warnings.warn(f"the uBot engine's compiled-code cache could not be read ({type(err).__name__}: {err}); "
                          f"compiling it afresh for this process. Deleting the compiled._episode files in {where} "
                          f"fixes it for good", RuntimeWarning, stacklevel=3)
            _episode(*dry)
        _CACHE_CHECKED = True
    return int(_episode(*args))


def _spline_row(theta: Array, nominal: Array) -> Array:
    """(`N_SPLINE`,) of one θ = [α_shoulder, α_elbow, t_wp, t_f]: the two segments' coefficients of
    each pitch joint as `varisk_cli.policies.spline.reference` computes them (eqs. 3.1-3.4, by
    `spline.cubic_coefficients` itself: the same bits whatever numpy's power does), t_wp, t_f and
    the nominal angles (`SplineArms.nominal`, added to the spline's offsets)."""
    from varisk_cli.policies import spline

    th = np.asarray(theta, dtype=float).reshape(1, 4)
    waypoint, t_wp, t_f = th[:, 0:2], th[:, 2:3], th[:, 3:4]
    home, zero = np.zeros(2), np.zeros(())
    out_c = spline.cubic_coefficients(home, waypoint, zero, zero, t_wp)  # each (1, 2)
    back_c = spline.cubic_coefficients(waypoint, home, zero, zero, t_f - t_wp)
    row = np.empty(N_SPLINE)
    for j in range(2):
        row[8 * j:8 * j + 8] = [float(np.broadcast_to(c, (1, 2))[0, j]) for c in (*out_c, *back_c)]
    row[16], row[17] = float(t_wp[0, 0]), float(t_f[0, 0])
    row[18:20] = np.asarray(nominal, dtype=float)
    return row


def run_episode(loop: Any, m: mujoco.MjModel, d: mujoco.MjData, ix: Any, spec: KernelSpec, row: int,
                state0: Array, sens0: Array, n_ticks: int) -> bool:
    """Run the episode of the one-episode `engine._Loop` ``loop`` (policy row ``row`` of ``spec``)
    from ``state0``/``sens0`` on scratch data ``d``, writing its records, energies, failure and
    impact times into ``loop``. Returns False (``loop`` then half-written: discard it) when the
    episode needs the numpy engine."""
    p = loop.p
    if spec.power:
        retract_below, retract_at = spec.retract_below, float(spec.retract_at[row])
        lam = spec.lam[row]
    else:
        retract_below, retract_at, lam = 0.0, math.inf, np.zeros(3)
    fp = np.empty(N_F)
    fp[[F_DT, F_PITCH0, F_ACC_REST, F_FAIL_PITCH, F_IMPACT_THR, F_RESPONSE_DELAY, F_CATCH_DELAY, F_ENC_RES,
        F_WHEEL_R, F_YAW_DAMP, F_CATCH_DAMP, F_SUPPLY_V, F_ENERGY_SCALE, F_ARM_GEAR]] = [
        loop.dt, loop.pitch0, loop.acc_rest, p.fail_pitch, p.impact_accel_threshold, p.response_delay,
        p.catch_delay, p.encoder_resolution, p.wheel_radius, p.yaw_damping, p.catch_damping, p.supply_voltage,
        loop.energy_scale, p.arm_gear]
    fp[F_K0:F_K3 + 1] = loop.k_gain
    fp[[F_KP_HOLD, F_KD_HOLD, F_KP_RET, F_KD_RET, F_KG, F_R, F_RETRACT_BELOW, F_RETRACT_AT]] = [
        p.arm_kp, p.arm_kd, p.retract_kp, p.retract_kd, p.arm_motorconst * p.arm_gear, p.arm_motor_resistance,
        retract_below, retract_at]
    ip = np.empty(N_I, dtype=np.int64)
    ip[:] = [ix.quat_sensor, ix.gyro_sensor, ix.acc_sensor, ix.bob_ctrl, ix.bob_v, ix.wheel_ctrl[0],
             ix.wheel_ctrl[1], ix.wheel_q[0], ix.wheel_q[1], ix.wheel_v[0], ix.wheel_v[1], p.control_substeps,
             loop.ticks_per_record, n_ticks, int(spec.power), _N_WARNING, _FULL]
    mujoco.mj_resetData(m, d)  # nothing of the last episode on this scratch data survives
    mujoco.mj_setState(m, d, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    rec = loop.rec
    out = np.full(2, np.nan)
    state = np.array(state0, dtype=float)
    sens = np.array(sens0, dtype=float)
    ticks = _call_episode(
        _mj_step, _mj_get_state, m._address, d._address, d.ctrl, d.sensordata, d.warning.number, fp, ip,
        np.asarray(ix.arm_q, dtype=np.int64), np.asarray(ix.arm_v, dtype=np.int64),
        np.ascontiguousarray(ix.arm_ctrl, dtype=np.int64), np.asarray(ix.frc_sensor, dtype=np.int64),
        np.asarray(ix.vel_sensor, dtype=np.int64), np.asarray(ix.motorconst, dtype=float),
        np.ascontiguousarray(loop.noise[:, :, 0]), np.ascontiguousarray(loop.sway[:, 0]), spec.nominal,
        np.ascontiguousarray(lam, dtype=float), spec.direction, spec.group,
        np.zeros(0) if spec.spline is None else np.ascontiguousarray(spec.spline[row]), state, sens, np.zeros(ix.nu),
        np.zeros(8), np.zeros(len(ix.frc_sensor)), rec["pitch"][0], rec["pitch_rate"][0], rec["wheel_q"][0],
        rec["wheel_qd"][0], rec["arm_q"][0], rec["arm_qd"][0], rec["frc"][0], rec["vel"][0], loop.motor_energy[0],
        loop.motor_energy_after_failure[0], out)
    if ticks == BAIL:
        return False
    if math.isfinite(out[O_FAIL_TIME]):
        loop.failed[0] = True
        loop.fail_time[0] = out[O_FAIL_TIME]
        loop.n_failed = 1
    if math.isfinite(out[O_DETECT_TIME]):
        loop.detect_time[0] = out[O_DETECT_TIME]
    return True
