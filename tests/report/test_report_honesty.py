"""What the report must not get wrong (issue 14.4): the learning curve is the model's estimate at
its incumbent, not the luckiest rollout; criteria at the run's κ; extrapolated picks flagged; GP
and VHGP sd labelled for what they are; a table of contents; a joint table in comparisons."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from report_runs import make_run

from varisk_cli import criteria
from varisk_cli.models import model_from_state
from varisk_cli.report import data, model_data
from varisk_cli.report.build import build_report
from varisk_cli.store.run import RunStore


@pytest.fixture(scope="module")
def bo_1d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("bo")
    return make_run(folder, algorithm={"name": "bo", "model": {"kind": "gp", "restarts": 1},
                                       "phases": [{"criterion": "random", "trials": 6}, {"criterion": "ei", "trials": 3}]},
                    evaluation={"kappas": [-1.5, 1.5], "repeats": 3})


def test_incumbent_curve_is_the_snapshots_predicted_minimum(bo_1d: Path) -> None:
    store = RunStore.open(bo_1d)
    inc = model_data.incumbent_curve(store)
    assert inc is not None and inc["trial"].tolist() == store.model_trials()
    for k, mean, sd in zip(inc["trial"], inc["mean"], inc["latent_sd"], strict=True):
        state = store.model_snapshot(int(k))
        m = model_from_state(state).moments(np.asarray(state["X"], dtype=float).reshape(-1, 1))
        i = int(np.argmin(m.mean))
        assert mean == pytest.approx(float(m.mean[i])) and sd == pytest.approx(float(np.sqrt(m.c2[i])))
        assert i == criteria.incumbent(m, 0.0)[0]


def test_running_median_ignores_failures_and_one_lucky_draw() -> None:
    cost = np.array([1.0, 1.0, -50.0, 1.0, np.nan, 1.0])
    assert data.running_median(cost, 5).tolist()[3:] == [1.0, 1.0, 1.0]
    big = np.random.default_rng(0).normal(size=5000)
    exact = data.running_median(big, 50, points=10_000)
    approx = data.running_median(big, 50, points=1000)
    assert np.nanmax(np.abs(exact - approx)) < 0.5 and np.isfinite(approx).all()


def test_report_sections(bo_1d: Path, tmp_path: Path) -> None:
    rep = build_report([RunStore.open(bo_1d)], tmp_path)
    s = rep["runs"][0]
    assert s["model"]["criterion_kappas"] == [-1.5, 1.5] and "CB κ=1.5" in s["model"]["criterion_optima"]
    assert s["incumbent"]["trial"] == RunStore.open(bo_1d).model_trials()
    html = Path(rep["html"]).read_text()
    assert "plain GP: one constant noise" in html and "eq. 4.10: latent + modelled" not in html
    headings = re.findall(r"<h2 id='(s\d+)'>", html)
    assert headings and all(f"href='#{h}'" in html for h in headings)
    assert "not the luckiest draw" in html


def test_extrapolation_flags_far_and_prior_dominated_picks(bo_1d: Path) -> None:
    rm, _ = model_data.run_model(RunStore.open(bo_1d))
    assert rm is not None
    near = {"theta": {"x": float(rm.theta[0, 0])}, "kappa": 0.0}
    far = {"theta": {"x": 50.0}, "kappa": -2.0}  # outside the box: nothing the model saw is near
    f_near, f_far = model_data.extrapolation(rm, [near, far])
    # at a trial c*² is below the noise variance, so the mean's uncertainty is less than half of V_q
    assert f_near["distance"] == pytest.approx(0.0, abs=1e-9) and f_near["latent_share"] < 0.5 and not f_near["flag"]
    assert f_far["flag"] and f_far["distance"] > 1 and f_far["prior_share"] == pytest.approx(1.0, abs=1e-6)
    assert "length-scales" in f_far["why"] and f_far["latent_share"] > f_near["latent_share"]


def test_comparison_has_a_joint_selection_evaluation_table(bo_1d: Path, tmp_path: Path) -> None:
    other = make_run(tmp_path, name="u", seed=2, algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 6}]},
                     evaluation={"kappas": [-1.5, 1.5], "repeats": 2})
    rep = build_report([RunStore.open(bo_1d), RunStore.open(other)], tmp_path / "rep")
    html = Path(rep["html"]).read_text()
    assert "selections and evaluations, all runs" in html
    table = html.split("selections and evaluations, all runs")[1].split("</table>")[0]
    assert table.count("<tr>") == 1 + 4  # header + 2 runs × 2 κ


def test_axis_labels_carry_the_policys_units() -> None:
    from varisk_cli.factory import make_policy

    bb = make_policy({"kind": "bang_bang", "bounds": {"t1": [0.0, 1.5], "t2": [0.0, 1.5]}, "settings": {}})
    assert [bb.label(n) for n in bb.names] == ["t1 (s)", "t2 (s)"]
    sc = make_policy({"kind": "scalar", "bounds": {"x": [0.0, 1.0]}, "settings": {}})
    assert sc.label("x") == "x"


def test_a_pick_where_only_the_models_ignorance_is_large_is_flagged() -> None:
    """Trials only in x < 0.3 of a smooth, low-noise cost; at x = 1 the predicted variance is the
    latent c*² (the model does not know the mean there), at a trial it is the noise."""
    from varisk_cli.factory import make_policy
    from varisk_cli.modelling import fit_model
    from varisk_cli.scaling import UnitBox

    policy = make_policy({"kind": "scalar", "bounds": {"x": [0.0, 1.0]}, "settings": {}})
    box = UnitBox(policy.lower, policy.upper)
    rng = np.random.default_rng(1)
    theta = rng.uniform(0.0, 0.3, size=(15, 1))
    cost = np.sin(6 * theta[:, 0]) + 0.01 * rng.standard_normal(15)
    model = fit_model(box.to_unit(theta), cost, {"kind": "gp", "restarts": 2}, rng=rng)
    rm = model_data.RunModel(model, "gp", "refit", None, 15, ["x"], policy, box, theta, cost, np.zeros(15, bool),
                             np.ones(15, bool), box.to_unit(theta))
    at_trial, corner = model_data.extrapolation(rm, [{"theta": {"x": float(theta[0, 0])}}, {"theta": {"x": 1.0}}])
    assert not at_trial["flag"] and at_trial["latent_share"] < 0.5
    assert corner["flag"] and corner["latent_share"] > model_data.LATENT_SHARE
    assert "uncertainty about the mean" in corner["why"]


def test_filmstrip_frames_show_the_impact() -> None:
    from varisk_cli.report.filmstrip import frame_times
    from varisk_cli.tasks.base import Rollout

    r = Rollout(terms={}, info={"window_start": 2.0})
    t = frame_times(r, 8, 1.5) - 2.0
    assert t[0] == pytest.approx(-0.1) and t[-1] == pytest.approx(1.5) and np.all(np.diff(t) > 0)
    assert np.sum(np.abs(t) <= 0.12 + 1e-12) >= 3 and np.min(np.abs(t)) < 0.05  # one frame at the contact
    assert frame_times(r, 3, 0.4)[0] - 2.0 == pytest.approx(-0.1) and len(frame_times(r, 3, 0.4)) == 3


def test_a_well_tried_quiet_minimum_is_not_flagged(tmp_path: Path) -> None:
    """The quickstart's risk-averse pick sits at its quiet minimum with trials around it: most of
    its small predicted variance is the latent c*² (the cost noise there is small), but the data
    have pinned the mean down — not an extrapolation. The box's untried end is."""
    from typer.testing import CliRunner

    from varisk_cli.api import open_run
    from varisk_cli.cli.app import app

    from helpers import REPO

    out = tmp_path / "qs"
    res = CliRunner().invoke(app, ["run", str(REPO / "configs/quickstart.yaml"), "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    sel = open_run(out).reselect([1.5])
    theta = sel["rows"][0]["theta"]["x"]
    rm, _ = model_data.run_model(RunStore.open(out))
    assert rm is not None
    quiet, end = model_data.extrapolation(rm, [{"theta": {"x": theta}}, {"theta": {"x": 1.0}}])
    assert quiet["latent_share"] > model_data.LATENT_SHARE  # the old rule (latent share alone) flagged it
    assert quiet["prior_share"] < model_data.PRIOR_SHARE and quiet["distance"] < 1 and not quiet["flag"]
    assert open_run(out).selections()[-1]["extrapolates"] == ""
    assert end["prior_share"] > model_data.PRIOR_SHARE
