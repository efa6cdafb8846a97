"""The noisy pendulum of thesis 4.4.2: physics, integrator convergence, batching, the risk phenomenon."""

import math
from dataclasses import fields, replace
from typing import Any

import numpy as np
import pytest

from varisk_cli.errors import UserError
from varisk_cli.policies.bang_bang import BangBang
from varisk_cli.policies.scalar import Scalar
from varisk_cli.tasks.base import total_cost
from varisk_cli.tasks.noisy_pendulum import (
    NoisyPendulum,
    PendulumParams,
    angle_from_upright,
    count_swings,
    simulate,
)
from varisk_cli.tasks.registry import get_task_class

RISK_SEEKING = np.array([1.03, 1.5])  # thesis 4.4.2, κ = -2
RISK_AVERSE = np.array([0.63, 1.14])  # thesis 4.4.2, κ = +2


def make_task(**params: Any) -> NoisyPendulum:
    return NoisyPendulum(PendulumParams(**params), BangBang(BangBang.default_bounds))


def reference_episode(theta: np.ndarray, tau: float, p: PendulumParams) -> tuple[float, float, bool]:
    """Slow scalar reference of `simulate`: the same scheme written out step by step with math.

    Returns (∫α dt, t_end, reached).
    """
    t1, t2 = float(theta[0]), float(theta[1])
    h = p.dt
    n = round(p.horizon / h)

    def impulse(t: float) -> float:
        return tau * (t - 2.0 * min(max(t - t1, 0.0), t2))

    def alpha_of(phi: float) -> float:
        return abs(math.fmod(phi, 2 * math.pi) % (2 * math.pi) - math.pi)

    kick = 0.5 * h * p.gravity / p.length
    phi, omega = 0.0, 0.0
    g = -kick * math.sin(phi)
    alpha = alpha_of(phi)
    area = 0.0
    for k in range(n):
        u = (impulse((k + 1) * h) - impulse(k * h)) / (2.0 * p.mass * p.length**2)  # ½h · mean torque / (m l²)
        omega = omega + u + g
        phi = phi + h * omega
        g = -kick * math.sin(phi)
        omega = omega + u + g
        alpha_new = alpha_of(phi)
        if alpha_new < p.goal_tol:
            frac = (alpha - p.goal_tol) / (alpha - alpha_new)
            return area + 0.5 * frac * h * (alpha + p.goal_tol), (k + frac) * h, True
        area += 0.5 * h * (alpha + alpha_new)
        alpha = alpha_new
    return area, p.horizon, False


def test_registered_with_thesis_defaults() -> None:
    cls = get_task_class("noisy_pendulum")
    assert cls is NoisyPendulum
    assert cls.policy_kinds == ("bang_bang",)
    assert cls.default_bounds == {"t1": (0.0, 1.5), "t2": (0.0, 1.5)}
    assert cls.default_weights == {"angle": 0.01, "effort": 0.0001}
    assert set(cls.cost_terms) == {"angle", "effort"}
    p = PendulumParams()
    assert (p.tau_mean, p.tau_sd, p.length, p.mass, p.gravity, p.horizon, p.goal_tol) == (
        4.0, 0.3, 1.0, 1.0, 9.81, 3.5, 0.1)
    assert all(f.metadata.get("doc") for f in fields(PendulumParams))


def test_angle_from_upright() -> None:
    phi = np.array([0.0, np.pi, -np.pi, np.pi / 2, -np.pi / 2, 3 * np.pi, 2 * np.pi + 0.3])
    np.testing.assert_allclose(angle_from_upright(phi), [np.pi, 0, 0, np.pi / 2, np.pi / 2, 0, np.pi - 0.3],
                               atol=1e-12)


def test_free_swing_conserves_energy_and_has_the_small_angle_period() -> None:
    p = PendulumParams(tau_mean=0.0, tau_sd=0.0)
    traj = simulate(np.array([[0.5, 0.5]]), np.zeros(1), p, phi0=1.0)
    energy = 0.5 * traj.omega[:, 0] ** 2 - 9.81 * np.cos(traj.phi[:, 0])  # per unit m l²
    assert np.ptp(energy) < 2e-5 * abs(energy[0])
    small = simulate(np.array([[0.5, 0.5]]), np.zeros(1), replace(p, horizon=10.0), phi0=0.01)
    phi = small.phi[:, 0]
    k = np.flatnonzero((phi[1:] < 0) & (phi[:-1] >= 0))  # downward zero crossings, one per period
    crossings = small.t[k] + 0.01 * phi[k] / (phi[k] - phi[k + 1])
    assert len(crossings) >= 4
    assert np.mean(np.diff(crossings)) == pytest.approx(2 * np.pi * math.sqrt(1.0 / 9.81), rel=2e-3)


def test_starting_at_rest_without_torque_stays_down() -> None:
    traj = simulate(np.array([[0.5, 0.5]]), np.zeros(1), PendulumParams())
    np.testing.assert_array_equal(traj.phi, 0.0)
    assert traj.angle[0] == pytest.approx(np.pi * 3.5)
    assert not traj.reached[0]


@pytest.mark.parametrize(("theta", "tau"), [(RISK_SEEKING, 3.7), (RISK_AVERSE, 4.0)])
def test_verlet_converges_at_second_order(theta: np.ndarray, tau: float) -> None:
    p = PendulumParams()
    ref = simulate(theta[None], np.array([tau]), replace(p, dt=1.25e-4))
    err = {}
    for dt in (2e-3, 1e-3):
        traj = simulate(theta[None], np.array([tau]), replace(p, dt=dt))
        err[dt] = (abs(traj.angle[0] - ref.angle[0]), abs(traj.t_end[0] - ref.t_end[0]),
                   abs(traj.omega[traj.n_samples[0] - 1, 0] - ref.omega[ref.n_samples[0] - 1, 0]))
    assert max(err[1e-3]) < 2e-5
    assert err[1e-3][2] < err[2e-3][2] / 3  # error ~ dt²


@pytest.mark.parametrize("theta", [RISK_SEEKING, RISK_AVERSE, np.array([0.0, 0.0]), np.array([1.5, 0.2])])
def test_fast_path_matches_the_scalar_reference(theta: np.ndarray) -> None:
    p = PendulumParams()
    for tau in (3.6, 4.0, 4.5):
        traj = simulate(theta[None], np.array([tau]), p, record=False)
        area, t_end, reached = reference_episode(theta, tau, p)
        assert traj.angle[0] == pytest.approx(area, rel=1e-9, abs=1e-12)
        assert traj.t_end[0] == pytest.approx(t_end, rel=1e-9)
        assert bool(traj.reached[0]) == reached


def test_batch_equals_one_by_one_and_is_deterministic() -> None:
    task = make_task()
    thetas = np.vstack([RISK_SEEKING, RISK_AVERSE, np.random.default_rng(0).uniform(0, 1.5, (6, 2))])
    seeds = np.random.SeedSequence(7).spawn(len(thetas))
    batch = task.rollout_batch(thetas, [np.random.default_rng(s) for s in seeds])
    again = task.rollout_batch(thetas, [np.random.default_rng(s) for s in seeds])
    for b, (th, s) in enumerate(zip(thetas, seeds, strict=True)):
        single = task.rollout(th, np.random.default_rng(s))
        for other in (single, again[b]):
            assert other.terms == batch[b].terms
            assert other.info.keys() == batch[b].info.keys()
            np.testing.assert_array_equal(list(other.info.values()), list(batch[b].info.values()))
            assert other.series.keys() == batch[b].series.keys()
            for key in batch[b].series:
                np.testing.assert_array_equal(other.series[key], batch[b].series[key])


def test_rollout_contents() -> None:
    task = make_task()
    for theta in (RISK_SEEKING, RISK_AVERSE, np.array([0.0, 0.0])):
        for seed in range(5):
            r = task.rollout(theta, np.random.default_rng(seed))
            assert set(r.terms) == set(task.cost_terms)
            assert all(np.isfinite(v) and v >= 0 for v in r.terms.values())
            assert not r.failed and not r.diverged
            assert set(r.series) == {"t", "angle", "theta", "velocity", "torque"}
            n = len(r.series["t"])
            assert all(len(v) == n for v in r.series.values())
            np.testing.assert_allclose(np.diff(r.series["t"]), 0.01)
            assert np.all((r.series["angle"] >= 0) & (r.series["angle"] <= np.pi))
            assert np.all(np.abs(r.series["torque"]) == r.info["tau_max"])
            end = r.info["t_goal"] if r.info["reached"] else 3.5
            assert r.series["t"][-1] <= end < r.series["t"][-1] + 0.01 + 1e-9
            assert r.terms["effort"] == pytest.approx(r.info["tau_max"] ** 2 * end)
            # the recorded α integrates to the exact term (100 Hz trapezoid)
            assert np.trapezoid(r.series["angle"], r.series["t"]) == pytest.approx(r.terms["angle"], abs=0.02)
            assert r.info["reached"] == 0.0 or r.series["angle"][-1] < 0.2


def test_tau_is_drawn_from_the_rng() -> None:
    task = make_task()
    taus = [task.rollout(RISK_AVERSE, np.random.default_rng(s)).info["tau_max"] for s in range(3)]
    assert taus == [np.random.default_rng(s).normal(4.0, 0.3) for s in range(3)]


def test_two_swings_with_a_strong_actuator_only() -> None:
    strong = make_task(tau_mean=4.6, tau_sd=0.0).rollout(RISK_SEEKING, np.random.default_rng(0))
    weak = make_task(tau_mean=3.6, tau_sd=0.0).rollout(RISK_SEEKING, np.random.default_rng(0))
    assert strong.info["reached"] == 1.0 and strong.info["swings"] == 2.0
    assert weak.info["reached"] == 0.0
    for tau in (3.6, 4.0, 4.6):
        safe = make_task(tau_mean=tau, tau_sd=0.0).rollout(RISK_AVERSE, np.random.default_rng(0))
        assert safe.info["reached"] == 1.0 and safe.info["swings"] == 3.0


def test_aggressive_policy_has_the_larger_cost_spread() -> None:
    task = make_task()
    stats = {}
    for name, theta in (("seeking", RISK_SEEKING), ("averse", RISK_AVERSE)):
        seeds = np.random.SeedSequence(11).spawn(200)
        rollouts = task.rollout_batch(np.tile(theta, (200, 1)), [np.random.default_rng(s) for s in seeds])
        cost = np.array([total_cost(r.terms, task.default_weights) for r in rollouts])
        stats[name] = (cost.mean(), cost.std(ddof=1))
    assert stats["seeking"][1] > 3 * stats["averse"][1]
    # κ = -2 prefers the gamble, κ = +2 the safe three-swing policy (thesis 4.4.2)
    assert stats["seeking"][0] - 2 * stats["seeking"][1] < stats["averse"][0] - 2 * stats["averse"][1]
    assert stats["seeking"][0] + 2 * stats["seeking"][1] > stats["averse"][0] + 2 * stats["averse"][1]


def test_truth_agrees_with_monte_carlo() -> None:
    task = make_task(truth_nodes=50)
    truth = task.truth(np.vstack([RISK_SEEKING, RISK_AVERSE]))
    assert truth is not None
    mean, sd = truth
    assert mean.shape == sd.shape == (2,)
    taus = np.random.default_rng(5).normal(4.0, 0.3, 400)
    for i, theta in enumerate((RISK_SEEKING, RISK_AVERSE)):
        traj = simulate(np.tile(theta, (400, 1)), taus, task.params, record=False)
        cost = 0.01 * traj.angle + 1e-4 * taus**2 * traj.t_end
        assert mean[i] == pytest.approx(cost.mean(), abs=3 * cost.std() / 20 + 1e-4)
        assert sd[i] == pytest.approx(cost.std(), rel=0.25)


def test_count_swings() -> None:
    assert count_swings(np.array([0.0, 1.0, 2.0, -1.0, -2.0, 0.5])) == 3
    assert count_swings(np.zeros(4)) == 0


def test_bad_parameters_and_policies_are_user_errors() -> None:
    with pytest.raises(UserError, match="dt"):
        make_task(dt=3e-3)
    with pytest.raises(UserError, match="goal_tol"):
        make_task(goal_tol=0.0)
    with pytest.raises(UserError, match=r"policy\.kind"):
        NoisyPendulum(PendulumParams(), Scalar({"t1": (0, 1), "t2": (0, 1)}))
