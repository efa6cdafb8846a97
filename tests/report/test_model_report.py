"""Report sections of the cost model, criteria, length-scales, κ sweeps and evaluations, from tiny runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from report_runs import make_run, python_task, random_phase
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.errors import UserError
from varisk_cli.report import model_data, model_plots
from varisk_cli.report.build import build_report
from varisk_cli.report.extras import selection_rows
from varisk_cli.store.run import RunStore

PNG = b"\x89PNG\r\n\x1a\n"


def _is_png(path: str | Path) -> bool:
    return Path(path).read_bytes()[:8] == PNG


@pytest.fixture(scope="module")
def vbo_1d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """VBO on the Fig. 4.3 task with snapshots, a 3-κ selection and its evaluation (the runner's)."""
    folder = tmp_path_factory.mktemp("vbo")
    return make_run(folder, algorithm={"name": "vbo", "model": {"kind": "vhgp", "restarts": 1}, "starts": 4,
                                       "phases": [{"criterion": "random", "trials": 6},
                                                  {"criterion": "ei", "trials": 2, "xi": 0.5}]},
                    evaluation={"kappas": [-1.0, 0.0, 1.0], "repeats": 3})


@pytest.fixture(scope="module")
def report_1d(vbo_1d: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    return build_report([RunStore.open(vbo_1d)], tmp_path_factory.mktemp("rep1"))


def test_1d_model_sections_and_figures(report_1d: dict) -> None:
    s = report_1d["runs"][0]
    files = s["figure_files"]
    assert set(files) == {"model", "criteria", "kappa_sweep_0", "evaluation_0"}
    assert all(_is_png(p) for p in files.values()) and set(files.values()) <= set(s["figures"])
    assert s["model"]["source"] == "snapshot" and s["model"]["kind"] == "vhgp"
    # drawn at the run's own κ (evaluation.kappas = -1, 0, 1), not the thesis' ±2
    assert s["model"]["criterion_kappas"] == [-1.0, 1.0]
    assert set(s["model"]["criterion_optima"]) == {"EI", "ERI κ=-1", "ERI κ=1", "CB κ=-1", "CB κ=0", "CB κ=1"}
    assert all(0.0 <= x <= 1.0 for x in s["model"]["criterion_optima"].values())
    assert s["model"]["sensitivity"]["f"] == {"x": 1.0}
    html = Path(report_1d["html"]).read_text()
    for heading in ("cost model", "length-scales (relative sensitivity)", "selected policy against κ", "evaluations",
                    "Welch t", "p (variances)"):
        assert heading in html
    assert html.count("data:image/png;base64") == 1 + len(files)  # learning curve + these


def test_evaluation_summary_pairs_sample_and_predicted_statistics(vbo_1d: Path, report_1d: dict) -> None:
    store = RunStore.open(vbo_1d)
    ev = store.evaluation(0)
    sel = store.selection(0)
    (stats,) = report_1d["runs"][0]["evaluation_stats"]
    assert stats["selection"] == 0 and len(stats["tests"]) == 3
    for i, p in enumerate(stats["policies"]):
        assert p["n"] == 3 and p["mean"] == pytest.approx(float(np.mean(ev["costs"][i])))
        assert p["pred_mean"] == pytest.approx(float(sel["pred_mean"][i]))
        assert p["pred_sd"] == pytest.approx(float(sel["pred_sd"][i]))


def test_snapshot_model_is_the_stored_one_and_marks_its_data(vbo_1d: Path) -> None:
    store = RunStore.open(vbo_1d)
    rm, note = model_data.run_model(store)
    assert rm is not None and note == ""
    k, state = store.latest_snapshot() or (None, {})
    assert rm.snapshot_trial == k and rm.n_fit == len(state["y"]) == int(rm.in_model.sum())
    np.testing.assert_allclose(rm.model.moments(rm.X_fit).mean, rm.model.moments(np.asarray(state["X"])).mean)


def test_criterion_curves_agree_with_their_definitions(vbo_1d: Path) -> None:
    rm, _ = model_data.run_model(RunStore.open(vbo_1d))
    assert rm is not None
    x = np.linspace(0.0, 1.0, 50)
    c = model_data.criterion_curves(rm, x, kappas=(0.0, 1.0))
    p = model_data.predictive(rm, x[:, None])
    np.testing.assert_array_equal(c["ERI κ=0"], c["EI"])  # ERI(κ = 0) = EI (eq. 4.39)
    np.testing.assert_allclose(c["CB κ=0"], p["mean"])
    np.testing.assert_allclose(c["CB κ=1"], p["mean"] + p["sd"])
    assert np.all(c["EI"] >= 0.0)


def test_kappa_sweep_comes_from_the_stored_selection(vbo_1d: Path) -> None:
    store = RunStore.open(vbo_1d)
    (sw,) = model_data.kappa_sweeps(selection_rows(store), store.theta_names)
    sel = store.selection(0)
    np.testing.assert_array_equal(sw["kappa"], [-1.0, 0.0, 1.0])
    np.testing.assert_allclose(sw["theta"], sel["theta"])
    np.testing.assert_allclose(sw["pred_sd"], sel["pred_sd"])


def test_cli_json_lists_the_model_figures(vbo_1d: Path, tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["report", str(vbo_1d), "--json", "--out", str(tmp_path / "r")])
    assert res.exit_code == 0, res.output
    run = json.loads(res.output)["runs"][0]
    assert {"model", "criteria", "evaluation_0"} <= set(run["figure_files"])
    assert all(_is_png(p) for p in run["figures"])


def test_failed_trials_are_marked_and_left_out_of_the_model(tmp_path: Path) -> None:
    run = make_run(tmp_path, task=python_task("bowl"), policy={"kind": "scalar", "bounds": {"a": [0.0, 1.0]}},
                   algorithm=random_phase(10), seed=3)
    store = RunStore.open(run)
    failed = np.asarray(store.trials()["failed"], dtype=bool)
    assert failed.any(), "the fixture should contain failed trials (a > 0.85)"
    rm, _ = model_data.run_model(store)
    assert rm is not None and rm.source == "snapshot"  # the runner's end-of-run model
    assert rm.n_fit == int((~failed).sum()) and not rm.in_model[failed].any() and rm.in_model[~failed].all()
    rep = build_report([store], tmp_path / "rep")
    s = rep["runs"][0]
    assert _is_png(s["figure_files"]["model"]) and "×: failed trials" in Path(rep["html"]).read_text()
    assert "kappa_sweep_0" not in s["figure_files"] and "evaluation_0" not in s["figure_files"]


def test_run_without_snapshot_gets_a_reproducible_refit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run = make_run(tmp_path, algorithm=random_phase(8))
    monkeypatch.setattr(RunStore, "latest_snapshot", lambda self, before=None: None)
    store = RunStore.open(run)
    a, _ = model_data.run_model(store)
    b, _ = model_data.run_model(store)
    assert a is not None and b is not None and a.source == "refit" and a.n_fit == 8 and a.in_model.all()
    x = np.linspace(0.0, 1.0, 7)[:, None]
    np.testing.assert_array_equal(model_data.predictive(a, x)["sd"], model_data.predictive(b, x)["sd"])
    s = build_report([store], tmp_path / "rep")["runs"][0]
    assert s["model"]["source"] == "refit" and _is_png(s["figure_files"]["criteria"])
    rm, note = model_data.run_model(store, max_refit=5)
    assert rm is None and "refits at most 5" in note


def test_2d_run_gets_heatmaps_and_sensitivity_bars(tmp_path: Path) -> None:
    run = make_run(tmp_path, task=python_task("bowl"), policy={"kind": "scalar", "bounds": {"a": [0.0, 1.0], "b": [0.0, 2.0]}},
                   algorithm=random_phase(12), evaluation={"kappas": [-1.0, 1.0], "repeats": 2})
    rep = build_report([RunStore.open(run)], tmp_path / "rep")
    s = rep["runs"][0]
    assert {"model", "lengthscales", "kappa_sweep_0", "evaluation_0"} <= set(s["figure_files"])
    assert "criteria" not in s["figure_files"]  # criterion curves are drawn for 1-D runs only
    assert set(s["model"]["sensitivity"]["f"]) == {"a", "b"} and max(s["model"]["sensitivity"]["f"].values()) == 1.0
    assert set(s["model"]["sensitivity"]) == {"f", "g"}  # VHGP: cost mean and log noise variance
    html = Path(rep["html"]).read_text()
    assert "ℓ_g (θ units)" in html and "relative sensitivity" in html


def test_3d_run_is_sliced_through_the_best_point(tmp_path: Path) -> None:
    run = make_run(tmp_path, task=python_task("bowl"),
                   policy={"kind": "scalar", "bounds": {"a": [0.0, 1.0], "b": [0.0, 1.0], "c": [0.0, 1.0]}},
                   algorithm=random_phase(12))
    store = RunStore.open(run)
    rm, _ = model_data.run_model(store)
    assert rm is not None
    g = model_data.grid_2d(rm, n=8)
    i, j = g["dims"]
    other = ({0, 1, 2} - {i, j}).pop()
    shortest = set(np.argsort(rm.model.lengthscales_)[:2].tolist())
    assert {i, j} == shortest and g["mean"].shape == (8, 8)
    assert g["fixed"][other] == pytest.approx(model_data.anchor(rm)[other])
    rep = build_report([store], tmp_path / "rep")
    sl = rep["runs"][0]["model"]["slice"]
    assert sl["dims"] == [rm.names[i], rm.names[j]] and list(sl["fixed"]) == [rm.names[other]]
    assert "Slice over the two most sensitive parameters" in Path(rep["html"]).read_text()


def test_run_without_model_data_reports_with_a_note(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="all 4 trials failed"):  # the run ends `failed`, and is still reported
        make_run(tmp_path, task=python_task("always_fails"), algorithm=random_phase(4))
    run = tmp_path / "results" / "t"
    rep = build_report([RunStore.open(run)], tmp_path / "rep")
    s = rep["runs"][0]
    assert "a model needs at least 2" in s["model_note"] and "model" not in s
    assert s["figure_files"] == {} and all(_is_png(p) for p in s["figures"])
    assert "No model figures" in Path(rep["html"]).read_text()


def test_evaluation_figure_draws_failures_without_cost(tmp_path: Path) -> None:
    ev = {"labels": ["κ=-1", "κ=1"], "costs": np.array([[0.1, 0.3, np.nan], [0.2, 0.25, 0.22]]),
          "failed": np.array([[False, False, True], [False, False, False]]), "mean": np.array([np.nan, 0.223]),
          "sd": np.array([np.nan, 0.025]), "n_failed": np.array([1, 0]), "pred_mean": None, "pred_sd": None,
          "tests": []}
    assert _is_png(model_plots.evaluation_figure(ev, tmp_path / "e.png", "t"))


def test_significance_marks_compare_each_policy_with_the_one_before() -> None:
    def test(a: str, b: str, welch_p: float, f_p: float) -> dict:
        return {"a": a, "b": b, "welch_p": welch_p, "f_p": f_p}

    ev = {"labels": ["p", "q", "r", "s"], "mean": np.array([1.0, 0.5, 0.6, 0.2]), "sd": np.array([1.0, 0.2, 0.1, 0.3]),
          "tests": [test("p", "q", 0.01, 0.01), test("q", "r", 0.01, 0.2), test("s", "r", 0.04, 0.001),
                    test("p", "s", 0.0, 0.0)]}
    # q: lower mean and variance than p; r: higher mean (no ★), variance change not significant;
    # s: lower mean than r; its variance differs significantly but is higher (no ▲).
    assert model_data.significance_marks(ev) == ["", "★▲", "", "★"]


def test_lengthscale_figure_without_g(tmp_path: Path) -> None:
    ls = {"f": np.array([0.2, 0.8]), "sens_f": np.array([1.0, 0.25])}
    assert _is_png(model_plots.lengthscale_figure(ls, ["a", "b"], tmp_path / "l.png", "t"))


def test_comparison_shows_the_models_of_one_task_side_by_side(vbo_1d: Path, tmp_path: Path) -> None:
    other = make_run(tmp_path, name="r", algorithm=random_phase(6), seed=2)
    rep = build_report([RunStore.open(vbo_1d), RunStore.open(other)], tmp_path / "rep")
    cmp = rep["runs"][-1]
    (path,) = cmp["comparison_model_figures"].values()
    assert _is_png(path) and [m["run"] for m in cmp["comparison_models"]] == ["t", "r"]
    assert "Runs of synthetic_two_minima" in Path(rep["html"]).read_text()


def test_comparison_of_2d_runs_shares_one_sd_scale(tmp_path: Path) -> None:
    bounds = {"kind": "scalar", "bounds": {"a": [0.0, 1.0], "b": [0.0, 1.0]}}
    runs = [make_run(tmp_path, name=n, task=python_task("bowl"), policy=bounds, algorithm=random_phase(7), seed=s)
            for n, s in (("u", 1), ("v", 2))]
    cmp = build_report([RunStore.open(r) for r in runs], tmp_path / "rep")["runs"][-1]
    assert len(cmp["comparison_model_figures"]) == 1 and all(_is_png(p) for p in cmp["comparison_model_figures"].values())


def test_report_has_a_held_out_model_check(report_1d: dict) -> None:
    """Leave-one-out coverage and NLPD of the stored model (8 points), shown in the page."""
    chk = report_1d["runs"][0]["model_check"]
    assert chk["n"] == chk["folds"] == 8
    assert 0.0 <= chk["coverage_2sd"] <= 1.0 and np.isfinite(chk["nlpd"])
    assert (chk["warning"] is None) == (chk["coverage_2sd"] >= chk["warning_below"])
    assert "model check" in Path(report_1d["html"]).read_text()
