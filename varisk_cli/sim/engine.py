"""Batched closed-loop impact rollouts of the uBot-5: a fast engine and its per-step reference.

An episode: the robot balances upright (fixed LQR, `varisk_cli.sim.lqr`) with a persistent sway; at
t = 0 the pendulum bob is released from the angle that gives the drawn momentum and strikes the
torso's back ~0.5 s later; the IMU detects the impact and, `response_delay` later, the arm controller
takes over the arms (sec. 3.3.2). A failure detector (|pitch| > `fail_pitch`, latched) stands in for
the safety rig; the bob is caught `catch_delay` after the impact so it does not strike twice.

`simulate_batch` steps the episodes together in C (``mujoco.rollout``, `control_substeps` physics
steps per control tick) and evaluates the sensors, the LQR, the failure and impact detectors and the
arm controller for a whole group of episodes as a fixed number of numpy operations per tick (for a
group of one episode, the q = 1 case, the measurement and the LQR on Python floats instead: the same
IEEE-754 operations in the same order, without numpy's per-call overhead). What does not depend on
the state (sensor noise, the balancing sway) is drawn or evaluated once per episode at setup. The
batch is split into one group per core, each stepped on its own thread (``mujoco.rollout`` releases
the GIL), so one group's numpy tick overlaps the other groups' physics. `simulate_reference` runs
one episode at a time with ``mj_step`` in a plain Python loop and gives bit-identical results
(tested).

Randomness: each episode draws everything from its own ``np.random.Generator`` at the start, in a
fixed order (momentum, sway phase, sensor noise for every tick), so an episode's trajectory does not
depend on the other episodes in its batch.
"""

from __future__ import annotations

import math
import os
import threading
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import mujoco
import mujoco.rollout
import numpy as np

from varisk_cli.sim.arms import ArmController, ArmObs
from varisk_cli.sim.lqr import BalanceLqr, design_lqr
from varisk_cli.sim.model import (
    UbotIndex,
    balance_pitch,
    build_model,
    initial_state,
    model_index,
    release_angle,
)
from varisk_cli.sim.motors import motor_current, ordered_sum, supply_power, terminal_power, terminal_voltage
from varisk_cli.sim.params import UbotParams

if TYPE_CHECKING:
    from varisk_cli.sim.compiled import KernelSpec

Array = np.ndarray
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CTRL_SPEC = mujoco.mjtState.mjSTATE_CTRL.value
_N_NOISE = 3  # pitch, pitch rate, forward acceleration
# the ufuncs' own methods: the ndarray methods (``a.sum()``) add a Python wrapper per call
_add_reduce, _max_reduce, _min_reduce = np.add.reduce, np.maximum.reduce, np.minimum.reduce


@dataclass
class BatchResult:
    """Outcome of B episodes, recorded at ``record_hz`` (T samples, t = 0, 1/record_hz, …).

    Time series are ``(B, T, …)``: episode i's series is ``result.<name>[i]``. After an episode
    diverges its samples are NaN.

    Attributes:
        t: (T,) sample times (s).
        pitch: (B, T) torso pitch from the balance posture (rad, positive forward; `balance_pitch`), true value.
        pitch_rate: (B, T) torso pitch rate (rad/s), true value.
        wheel_x: (B, T) wheel position r·(φ + θ) (m), true value.
        wheel_v: (B, T) wheel velocity (m/s), true value.
        arm_q, arm_qd: (B, T, 8) arm joint angles (rad) and velocities (rad/s), `ARM_JOINTS` order.
        current: (B, T, 11) motor currents (A), `MOTORS` order.
        voltage: (B, T, 11) motor terminal voltages (V).
        power: (B, T) supply power V·Σ|I| (W), the integrand of eq. 3.10.
        terminal_power: (B, T) Σ_motors |v|·|i| with each motor's terminal voltage (W), eq. 4.43.
        energy: (B,) ∫ V·Σ|I| dt over the episode (J), integrated at the physics rate.
        motor_energy: (B, 11) the same per motor (J).
        energy_after_failure: (B,) the part of ``energy`` drawn after the failure (J), for g(x) in 3.10.
        failed: (B,) the failure detector latched.
        fail_time: (B,) when it latched (s), NaN if never.
        impact_time: (B,) when the IMU detected the impact (s), NaN if never.
        momentum: (B,) bob momentum drawn for the episode (Ns).
        sway_phase: (B,) phase of the balancing sway at t = 0 (rad).
        diverged: (B,) the simulation became numerically unstable (flagged, not raised).
        warning: B strings, why an episode diverged ("" otherwise).
        extras: ``name -> (B, ...)`` from a controller's optional ``extras()`` (see `_Loop`).
    """

    t: Array
    pitch: Array
    pitch_rate: Array
    wheel_x: Array
    wheel_v: Array
    arm_q: Array
    arm_qd: Array
    current: Array
    voltage: Array
    power: Array
    terminal_power: Array
    energy: Array
    motor_energy: Array
    energy_after_failure: Array
    failed: Array
    fail_time: Array
    impact_time: Array
    momentum: Array
    sway_phase: Array
    diverged: Array
    warning: list[str]
    extras: dict[str, Array] = field(default_factory=dict)
    """What a controller with ``extras()`` measured, ``name -> (B, ...)`` (empty otherwise)."""


def _check_args(params: UbotParams, horizon: float, record_hz: float) -> tuple[int, int]:
    if not horizon > 0:
        raise ValueError(f"horizon must be > 0 s, got {horizon}")
    ticks_per_record = round(1.0 / (record_hz * params.control_dt))
    if ticks_per_record < 1 or abs(ticks_per_record * record_hz * params.control_dt - 1.0) > 1e-9:
        raise ValueError(f"record_hz={record_hz} must divide the control rate {1.0 / params.control_dt:g} Hz")
    return math.ceil(round(horizon / params.control_dt, 9)), ticks_per_record


class _Loop:
    """Sensors, detectors, LQR and controls of B episodes at the control rate; shared by both engines."""

    def __init__(self, params: UbotParams, lqr: BalanceLqr, ix: UbotIndex, controller: ArmController,
                 momentum_target: Array, rngs: Sequence[np.random.Generator], n_ticks: int,
                 ticks_per_record: int) -> None:
        p = params
        b = len(rngs)
        self.p, self.lqr, self.ix, self.controller = p, lqr, ix, controller
        # pitch is measured from the balance posture; the accelerometer's reading at rest there
        # (gravity along the tilted sensor axis, -g sin θ₀) is the detector's zero
        self.pitch0 = balance_pitch(p)
        self.acc_rest = -9.81 * math.sin(self.pitch0) if self.pitch0 != 0.0 else 0.0
        self.momentum = np.empty(b)
        self.sway_phase = np.empty(b)
        noise = np.empty((b, n_ticks, _N_NOISE))
        for i, rng in enumerate(rngs):
            target = float(momentum_target[i])
            offset = p.momentum_sd * rng.standard_normal() + rng.uniform(-p.momentum_spread, p.momentum_spread)
            self.momentum[i] = max(target + offset, 0.0) if target > 0.0 else 0.0
            self.sway_phase[i] = rng.uniform(0.0, 2.0 * math.pi)
            noise[i] = rng.standard_normal((n_ticks, _N_NOISE))
        # (ticks, 3, B), scaled: one contiguous row per signal and tick
        scale = np.array([p.pitch_noise, p.gyro_noise, p.accel_noise])
        self.noise = np.ascontiguousarray(np.transpose(noise * scale, (1, 2, 0)))
        self.bob_angle = np.array([release_angle(p, mom) for mom in self.momentum])
        self.b, self.dt = b, p.control_dt
        # the balancing sway of every tick, (ticks, B): per-episode constants, computed once
        ticks = np.arange(n_ticks) * self.dt
        self.sway = p.sway_amplitude * np.sin((2.0 * math.pi * p.sway_frequency * ticks)[:, None]
                                              + self.sway_phase[None, :])
        self.k_gain = [float(v) for v in lqr.K]
        self.detect_time = np.full(b, np.inf)
        # detect_time + response_delay and + catch_delay, updated when an impact is detected
        self.response_at = np.full(b, np.inf)
        self.catch_at = np.full(b, np.inf)
        self.first_detect = math.inf  # the earliest entry of detect_time
        self.first_catch = math.inf  # first_detect + catch_delay
        self.n_undetected = b  # entries of detect_time still inf
        self.n_failed = 0  # ``failed.sum()``
        self.failed = np.zeros(b, dtype=bool)
        self.fail_time = np.full(b, np.nan)
        self.diverged = np.zeros(b, dtype=bool)
        self.warning = [""] * b
        self.any_diverged = False  # ``diverged.any()``, kept so the common case skips masked writes
        self.prev_x = np.zeros(b)
        self.prev_x1 = 0.0  # prev_x of the one-episode path, a float
        n_motor = len(ix.frc_sensor)
        self.motor_energy = np.zeros((b, n_motor))
        self.motor_energy_after_failure = np.zeros((b, n_motor))
        # index arrays as slices where they are contiguous: views instead of gathers every tick
        self.frc, self.vel = _as_slice(ix.frc_sensor), _as_slice(ix.vel_sensor)
        self.arm_q, self.arm_v = _as_slice(ix.arm_q), _as_slice(ix.arm_v)
        self.wheel_q, self.wheel_v = _as_slice(ix.wheel_q), _as_slice(ix.wheel_v)
        self.ctrl = np.zeros((b, ix.nu))
        self.ctrl_flat = self.ctrl.reshape(-1)
        self.wheel_ctrl = (int(ix.wheel_ctrl[0]), int(ix.wheel_ctrl[1]))
        self.pd_mode = controller.mode == "pd"
        self.arm_power_ctrl = _as_slice(ix.arm_ctrl[:, 0])  # the voltage inputs in power mode
        self.arm_pd_ctrl = ix.arm_ctrl.T.ravel()  # position refs of the 8 joints, then velocity refs
        # the pd actuators as a (B, 8, 2) view of ctrl when they are one run ordered joint by joint
        # (position, velocity): one write per tick instead of a gather-scatter
        run = ix.arm_ctrl.ravel()
        self.arm_pd_view: Array | None = None
        if ix.arm_ctrl.shape == (8, 2) and np.array_equal(run, np.arange(run[0], run[0] + run.size)):
            view = self.ctrl[:, int(run[0]):int(run[0]) + run.size].reshape(b, 8, 2)
            # as (B, 2, 8), the controller's layout: cmd is written without a swapaxes per tick
            self.arm_pd_view = view.transpose(0, 2, 1) if np.shares_memory(view, self.ctrl) else None
        self.t_batch = np.empty(b)
        self.abs_frc: Array | None = None  # |actuator force| of a control period's k steps, (B, k, 11)
        self.energy_scale = p.supply_voltage * p.timestep
        self.observe = getattr(controller, "observe_steps", None)
        n_rec = (n_ticks - 1) // ticks_per_record + 1
        self.ticks_per_record = ticks_per_record
        # raw samples; currents, voltages and power are derived from them once, in `result`
        self.rec = {name: np.full((b, n_rec, *shape), np.nan) for name, shape in (
            ("pitch", ()), ("pitch_rate", ()), ("wheel_q", (2,)), ("wheel_qd", (2,)), ("arm_q", (8,)),
            ("arm_qd", (8,)), ("frc", (n_motor,)), ("vel", (n_motor,)))}
        self.t_rec = np.arange(n_rec) * ticks_per_record * p.control_dt

    def controls(self, tick: int, state: Array, sens: Array) -> Array:
        """Controls (B, nu) for the coming control period from the state (B, nstate) reached and the
        sensor values (B, nsensordata) of the last physics step. The returned array is reused by the
        next call.

        The measurement and the LQR (the same arithmetic, operation by operation, for any B) run on
        Python floats when B = 1 (a q = 1 loop: numpy's per-call overhead would dominate) and as
        numpy operations on (B,) columns otherwise; both give the same bits (IEEE-754 doubles,
        the C library's ``atan2`` for both, as in the compiled loop of sim/compiled.py)."""
        p, ix = self.p, self.ix
        t = tick * self.dt
        noise = self.noise[tick]
        ctrl = self.ctrl
        w0, w1 = self.wheel_ctrl
        pitch: Array | float
        rate: Array | float
        if self.b == 1:
            pitch, rate = self._measure_one(tick, t, state, sens, noise)
        else:
            pitch, rate = self._measure(tick, t, state, sens, noise)
        q = state[:, self.arm_q]
        qd = state[:, self.arm_v]
        t_resp = np.subtract(t, self.response_at)
        self.t_batch.fill(t)
        cmd = np.asarray(self.controller(ArmObs(t=self.t_batch, t_response=t_resp, q=q, qd=qd)))
        gate = getattr(self.controller, "wheel_gate", None)
        if gate is not None:  # optional: a controller that switches the balance LQR off (bracing, sec. 6.2)
            ctrl[:, w0] *= gate
            ctrl[:, w1] *= gate
        if self.pd_mode:
            if self.arm_pd_view is not None:
                np.multiply(cmd, p.arm_gear, out=self.arm_pd_view)
            else:
                ctrl[:, self.arm_pd_ctrl] = (cmd * p.arm_gear).reshape(cmd.shape[0], -1)
        else:
            volts = np.minimum(np.maximum(cmd, -1.0), 1.0)  # np.clip(cmd, -1, 1) without its wrapper
            volts *= p.supply_voltage
            ctrl[:, self.arm_power_ctrl] = volts
        if t >= self.first_catch:  # no bob is caught before the first detection's catch
            if self.b == 1:  # the np.where below on floats
                ctrl[0, ix.bob_ctrl] = -p.catch_damping * float(state[0, ix.bob_v]) if t >= self.catch_at[0] else 0.0
            else:
                caught = t >= self.catch_at
                ctrl[:, ix.bob_ctrl] = np.where(caught, -p.catch_damping * state[:, ix.bob_v], 0.0)

        # one sum carries any NaN/Inf (an overflow to Inf only sends a finite batch to the exact check)
        if not math.isfinite(_add_reduce(self.ctrl_flat)):
            finite = np.isfinite(ctrl).all(axis=1)
            if not finite.all():
                bad = ~finite & ~self.diverged
                for i in np.flatnonzero(bad):
                    self.warning[i] = f"non-finite control at t={t:.3f} s (arm controller output or sensor)"
                self.diverged |= bad
                self.any_diverged = True
        if self.any_diverged:
            ctrl[self.diverged] = 0.0

        if tick % self.ticks_per_record == 0:
            self._record(tick // self.ticks_per_record, state, sens, pitch, rate)
        return ctrl

    def _detected(self, hit: Array, t: float) -> None:
        """Latch the impact detection of the episodes ``hit`` (B,) at time t."""
        p = self.p
        self.detect_time[hit] = t
        self.response_at[hit] = self.detect_time[hit] + p.response_delay
        self.catch_at[hit] = self.detect_time[hit] + p.catch_delay
        self.first_detect = min(self.first_detect, t)
        self.first_catch = self.first_detect + p.catch_delay
        self.n_undetected = int(np.count_nonzero(np.isinf(self.detect_time)))

    def _measure(self, tick: int, t: float, state: Array, sens: Array, noise: Array) -> tuple[Array, Array]:
        """Sensors, detectors and the LQR's wheel commands of B > 1 episodes (written into ``ctrl``);
        returns the true pitch and pitch rate (B,)."""
        p, ix, k = self.p, self.ix, self.lqr.K
        qs = ix.quat_sensor
        w, x, y, z = sens[:, qs], sens[:, qs + 1], sens[:, qs + 2], sens[:, qs + 3]
        # the C library's atan2 element by element (B calls, nothing beside the physics): numpy's
        # SIMD arctan2 differs from it in the last bit on some CPUs, and the one-episode and compiled
        # paths (`_measure_one`, sim/compiled.py) use it
        pitch = np.fromiter(map(math.atan2, (2.0 * (w * y - x * z)).tolist(), (1.0 - 2.0 * (x * x + y * y)).tolist()),
                            dtype=float, count=self.b)
        if self.pitch0 != 0.0:
            pitch -= self.pitch0
        rate = sens[:, ix.gyro_sensor + 1]

        if self.n_failed < self.b:
            over = np.abs(pitch) > p.fail_pitch
            if np.count_nonzero(over):
                newly_failed = ~self.failed & over
                if np.count_nonzero(newly_failed):
                    self.fail_time[newly_failed] = t
                    self.failed |= newly_failed
                    self.n_failed = int(np.count_nonzero(self.failed))
        if self.n_undetected:
            acc = sens[:, ix.acc_sensor] - self.acc_rest
            acc += noise[2]
            hit = acc > p.impact_accel_threshold
            hit &= np.isinf(self.detect_time)
            if np.count_nonzero(hit):
                self._detected(hit, t)

        pitch_m = pitch + noise[0]
        pitch_m += self.sway[tick]
        rate_m = rate + noise[1]
        enc = np.rint(state[:, self.wheel_q] / p.encoder_resolution)  # np.round(·) at 0 decimals, without its wrapper
        enc *= p.encoder_resolution
        e = enc[:, 0] + enc[:, 1]
        e *= 0.5
        e += pitch_m
        x_m = np.multiply(p.wheel_radius, e, out=e)
        if tick > 0:
            v_m = x_m - self.prev_x
            v_m /= self.dt
        else:
            v_m = np.zeros_like(x_m)
        self.prev_x = x_m
        u = k[0] * pitch_m
        u += k[1] * rate_m
        u += k[2] * x_m
        u += k[3] * v_m
        np.negative(u, out=u)
        turn = sens[:, ix.gyro_sensor + 2] * p.yaw_damping
        w0, w1 = self.wheel_ctrl
        np.add(u, turn, out=self.ctrl[:, w0])
        np.subtract(u, turn, out=self.ctrl[:, w1])
        return pitch, rate

    def _measure_one(self, tick: int, t: float, state: Array, sens: Array, noise: Array) -> tuple[float, float]:
        """`_measure` for one episode on Python floats: the same operations in the same order."""
        p, k = self.p, self.k_gain
        qs, gy = self.ix.quat_sensor, self.ix.gyro_sensor
        s = sens[0]
        w, x, y, z = s[qs:qs + 4].tolist()
        pitch = math.atan2(2.0 * (w * y - x * z), 1.0 - 2.0 * (x * x + y * y))
        if self.pitch0 != 0.0:
            pitch = pitch - self.pitch0
        rate = float(s[gy + 1])
        n0, n1, n2 = noise[:, 0].tolist()

        if self.n_failed == 0 and abs(pitch) > p.fail_pitch:
            self.fail_time[0] = t
            self.failed[0] = True
            self.n_failed = 1
        if self.n_undetected and float(s[self.ix.acc_sensor]) - self.acc_rest + n2 > p.impact_accel_threshold:
            self._detected(np.ones(1, dtype=bool), t)

        pitch_m = pitch + n0 + float(self.sway[tick, 0])
        rate_m = rate + n1
        res = p.encoder_resolution
        q0, q1 = state[0, self.wheel_q].tolist()
        e0, e1 = q0 / res, q1 / res
        if math.isfinite(e0) and math.isfinite(e1):
            e0, e1 = float(round(e0)) * res, float(round(e1)) * res  # round half to even, as np.rint
        else:
            e0, e1 = (float(v) for v in np.rint(np.array([e0, e1])) * res)
        x_m = p.wheel_radius * (0.5 * (e0 + e1) + pitch_m)
        v_m = (x_m - self.prev_x1) / self.dt if tick > 0 else 0.0
        self.prev_x1 = x_m
        u = -(k[0] * pitch_m + k[1] * rate_m + k[2] * x_m + k[3] * v_m)
        turn = float(s[gy + 2]) * p.yaw_damping
        w0, w1 = self.wheel_ctrl
        ctrl = self.ctrl[0]
        ctrl[w0] = u + turn
        ctrl[w1] = u - turn
        return pitch, rate

    def _record(self, j: int, state: Array, sens: Array, pitch: Array | float, rate: Array | float) -> None:
        # raw wheel angles and velocities; wheel_x and wheel_v are derived from them in `result`
        rec = self.rec
        values = ((rec["pitch"], pitch), (rec["pitch_rate"], rate), (rec["wheel_q"], state[:, self.wheel_q]),
                  (rec["wheel_qd"], state[:, self.wheel_v]), (rec["arm_q"], state[:, self.arm_q]),
                  (rec["arm_qd"], state[:, self.arm_v]), (rec["frc"], sens[:, self.frc]),
                  (rec["vel"], sens[:, self.vel]))
        if self.any_diverged:  # a diverged episode's samples stay NaN
            ok = ~self.diverged
            for series, v in values:
                series[ok, j] = np.asarray(v)[ok] if np.ndim(v) else v
        else:
            for series, v in values:
                series[:, j] = v

    def advance(self, tick: int, states: Array, sens: Array) -> None:
        """Account for the physics steps of one control period: states (B, k, nstate) and sensor
        values (B, k, nsensordata) of each of the k steps. Flags divergence, integrates energy."""
        ix = self.ix
        t_end = (tick + 1) * self.dt
        # V · Σ_steps |i| · dt per motor, the k steps summed in time order
        # (axis 1 is not the innermost, so numpy adds its k entries one after another, in order)
        frc = sens[:, :, self.frc]
        if self.abs_frc is None or self.abs_frc.shape != frc.shape:
            self.abs_frc = np.empty(frc.shape)
        total = _add_reduce(np.abs(frc, out=self.abs_frc), axis=1)
        per_motor = np.divide(total, ix.motorconst, out=total)  # motor_current(total, motorconst)
        per_motor *= self.energy_scale
        # A NaN/Inf inside the period persists to its last state (MuJoCo steps on from it) or, for the
        # sensors, into the integrated energy; MuJoCo's own instability reset rewinds time. Checking
        # those instead of every substep keeps this O(B) per tick.
        last = states[:, -1]
        # one sum carries any NaN/Inf (an overflow to Inf only sends a finite batch to the exact check)
        if self.b == 1:
            t_lo = t_hi = float(last[0, 0])
        else:
            t_lo, t_hi = float(_min_reduce(last[:, 0])), float(_max_reduce(last[:, 0]))
        if not (math.isfinite(float(_add_reduce(last, axis=None)) + float(_add_reduce(per_motor, axis=None)))
                and t_hi - t_end <= 1e-6 and t_end - t_lo <= 1e-6):
            finite = np.isfinite(last).all(axis=1) & np.isfinite(per_motor).all(axis=1)
            bad = (~finite | ~(np.abs(last[:, 0] - t_end) <= 1e-6)) & ~self.diverged
            for i in np.flatnonzero(bad):
                self.warning[i] = (f"MuJoCo warning near t={t_end:.3f} s: unstable simulation (NaN, Inf or "
                                   f"huge ctrl, qpos, qvel or qacc); episode stopped"
                                   if finite[i] else f"non-finite state near t={t_end:.3f} s")
            self.diverged |= bad
            self.any_diverged = True
        if self.any_diverged:
            per_motor[self.diverged] = np.nan
        self.motor_energy += per_motor
        if self.observe is not None:  # optional: a controller that measures every physics step (sim/brace.py)
            self.observe(tick, states, sens, ix)
        if self.n_failed:
            self.motor_energy_after_failure += np.where(self.failed[:, None], per_motor, 0.0)

    def result(self) -> BatchResult:
        rec, p, ix = self.rec, self.p, self.ix
        detect = np.where(np.isfinite(self.detect_time), self.detect_time, np.nan)
        current = motor_current(rec["frc"], ix.motorconst)
        voltage = terminal_voltage(current, rec["vel"], ix.motorconst, ix.resistance)
        wq, wv = rec["wheel_q"], rec["wheel_qd"]
        return BatchResult(
            t=self.t_rec, pitch=rec["pitch"], pitch_rate=rec["pitch_rate"],
            wheel_x=p.wheel_radius * (0.5 * (wq[..., 0] + wq[..., 1]) + rec["pitch"]),
            wheel_v=p.wheel_radius * (0.5 * (wv[..., 0] + wv[..., 1]) + rec["pitch_rate"]), arm_q=rec["arm_q"], arm_qd=rec["arm_qd"], current=current,
            voltage=voltage, power=supply_power(current, p.supply_voltage),
            terminal_power=terminal_power(current, voltage), energy=ordered_sum(self.motor_energy, axis=1),
            motor_energy=self.motor_energy,
            energy_after_failure=ordered_sum(self.motor_energy_after_failure, axis=1), failed=self.failed.copy(),
            fail_time=self.fail_time, impact_time=detect, momentum=self.momentum,
            sway_phase=self.sway_phase, diverged=self.diverged.copy(), warning=list(self.warning),
            extras=dict(extras()) if (extras := getattr(self.controller, "extras", None)) is not None else {},
        )


def _as_slice(idx: Array) -> slice | Array:
    """``idx`` as an equivalent slice when it is a contiguous ascending run, else ``idx`` itself."""
    idx = np.asarray(idx)
    if idx.ndim == 1 and idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _targets(impact_momentum: float | Sequence[float], n: int) -> Array:
    """The target momentum of each of n episodes (n,), from a scalar or one value per episode."""
    target = np.asarray(impact_momentum, dtype=float)
    if target.ndim > 1 or target.size not in (1, n):
        raise ValueError(f"impact_momentum: need a scalar or one value per rngs entry ({n}), got shape "
                         f"{target.shape}")
    return np.broadcast_to(target, (n,))


def _setup(params: UbotParams, controller: ArmController, impact_momentum: float | Sequence[float],
           rngs: Sequence[np.random.Generator], horizon: float, record_hz: float
           ) -> tuple[mujoco.MjModel, UbotIndex, _Loop, Array, int]:
    n = len(rngs)
    target = _targets(impact_momentum, n)
    n_ticks, per_record = _check_args(params, horizon, record_hz)
    m = build_model(params, controller.mode)
    ix = model_index(m)
    loop = _Loop(params, design_lqr(params), ix, controller, target, rngs, n_ticks, per_record)
    state0 = initial_state(m, params, loop.bob_angle) if n else np.empty((0, ix.nstate))
    return m, ix, loop, state0, n_ticks


def _initial_sensors(m: mujoco.MjModel, state: Array, d: mujoco.MjData | None = None) -> Array:
    """Sensor values (nsensordata,) at a state, as the control of tick 0 sees them (``d``: scratch)."""
    d = mujoco.MjData(m) if d is None else d
    mujoco.mj_setState(m, d, state, _FULL)
    mujoco.mj_forward(m, d)
    return d.sensordata.copy()


def simulate_batch(params: UbotParams, controller: ArmController, impact_momentum: float | Sequence[float],
                   rngs: Sequence[np.random.Generator], horizon: float, *, record_hz: float = 100.0,
                   nthread: int | None = None) -> BatchResult:
    """Run B = len(rngs) impact episodes together.

    Args:
        params: simulation parameters.
        controller: arm controller evaluated for the whole batch each control tick; its ``mode``
            ("pd" or "power") selects the arm actuation.
        impact_momentum: target bob momentum (Ns), scalar or (B,); the drawn momentum adds a normal
            offset of s.d. `momentum_sd` and a uniform one within ± `momentum_spread`. 0 means no
            impact (the bob hangs at rest).
        rngs: one Generator per episode; its only source of randomness.
        horizon: episode length from the bob's release (s).
        record_hz: sampling rate of the returned series (must divide the control rate).
        nthread: rollout threads (default: min(CPU count, B)).

    Returns:
        `BatchResult`; numerically diverged episodes are flagged with a warning, never raised.
    """
    b = len(rngs)
    nthread = min(os.cpu_count() or 1, b) if nthread is None else nthread
    if b and type(controller).__name__ in _COMPILED_CONTROLLERS:
        compiled = _compiled_module()
        spec = compiled.spec_for(controller) if compiled is not None else None
        if spec is not None:
            return _simulate_compiled(params, controller, spec, impact_momentum, rngs, horizon, record_hz, nthread)
    take = getattr(controller, "take", None)
    if nthread > 1 and b > 1 and take is not None:
        # Groups of episodes stepped by ``nthread`` worker threads: ``mujoco.rollout`` releases the
        # GIL, so one group's numpy control tick overlaps the other groups' physics. One group more
        # than workers, each worker advancing whichever free group is furthest behind by one tick,
        # keeps every core busy to the end even when one core or one group is slower (a shared
        # machine, episodes that fall cost less). Episodes are independent (each draws only from its
        # own rng) and a group computes the same whichever thread steps it, so the result equals
        # the one-group run.
        n_groups = min(b, nthread + 1)
        target = np.broadcast_to(np.asarray(impact_momentum, dtype=float), (b,))
        groups = [_Group(params, take(g), target[g].tolist(), [rngs[i] for i in g], horizon, record_hz, 1)
                  for g in np.array_split(np.arange(b), n_groups)]
        _step_all(groups, nthread)
        return _concat([g.loop.result() for g in groups])
    group = _Group(params, controller, impact_momentum, rngs, horizon, record_hz, nthread)
    try:
        while group.tick < group.n_ticks:
            group.step()
    finally:
        group.close()
    return group.loop.result()


#: controllers `varisk_cli.sim.compiled` can run (checked there by exact class; this name check
#: only spares the numba import for every other controller)
_COMPILED_CONTROLLERS = ("HoldArms", "SplineArms", "ExponentialArms")


def _compiled_module() -> Any:
    """`varisk_cli.sim.compiled` (numba: imported only when an episode can use it), or None where it
    cannot be imported — a broken numba or llvmlite install: the numpy engine then runs every
    episode (the same results, slower), with one warning saying why."""
    global _COMPILED_ERROR
    try:
        from varisk_cli.sim import compiled
    except ImportError as err:
        if _COMPILED_ERROR is None:
            _COMPILED_ERROR = str(err)
            warnings.warn(f"the uBot engine's compiled episode loop is unavailable ({err}); running every episode "
                          f"on the numpy engine (the same results, slower). Reinstall numba: pip install numba",
                          RuntimeWarning, stacklevel=3)
        return None
    return compiled


_COMPILED_ERROR: str | None = None


def _simulate_compiled(params: UbotParams, controller: ArmController, spec: KernelSpec,
                       impact_momentum: float | Sequence[float], rngs: Sequence[np.random.Generator],
                       horizon: float, record_hz: float, nthread: int) -> BatchResult:
    """`simulate_batch` with every episode run by the compiled loop (`varisk_cli.sim.compiled`), the
    episodes shared among ``nthread`` threads (the loop releases the GIL). An episode the loop hands
    back (non-finite, a MuJoCo warning) is run again on the numpy engine from a copy of its
    generator taken before its draws: the same draws, so the same result as the numpy engine's."""
    import copy

    from varisk_cli.sim import compiled

    b = len(rngs)
    target = _targets(impact_momentum, b)
    n_ticks, per_record = _check_args(params, horizon, record_hz)
    m = build_model(params, controller.mode)
    ix = model_index(m)
    lqr = design_lqr(params)
    take = getattr(controller, "take", None)
    saved = [copy.deepcopy(g) for g in rngs]
    loops = [_Loop(params, lqr, ix, controller if take is None else take(np.array([i])), target[i:i + 1],
                   rngs[i:i + 1], n_ticks, per_record) for i in range(b)]
    scratch = mujoco.MjData(m)
    starts = [initial_state(m, params, lp.bob_angle)[0] for lp in loops]
    sens0 = [_initial_sensors(m, s, scratch) for s in starts]
    parts: list[BatchResult | None] = [None] * b
    lock = threading.Lock()
    todo = iter(range(b))

    def work(d: mujoco.MjData) -> None:
        while True:
            with lock:
                i = next(todo, None)
            if i is None:
                return
            ok = compiled.run_episode(loops[i], m, d, ix, spec, i, starts[i], sens0[i], n_ticks)
            if ok:
                parts[i] = loops[i].result()
            else:  # the numpy engine flags what the compiled loop only noticed
                one = controller if take is None else take(np.array([i]))
                group = _Group(params, one, [float(target[i])], [saved[i]], horizon, record_hz, 1)
                try:
                    while group.tick < group.n_ticks:
                        group.step()
                finally:
                    group.close()
                parts[i] = group.loop.result()

    n_workers = max(1, min(nthread, b))
    if n_workers == 1:
        work(scratch)
    else:
        errors: list[BaseException] = []

        def guarded() -> None:
            try:
                work(mujoco.MjData(m))
            except BaseException as err:
                errors.append(err)

        threads = [threading.Thread(target=guarded, daemon=True) for _ in range(n_workers)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            raise errors[0]
    return _concat([r for r in parts if r is not None])


class _Group:
    """Episodes simulated together, advanced one control tick per `step`, on ``nthread`` rollout
    threads (1: on the calling thread)."""

    def __init__(self, params: UbotParams, controller: ArmController, impact_momentum: float | Sequence[float],
                 rngs: Sequence[np.random.Generator], horizon: float, record_hz: float, nthread: int) -> None:
        m, ix, self.loop, state, self.n_ticks = _setup(params, controller, impact_momentum, rngs, horizon, record_hz)
        b, k = state.shape[0], params.control_substeps
        self.tick = 0
        if b == 0:
            self.n_ticks = 0
        # one chunk of episodes per thread: a control period is only k steps, so the pool's default
        # of ~10 small chunks per thread spends a large share of each call on dispatch
        self.chunk = max(1, math.ceil(b / max(nthread, 1)))
        self.k, self.models = k, [m] * b
        # optional: a controller that selects, per episode and control tick, one of its model variants
        # (the same model with other actuator gains: `ArmController` in sim/arms.py)
        variants = getattr(controller, "model_variants", None)
        self.variants: list[mujoco.MjModel] | None = variants(m) if variants is not None else None
        self.datas = [mujoco.MjData(m) for _ in range(max(nthread, 1))]
        self.state, self.state0 = state, state.copy()
        self.sens = np.stack([_initial_sensors(m, s, self.datas[0]) for s in state]) if b else np.empty((0, m.nsensordata))
        self.states = np.empty((b, k, ix.nstate))
        self.sensors = np.empty((b, k, m.nsensordata))
        self.control = np.empty((b, k, ix.nu))
        # nthread=1 → no pool, the steps run on the calling thread (no hand-off to a pool thread per tick)
        self.pool: mujoco.rollout.Rollout | None = mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0)

    def step(self) -> None:
        """Simulate the next control period of every episode; closes the rollout pool after the last."""
        loop, tick, states, sensors = self.loop, self.tick, self.states, self.sensors
        assert self.pool is not None
        self.control[:] = loop.controls(tick, self.state, self.sens)[:, None, :]
        if self.variants is not None:
            self.models = [self.variants[j] for j in loop.controller.variant]  # type: ignore[attr-defined]
        self.pool.rollout(self.models, self.datas, self.state, self.control, nstep=self.k, state=states,
                          sensordata=sensors, skip_checks=True, control_spec=_CTRL_SPEC,
                          initial_warmstart=None, chunk_size=self.chunk)
        loop.advance(tick, states, sensors)
        if loop.any_diverged:  # a diverged episode restarts from its initial state, frozen
            self.state = np.where(loop.diverged[:, None], self.state0, states[:, -1])
            self.sens = np.where(loop.diverged[:, None], 0.0, sensors[:, -1])
        else:
            self.state, self.sens = states[:, -1].copy(), sensors[:, -1].copy()
        self.tick += 1
        if self.tick >= self.n_ticks:
            self.close()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
            self.pool = None


def _step_all(groups: list[_Group], n_workers: int) -> None:
    """Run every group to its last tick on ``n_workers`` threads, least-advanced free group first.
    An exception in one step stops all workers and is raised here."""
    cond = threading.Condition()
    busy = [False] * len(groups)
    errors: list[BaseException] = []

    def next_group() -> int | None:
        with cond:
            while True:
                if errors:
                    return None
                free = [i for i, g in enumerate(groups) if not busy[i] and g.tick < g.n_ticks]
                if free:
                    i = min(free, key=lambda j: groups[j].tick)
                    busy[i] = True
                    return i
                if not any(busy):
                    return None  # all done
                cond.wait()

    def work() -> None:
        while (i := next_group()) is not None:
            try:
                groups[i].step()
            except BaseException as err:
                with cond:
                    errors.append(err)
            finally:
                with cond:
                    busy[i] = False
                    cond.notify_all()

    threads = [threading.Thread(target=work, daemon=True) for _ in range(min(n_workers, len(groups)))]
    try:
        for t in threads:
            t.start()
        try:
            for t in threads:
                t.join()
        except BaseException as err:  # e.g. Ctrl-C: let the workers finish their step, then stop
            with cond:
                errors.append(err)
                cond.notify_all()
            for t in threads:
                t.join()
            raise
    finally:
        for g in groups:
            g.close()
    if errors:
        raise errors[0]


def simulate_reference(params: UbotParams, controller: ArmController,
                       impact_momentum: float | Sequence[float], rngs: Sequence[np.random.Generator],
                       horizon: float, *, record_hz: float = 100.0) -> BatchResult:
    """The slow reference for `simulate_batch`: each episode alone, one ``mj_step`` per Python
    iteration. Same arguments and result.

    Episode i is run with ``controller.take([i])`` (its own θ). A controller without ``take`` must
    command every episode alike; one that carries per-episode policies (a ``thetas`` array) but no
    ``take`` is refused rather than run with the first episode's θ for all.
    """
    n = len(rngs)
    target = np.broadcast_to(np.asarray(impact_momentum, dtype=float), (n,))
    take = getattr(controller, "take", None)
    thetas = getattr(controller, "thetas", None)
    if take is None and thetas is not None and n > 1:
        raise ValueError("simulate_reference: the controller carries one policy per episode but has no take(idx); "
                         "give it take() or simulate one episode at a time")
    parts = []
    n_warn = len(mujoco.mjtWarning.__members__) - 1
    for i in range(n):
        ctl = take(np.array([i])) if take is not None else controller
        m, ix, loop, state, n_ticks = _setup(params, ctl, [float(target[i])], rngs[i:i + 1], horizon,
                                             record_hz)
        k = params.control_substeps
        d = mujoco.MjData(m)
        mujoco.mj_setState(m, d, state[0], _FULL)
        sens = _initial_sensors(m, state[0])[None]
        state0 = state.copy()
        variants = ctl.model_variants(m) if hasattr(ctl, "model_variants") else None
        states = np.empty((1, k, ix.nstate))
        sensors = np.empty((1, k, m.nsensordata))
        for tick in range(n_ticks):
            ctrl = loop.controls(tick, state, sens)
            mv = m if variants is None else variants[int(ctl.variant[0])]  # type: ignore[union-attr]
            for j in range(k):
                warned = sum(d.warning[w].number for w in range(n_warn))
                d.ctrl[:] = ctrl[0]
                mujoco.mj_step(mv, d)
                mujoco.mj_getState(m, d, states[0, j], _FULL)
                sensors[0, j] = d.sensordata
                if sum(d.warning[w].number for w in range(n_warn)) > warned:
                    # as mujoco.rollout does: a warning stops the episode, its last state is repeated
                    states[0, j + 1:] = states[0, j]
                    sensors[0, j + 1:] = sensors[0, j]
                    break
            loop.advance(tick, states, sensors)
            if loop.diverged[0]:
                mujoco.mj_setState(m, d, state0[0], _FULL)
                state, sens = state0.copy(), np.zeros_like(sens)
            else:
                state, sens = states[:, -1].copy(), sensors[:, -1].copy()
        parts.append(loop.result())
    return _concat(parts) if parts else simulate_batch(params, controller, impact_momentum, rngs, horizon,
                                                       record_hz=record_hz)


def _concat(parts: list[BatchResult]) -> BatchResult:
    fields = {}
    for name in BatchResult.__dataclass_fields__:
        vals = [getattr(r, name) for r in parts]
        if name == "t":
            fields[name] = vals[0]
        elif name == "warning":
            fields[name] = [w for v in vals for w in v]
        elif name == "extras":
            fields[name] = {key: np.concatenate([v[key] for v in vals], axis=0) for key in vals[0]}
        else:
            fields[name] = np.concatenate(vals, axis=0)
    return BatchResult(**fields)
