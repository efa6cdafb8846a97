"""The batched engine: equals the per-step reference, is seeded per episode, flags failure and
divergence, and measures energy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from varisk_cli.sim.arms import ArmObs, HoldArms, retraction_power
from varisk_cli.sim.engine import BatchResult, simulate_batch, simulate_reference
from varisk_cli.sim.model import ArmMode
from varisk_cli.sim.params import UbotParams

P = UbotParams()


class SwingForward:
    """PD mode: both shoulders swing forward to 1.2 rad over 0.3 s after the response starts."""

    mode: ArmMode = "pd"

    def __call__(self, obs: ArmObs) -> np.ndarray:
        s = np.clip(obs.t_response / 0.3, 0.0, 1.0)[:, None]
        ref = np.zeros((obs.q.shape[0], 2, 8))
        ref[:, 0, [0, 4]] = 1.2 * s
        return ref


class PowerPulse:
    """Power mode: an exponential power profile on the shoulder pitch, then low-gain retraction."""

    mode: ArmMode = "power"

    def __call__(self, obs: ArmObs) -> np.ndarray:
        tau = np.where(obs.t_response >= 0.0, np.exp(-4.0 * np.maximum(obs.t_response, 0.0)), 0.0)
        cmd = np.zeros_like(obs.q)
        cmd[:, [0, 4]] = tau[:, None]
        retract = retraction_power(obs.q, obs.qd, np.zeros(8), P)
        return np.where((tau < 0.25)[:, None], retract, cmd)


class NanFor:
    """Returns NaN references for one episode of the batch (identified by its momentum draw)."""

    mode: ArmMode = "pd"

    def __init__(self, bad_row: int) -> None:
        self.bad_row = bad_row

    def __call__(self, obs: ArmObs) -> np.ndarray:
        ref = np.zeros((obs.q.shape[0], 2, 8))
        if obs.q.shape[0] > self.bad_row:
            ref[self.bad_row, 0, 0] = np.nan
        return ref


def rngs(seeds: list[int]) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in seeds]


def assert_same(a: BatchResult, b: BatchResult) -> None:
    for name in BatchResult.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if name == "warning":
            assert x == y
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)


@pytest.mark.parametrize("controller", [SwingForward(), PowerPulse()], ids=["pd", "power"])
def test_fast_engine_equals_reference_loop(controller: SwingForward | PowerPulse) -> None:
    seeds, moms = [1, 2], [6.7, 9.9]
    fast = simulate_batch(P, controller, moms, rngs(seeds), 1.2)
    slow = simulate_reference(P, controller, moms, rngs(seeds), 1.2)
    assert np.all(np.isfinite(fast.impact_time))
    assert_same(fast, slow)


def test_episode_depends_only_on_its_own_generator() -> None:
    batch = simulate_batch(P, HoldArms(P), [5.6, 6.7, 9.9], rngs([7, 8, 9]), 1.0)
    alone = simulate_batch(P, HoldArms(P), [6.7], rngs([8]), 1.0)
    again = simulate_batch(P, HoldArms(P), [5.6, 6.7, 9.9], rngs([7, 8, 9]), 1.0, nthread=1)
    assert_same(batch, again)
    np.testing.assert_array_equal(batch.pitch[1], alone.pitch[0])
    assert batch.momentum[1] == alone.momentum[0]
    assert not np.array_equal(batch.sway_phase[0], batch.sway_phase[2])


def test_lqr_balances_without_impact_for_the_horizon() -> None:
    r = simulate_batch(P, HoldArms(P), 0.0, rngs([0, 1]), 3.5)
    assert not r.failed.any() and not r.diverged.any()
    assert np.isnan(r.impact_time).all()
    assert np.max(np.abs(r.pitch)) < 0.05
    assert np.max(np.abs(r.wheel_x)) < 0.1
    # the sway persists: the pitch keeps oscillating in the last second
    assert np.ptp(r.pitch[:, -100:], axis=1).min() > 0.005


def test_energy_is_nonnegative_and_arms_at_rest_draw_almost_none() -> None:
    r = simulate_batch(P, HoldArms(P), 0.0, rngs([3]), 2.0)
    assert (r.motor_energy >= 0).all() and r.energy[0] == pytest.approx(r.motor_energy[0].sum())
    assert r.motor_energy[0, 3:].sum() < 0.05 * r.energy[0] + 0.5
    np.testing.assert_allclose(r.power, P.supply_voltage * np.abs(r.current).sum(axis=-1))


def test_failure_detector_latches_after_a_large_impact() -> None:
    r = simulate_batch(P, HoldArms(P), 14.0, rngs([4, 5]), 3.0)
    assert r.failed.all()
    assert (r.fail_time > r.impact_time).all()
    assert (r.energy_after_failure > 0).all()
    after = r.t[None, :] > r.fail_time[:, None] + 0.5
    assert (np.abs(r.pitch[after]) > P.fail_pitch).mean() > 0.9


def test_small_impact_is_detected_and_recovered() -> None:
    r = simulate_batch(P, HoldArms(P), 5.6, rngs([6]), 3.0)
    assert not r.failed[0]
    assert 0.4 < r.impact_time[0] < 0.7
    after = r.t > r.impact_time[0]
    assert np.max(r.pitch[0][after]) > 0.02  # the strike pitches the robot forward, the LQR catches it
    assert np.max(r.pitch_rate[0][after]) > 0.3


def test_non_finite_control_is_flagged_not_raised() -> None:
    r = simulate_batch(P, NanFor(1), [5.6, 5.6, 5.6], rngs([10, 11, 12]), 0.5)
    assert r.diverged.tolist() == [False, True, False]
    assert "non-finite control" in r.warning[1] and r.warning[0] == ""
    assert np.isnan(r.pitch[1, 1:]).all() and np.isnan(r.energy[1])
    clean = simulate_batch(P, HoldArms(P), [5.6, 5.6], rngs([10, 12]), 0.5)
    np.testing.assert_array_equal(r.pitch[[0, 2]], clean.pitch)


def test_physics_blow_up_is_flagged_not_raised() -> None:
    # an explicit catch damping far beyond the control rate's stability limit makes the bob explode
    unstable = dataclasses.replace(P, catch_damping=1e5)
    r = simulate_batch(unstable, HoldArms(P), [5.6, 0.0], rngs([13, 14]), 1.5)
    assert r.diverged.tolist() == [True, False]
    assert "MuJoCo warning" in r.warning[0] and r.warning[1] == ""
    ref = simulate_reference(unstable, HoldArms(P), [5.6, 0.0], rngs([13, 14]), 1.5)
    assert_same(r, ref)
    # one thread runs both episodes on the same MjData: the warning must not stop the second
    assert_same(r, simulate_batch(unstable, HoldArms(P), [5.6, 0.0], rngs([13, 14]), 1.5, nthread=1))


def test_arguments_are_checked() -> None:
    with pytest.raises(ValueError, match="impact_momentum"):
        simulate_batch(P, HoldArms(P), [5.6, 6.7], rngs([1]), 1.0)
    with pytest.raises(ValueError, match="record_hz"):
        simulate_batch(P, HoldArms(P), 5.6, rngs([1]), 1.0, record_hz=33.0)


class FullPowerYaw:
    """Power mode: full supply voltage on both shoulder-yaw motors from t = 0 (no gravity load)."""

    mode: ArmMode = "power"

    def __call__(self, obs: ArmObs) -> np.ndarray:
        cmd = np.zeros_like(obs.q)
        cmd[:, [2, 6]] = 1.0
        return cmd


def test_back_emf_enforces_the_joint_speed_limit() -> None:
    r = simulate_batch(P, FullPowerYaw(), 0.0, rngs([20]), 0.3, record_hz=200.0)
    speed = np.abs(r.arm_qd[0, :, [2, 6]])
    assert speed.max() <= P.joint_speed_limit * 1.001
    assert speed.max() > 0.8 * P.joint_speed_limit
    # current limited by the driver while accelerating
    assert np.abs(r.current[0, :, 3:]).max() <= P.arm_current_limit * (1 + 1e-9)


def test_thread_groups_equal_one_group_and_the_reference() -> None:
    """A controller with ``take`` runs as groups stepped by worker threads; the result must not change."""
    from varisk_cli.sim.policy_controllers import SplineArms

    thetas = np.array([[-0.5, 0.5, 0.15, 0.3], [0.0, 0.0, 0.5, 1.0], [-0.3, -0.3, 0.2, 0.4]])
    ctrl = SplineArms(thetas, P, [0.0, 0.0])
    moms = [6.7, 5.6, 6.7]
    grouped = simulate_batch(P, ctrl, moms, rngs([3, 4, 5]), 1.0, nthread=2)
    single = simulate_batch(P, ctrl, moms, rngs([3, 4, 5]), 1.0, nthread=1)
    assert_same(grouped, single)
    for i, seed in enumerate([3, 4, 5]):  # the reference runs one episode at a time: its own θ
        slow = simulate_reference(P, ctrl.take(np.array([i])), [moms[i]], rngs([seed]), 1.0)
        np.testing.assert_array_equal(grouped.pitch[i], slow.pitch[0])
        np.testing.assert_array_equal(grouped.energy[i], slow.energy[0])


class FailsLate(HoldArms):
    """Holds the arms, then raises at t >= 0.2 s in the group holding episode 1."""

    def __init__(self, params: UbotParams, rows: np.ndarray | None = None) -> None:
        super().__init__(params)
        self.rows = np.arange(3) if rows is None else rows

    def take(self, idx: np.ndarray) -> FailsLate:
        return FailsLate(self.params, self.rows[np.asarray(idx)])

    def __call__(self, obs: ArmObs) -> np.ndarray:
        if 1 in self.rows and obs.t[0] >= 0.2:
            raise RuntimeError("controller broke")
        return super().__call__(obs)


def test_an_error_in_one_thread_group_is_raised_not_hung() -> None:
    with pytest.raises(RuntimeError, match="controller broke"):
        simulate_batch(P, FailsLate(P), 5.6, rngs([1, 2, 3]), 0.5, nthread=2)


def test_reference_runs_each_episodes_own_theta() -> None:
    """Given a multi-θ controller, the reference runs episode i with θ_i (via ``take``), as the batch does."""
    from varisk_cli.sim.policy_controllers import SplineArms

    thetas = np.array([[-0.5, 0.5, 0.15, 0.3], [0.0, 0.0, 0.5, 1.0]])
    ctrl = SplineArms(thetas, P, [0.0, 0.0])
    fast = simulate_batch(P, ctrl, 6.7, rngs([8, 9]), 1.0)
    slow = simulate_reference(P, ctrl, 6.7, rngs([8, 9]), 1.0)
    np.testing.assert_array_equal(fast.arm_q, slow.arm_q)
    assert not np.array_equal(slow.arm_q[0], slow.arm_q[1])


class ThetasWithoutTake:
    """Carries one policy per episode but cannot select them: the reference must refuse it."""

    mode: ArmMode = "pd"
    thetas = np.zeros((2, 4))

    def __call__(self, obs: ArmObs) -> np.ndarray:
        return np.zeros((obs.q.shape[0], 2, 8))


def test_reference_refuses_a_multi_theta_controller_without_take() -> None:
    with pytest.raises(ValueError, match="take"):
        simulate_reference(P, ThetasWithoutTake(), 5.6, rngs([1, 2]), 0.1)


def test_terminal_voltage_is_the_commanded_voltage_and_power_is_v_times_i() -> None:
    """In power mode an unsaturated motor's terminal voltage i·R + K·ω_m equals the voltage the
    controller commanded for that period (13.1 V·e^{−4 t}, PowerPulse), and the eq. 4.43 integrand is
    Σ |v|·|i|."""
    from varisk_cli.sim.model import MOTORS

    r = simulate_batch(P, PowerPulse(), 6.7, rngs([4]), 1.0)
    col = MOTORS.index("l_shoulder_pitch")
    # a sample at t reports the last physics step of the period commanded at t - control_dt
    t_resp = r.t - P.control_dt - (r.impact_time[0] + P.response_delay)
    tau = np.exp(-4.0 * np.maximum(t_resp, 0.0))
    driven = (t_resp >= 0.0) & (tau >= 0.25) & (np.abs(r.current[0, :, col]) < 0.99 * P.arm_current_limit)
    assert driven.sum() >= 10
    np.testing.assert_allclose(r.voltage[0, driven, col], P.supply_voltage * tau[driven], rtol=1e-6)
    np.testing.assert_allclose(r.terminal_power, np.sum(np.abs(r.voltage) * np.abs(r.current), axis=-1),
                               rtol=1e-12)


def test_momentum_varies_little_from_trial_to_trial() -> None:
    """Default momentum draw: normal with s.d. `momentum_sd` (0.1 Ns), no uniform spread."""
    draws = np.array([6.7 + P.momentum_sd * g.standard_normal() + g.uniform(-P.momentum_spread, P.momentum_spread)
                      for g in rngs(list(range(400)))])
    r = simulate_batch(P, HoldArms(P), 6.7, rngs(list(range(400))), 0.005)
    np.testing.assert_allclose(r.momentum, draws)
    assert abs(np.std(r.momentum) - 0.1) < 0.015 and P.momentum_spread == 0.0
