"""The uBot-5 impact tasks (thesis 3.3 and 4.4.3): feasibility before simulation, batch == single,
determinism, finite terms, eq. 3.10's g from the weights, divergence, fixed arms, bad input.

Episodes are kept short (the bob strikes at ~0.57 s; a 0.3-0.5 s window after it) so the file runs
in a few seconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from varisk_cli.config import ConfigError, load_config
from varisk_cli.errors import InfeasibleTheta, UserError
from varisk_cli.policies.exponential import ExponentialPower
from varisk_cli.policies.spline import CubicSpline
from varisk_cli.sim.arms import ArmObs
from varisk_cli.sim.model import ArmMode
from varisk_cli.tasks import _ubot
from varisk_cli.tasks.base import Rollout, total_cost
from varisk_cli.tasks.ubot_impact import ImpactParams, UbotImpact
from varisk_cli.tasks.ubot_variable_risk import UbotVariableRisk, VariableRiskParams

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SHORT: dict[str, Any] = {"horizon": 0.4, "pre_impact": 0.6}
SPLINES = np.array([[-0.5, 0.4, 0.25, 0.6], [0.6, -0.3, 0.3, 0.7], [0.0, 0.0, 0.5, 1.0]])
POWERS = np.array([[12.0, 3.0, 6.0], [4.0, 4.0, 15.0], [15.0, 1.0, 2.0]])


def impact(**params: Any) -> UbotImpact:
    return UbotImpact(ImpactParams(**{**SHORT, **params}), CubicSpline(CubicSpline.default_bounds))


def variable_risk(**params: Any) -> UbotVariableRisk:
    return UbotVariableRisk(VariableRiskParams(**{**SHORT, **params}), ExponentialPower(ExponentialPower.default_bounds))


def rngs(*seeds: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in seeds]


def assert_same(a: Rollout, b: Rollout) -> None:
    assert a.terms == b.terms
    assert (a.failed, a.diverged, a.error) == (b.failed, b.diverged, b.error)
    np.testing.assert_equal(a.info, b.info)
    assert a.series.keys() == b.series.keys()
    for k in a.series:
        np.testing.assert_array_equal(a.series[k], b.series[k], err_msg=k)


@pytest.mark.parametrize("make, thetas", [(impact, SPLINES), (variable_risk, POWERS)], ids=["impact", "variable_risk"])
def test_batch_equals_single_and_is_deterministic(make: Any, thetas: np.ndarray) -> None:
    task = make(momentum=6.7)
    batch = task.rollout_batch(thetas, rngs(3, 4, 5))
    for theta, seed, b in zip(thetas, (3, 4, 5), batch, strict=True):
        assert_same(task.rollout(theta, np.random.default_rng(seed)), b)
    assert_same(task.rollout_batch(thetas[:1], rngs(3))[0], batch[0])
    for r in batch:
        assert set(r.terms) == set(task.cost_terms)
        assert all(np.isfinite(v) and v >= 0 for v in r.terms.values())
        assert np.isfinite(total_cost(r.terms, task.default_weights))
        assert np.isfinite(r.info["impact_time"]) and 0.5 < r.info["impact_time"] < 0.65
        assert r.series["in_window"].sum() == round(SHORT["horizon"] * 100)
        assert r.series["arm_q"].shape == (len(r.series["t"]), 8)
        assert r.series["current"].shape == (len(r.series["t"]), 11)


def test_arms_follow_the_spline_after_the_detected_impact() -> None:
    task = impact(horizon=0.5)
    theta = np.array([-0.8, 0.5, 0.35, 0.7])
    r = task.rollout(theta, np.random.default_rng(0))
    t, q = r.series["t"], r.series["arm_q"]
    start = r.info["impact_time"] + task.sim_params.response_delay
    before = t < start - 1e-9
    assert np.abs(q[before][:, [0, 3, 4, 7]]).max() < 0.05
    at_wp = np.argmin(np.abs(t - (start + theta[2])))
    np.testing.assert_allclose(q[at_wp, [0, 4]], theta[0], atol=0.15)
    np.testing.assert_allclose(q[at_wp, [3, 7]], theta[1], atol=0.15)


@pytest.mark.parametrize("make, good, bad", [
    (impact, SPLINES[0], [1.6, 0.0, 0.5, 1.0]),  # eq. 3.6 bound
    (impact, SPLINES[0], [1.5, 0.0, 0.2, 1.0]),  # eq. 3.8: waypoint too soon for the speed limit
    (impact, SPLINES[0], [1.0, 0.0, 0.6, 0.7]),  # eq. 3.9: return too fast
    (variable_risk, POWERS[0], [3.0, 5.0, 5.0]),  # λ_left >= λ_right
    (variable_risk, POWERS[0], [16.0, 5.0, 5.0]),  # λ in [1, 15]
], ids=["bound", "eq3.8", "eq3.9", "ordering", "lambda-range"])
def test_infeasible_theta_raises_before_simulating(make: Any, good: np.ndarray, bad: list[float],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    task = make()

    def no_sim(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("simulated an infeasible θ")

    monkeypatch.setattr(_ubot, "simulate_batch", no_sim)
    with pytest.raises(InfeasibleTheta):
        task.rollout(np.array(bad), np.random.default_rng(0))
    with pytest.raises(InfeasibleTheta):
        task.rollout_batch(np.array([good, bad]), rngs(0, 1))


def test_weights_reproduce_g_of_eq_3_10_after_a_failure() -> None:
    # a hair-trigger failure detector makes the impact "fail" early in the short window
    task = impact(momentum=6.7, horizon=0.5, sim={"fail_pitch": 0.05})
    r = task.rollout(SPLINES[2], np.random.default_rng(1))
    assert r.failed and r.info["window_start"] < r.info["fail_time"] < r.info["window_start"] + 0.5
    s, dt = r.series, 0.01
    w = s["in_window"].astype(bool)
    g = np.where(s["failure"].astype(bool), 0.005, 0.001)
    # the wheel term is in cm (WHEEL_UNIT = 1e4 per m²), the energy in J
    direct = np.sum((1e4 * (s["wheel_x"] ** 2 + s["wheel_v"] ** 2) + g * s["power"])[w]) * dt
    assert total_cost(r.terms, task.default_weights) == pytest.approx(direct, rel=1e-12)
    assert 0 < r.terms["energy_failed"] < r.terms["energy"]

    vr = variable_risk(horizon=0.5, sim={"fail_pitch": 0.05})
    rv = vr.rollout(POWERS[0], np.random.default_rng(1))
    assert rv.failed and rv.terms["failure"] == 1.0
    assert total_cost(rv.terms, vr.default_weights) == pytest.approx(5.0 + 0.1 * rv.terms["energy"])
    # eq. 4.43 integrates each motor's own V(t)·|I(t)|, not the 13.1 V supply times the current
    wv = rv.series["in_window"].astype(bool)
    assert rv.terms["energy"] == pytest.approx(np.sum(rv.series["terminal_power"][wv]) * dt, rel=1e-12)
    assert rv.terms["energy"] != pytest.approx(np.sum(rv.series["power"][wv]) * dt, rel=1e-3)


def test_no_failure_without_the_detector_firing() -> None:
    r = impact(momentum=5.6).rollout(SPLINES[2], np.random.default_rng(0))
    assert not r.failed and r.terms["energy_failed"] == 0.0 and not r.series["failure"].any()
    assert np.isnan(r.info["fail_time"])


class NanArms:
    """Returns NaN references from the response on: the engine must flag, not raise."""

    mode: ArmMode = "pd"

    def __call__(self, obs: ArmObs) -> np.ndarray:
        ref = np.zeros((obs.q.shape[0], 2, 8))
        ref[obs.t_response >= 0.0, 0, 0] = np.nan
        return ref


def test_divergence_is_flagged_with_a_finite_penalty(monkeypatch: pytest.MonkeyPatch) -> None:
    task = impact()
    monkeypatch.setattr(task, "controller", lambda thetas: NanArms())
    bad, ok = task.rollout_batch(SPLINES[:2], rngs(0, 1))[0], impact().rollout(SPLINES[1], np.random.default_rng(1))
    assert bad.diverged and bad.error and bad.terms["diverged"] == 1.0
    cost = total_cost(bad.terms, task.default_weights)
    assert np.isfinite(cost) and cost >= task.default_weights["diverged"]
    assert ok.terms["diverged"] == 0.0 and not ok.diverged and ok.error == ""


def test_fixed_arms_equal_a_spline_that_stays_at_the_nominal_pose() -> None:
    held = impact(momentum=6.7, fixed_arms=True).rollout(SPLINES[0], np.random.default_rng(2))
    still = impact(momentum=6.7).rollout(SPLINES[2], np.random.default_rng(2))
    assert_same(held, still)


def test_sim_overrides_are_validated_and_recorded() -> None:
    task = impact(sim={"fail_pitch": 0.3, "arm_initial": [0.0] * 8}, momentum_spread=0.0)
    assert task.sim_params.fail_pitch == 0.3 and task.sim_params.momentum_spread == 0.0
    prov = task.provenance()
    assert len(prov["mjcf_sha256"]) == 64 and '"fail_pitch": 0.3' in prov["ubot_params"]
    assert impact().provenance()["mjcf_sha256"] != variable_risk().provenance()["mjcf_sha256"]
    with pytest.raises(ValueError, match="unknown UbotParams"):
        ImpactParams(sim={"no_such_field": 1.0})
    with pytest.raises(ValueError, match="fail_pitch"):
        ImpactParams(sim={"fail_pitch": -1.0})


def test_bad_task_settings_are_user_errors() -> None:
    with pytest.raises(UserError, match="nominal_shoulder"):
        UbotImpact(ImpactParams(), CubicSpline(CubicSpline.default_bounds, nominal_shoulder=0.3))
    with pytest.raises(UserError, match="record_hz"):
        impact(record_hz=300.0)
    with pytest.raises(UserError, match="power_direction"):
        variable_risk(power_direction=(1.0,) * 7)
    with pytest.raises(UserError, match="momentum"):
        impact(momentum=-1.0)
    with pytest.raises(UserError, match="horizon"):
        impact(horizon=0.0)
    with pytest.raises(UserError, match=r"policy\.kind"):
        UbotImpact(ImpactParams(), ExponentialPower(ExponentialPower.default_bounds))


@pytest.mark.parametrize("name", ["ubot_impact_low", "ubot_impact_high", "ubot_variable_risk"])
def test_configs_resolve(name: str) -> None:
    cfg = load_config(CONFIGS / f"{name}.yaml")
    assert cfg.task.name in ("ubot_impact", "ubot_variable_risk")


@pytest.mark.parametrize("task, config", [("ubot_impact", "ubot_impact_low"), ("ubot_variable_risk", "ubot_variable_risk"),
                                          ("ubot_brace", "ubot_brace"), ("ubot_switch", "ubot_switch")])
def test_a_tasks_own_impact_is_its_studys(task: str, config: str) -> None:
    """A config that leaves out `momentum` runs the study's impact (issue 24: 4.4.3 at 9.1 Ns, the
    lower bound of the thesis' 9.9 ± 0.8; `ubot_impact`'s own is the low impact, 5.6 Ns, and
    `ubot_impact_high.yaml` sets its 7.7 Ns)."""
    from varisk_cli.tasks.registry import get_task_class

    default = get_task_class(task).param_fields()["momentum"].default
    assert default == load_config(CONFIGS / f"{config}.yaml").to_dict()["task"]["params"]["momentum"]


def test_config_rejects_unknown_sim_field(tmp_path: Path) -> None:
    text = (CONFIGS / "ubot_impact_low.yaml").read_text()
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="no_such_field"):
        load_config(path, ["task.params.sim={no_such_field: 1}"])



def test_spline_angles_are_offsets_from_the_arm_pose() -> None:
    """With the arms held forward the spline's waypoint is an offset from that pose (thesis: θ_low
    and θ_high lie on the speed boundary with Δα = α), and a spline that stays put is fixed arms."""
    forward = [0.6, 0.0, 0.0, 0.4, 0.6, 0.0, 0.0, 0.4]
    task = impact(momentum=6.7, sim={"arm_initial": forward})
    ref: Any = task.controller(SPLINES[:1])  # its private per-joint trajectory
    theta = SPLINES[0]
    pos, _ = ref._pitch(np.array([0]), float(theta[2]))[0]  # at t_wp: the waypoint
    np.testing.assert_allclose(pos, np.array([0.6, 0.4]) + theta[:2])
    held = impact(momentum=6.7, fixed_arms=True, sim={"arm_initial": forward}).rollout(SPLINES[2], np.random.default_rng(3))
    still = task.rollout(SPLINES[2], np.random.default_rng(3))
    assert_same(held, still)
    with pytest.raises(UserError, match="arm_initial"):
        impact(sim={"arm_initial": [0.6, 0.0, 0.0, 0.4, 0.5, 0.0, 0.0, 0.4]})
