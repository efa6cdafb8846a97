"""The reproduction studies' core functions (experiments/*/run.py) on one or two seeds, tiny budgets."""

from __future__ import annotations

from pathlib import Path

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np
import pytest

from varisk_cli.config import load_config
from varisk_cli.factory import task_spec

from helpers import study

ROOT = Path(__file__).resolve().parent.parent


def test_fig43_pairs_bo_and_vbo_on_the_same_random_phase(tmp_path: Path) -> None:
    fig = study("fig43_two_minima")
    tiny = ("algorithm.phases.0.trials=5", "algorithm.phases.1.trials=1", "algorithm.model.restarts=1")
    rows = fig.run_study(1, tmp_path, workers=1, overrides=tiny, spreads=("total", "supported"))
    assert fig.complete_seeds(rows) == [0]
    assert fig.same_initial_samples(rows) == {0: True}
    summary = fig.summarize(fig.by_spread(fig.paired_rows(rows)))
    assert set(summary) == {"bo", "vbo", "bo/supported", "vbo/supported"}
    for alg in summary:
        for counts in summary[alg]["kappa"].values():
            assert counts["low"] + counts["high"] == 1
        assert summary[alg]["true_sd_high"] > 10 * summary[alg]["true_sd_low"]
    assert "| vbo | 1.5 |" in fig.format_table(summary)
    assert fig.nearest_minimum(0.4) == "low" and fig.nearest_minimum(0.6) == "high"


def test_pendulum_study_grid_reference_and_vbo_seed(tmp_path: Path) -> None:
    pend = study("pendulum")
    grid_dir, _ = pend.ground_truth_grid(tmp_path, workers=1, overrides=(
        "algorithm.phases.0.points=2", "algorithm.phases.0.repeats=3", "algorithm.phases.0.trials=12"))
    stats = pend.grid_stats(grid_dir)
    assert stats["theta"].shape == (4, 2) and np.all(stats["count"] == 3)
    assert np.all((stats["success"] >= 0) & (stats["success"] <= 1))
    spec = task_spec(load_config(ROOT / "configs" / "pendulum_vbo.yaml", ["task.params.truth_nodes=4"]))
    refs = pend.reference_policies(spec, points=3, refine=1, repeats=2)
    for k, e in refs["truth"]["kappa"].items():
        assert e["cb"] == pytest.approx(e["mean"] + float(k) * e["sd"])
        assert e["cb"] <= e["grid_cb_min"] + 1e-12
    run = pend.run_vbo_seed(0, tmp_path, repeats=2, overrides=(
        "algorithm.phases.0.trials=4", "algorithm.phases.1.trials=1", "algorithm.model.restarts=1",
        "task.params.truth_nodes=4"))
    assert "error" not in run and [p["kappa"] for p in run["picks"]] == list(pend.KAPPAS)
    grid = {f"{k:g}": pend.grid_optimum(stats, k) for k in pend.KAPPAS}
    table = pend.format_tables([run], refs["truth"], grid, refs["thesis"])
    assert "truth optimum κ=+2" in table and "κ=-2 (thesis)" in table


def test_comparison_rows_regret_and_mvbo_own_pick(tmp_path: Path) -> None:
    cmp = study("pendulum_comparison")
    tiny = ("algorithm.phases.0.trials=4", "algorithm.phases.1.trials=2", "algorithm.repeats=2",
            "algorithm.model.restarts=1", "task.params.truth_nodes=4")
    rows = cmp.run_study(1, tmp_path, workers=1, algorithms=("mvbo",), overrides=tiny,
                         spreads=("total", "supported"))
    assert [r["algorithm"] for r in rows] == ["mvbo", "mvbo-own", "mvbo/supported"]
    assert rows[0]["model"] == "vhgp"
    ref = {"kappa": {f"{k:g}": {"cb": min(r["true_cb"][i] for r in rows)} for i, k in enumerate(cmp.KAPPAS)}}
    reg = cmp.regrets(rows, ref)
    assert all(v >= 0 for d in reg.values() for vs in d.values() for v in vs)
    assert "| mvbo-own | 1 |" in cmp.format_table(cmp.summarize(reg), ref)


def test_impact_recovery_landscape_shares_the_seeds_of_every_policy() -> None:
    ch3 = study("ubot_impact_recovery")
    rows = [ch3.landscape("high", n_theta=2, repeats=2, seed=0, spread=0.1)]
    r = rows[0]
    assert r["n_theta"] == 2 and r["repeats"] == 2 and 0 <= r["fixed_failed"] <= 2 and r["best_se"] >= 0
    assert set(r["hand"]) == set(ch3.HAND)
    assert r["quantiles"] == sorted(r["quantiles"])
    assert "| high |" in ch3.landscape_table(rows)


def test_variable_risk_scans_fixed_arms_and_every_policy() -> None:
    vr = study("ubot_variable_risk")
    rows = vr.scan_rollouts(9.9, 1, 0, sim={"arm_current_limit": 8.0})
    assert rows[0][0] == "fixed arms" and len(rows) == 1 + len(vr.SCAN)
    assert all(len(failed) == 1 and np.all(np.isfinite(c)) for _, failed, c in rows)


def test_heavy_lifting_study_end_to_end_on_a_tiny_budget(tmp_path: Path) -> None:
    hl = study("ubot_heavy_lifting")
    run_dir = hl.learn(0, tmp_path, trials=8)
    f = hl.fig52(run_dir, 2)
    assert f["labels"] == ["initial", "after 4", "after 8"] and len(f["costs"][0]) == 2
    s = hl.variable_risk(run_dir, 0, "translation", tmp_path, repeats=2, trials=2)
    assert len(s["mean"]) == 4 and len(s["marks"]) == 4 and s["n_data"] >= 5
    from varisk_cli.store.run import RunStore

    cont = RunStore.open(s["continuation"])
    assert cont.provenance()["start.selection"] == str(s["selection"]) and cont.provenance()["start.row"] == "1"
    assert cont.weights["power"] == 0.001 and cont.weights["wheel_x"] == 0.002  # Q_tr, c_tr
    nb = hl.neighbourhood(run_dir, 3)
    assert nb["n"] == 3 and nb["sigma"] == 0.075
    for v in (nb["initial"], nb["learned"]):
        assert 0.0 <= v["fell"] <= 1.0 and np.isfinite(v["mean"])
    results = {0: {"learning": hl.learning_summary(run_dir) | {"largest_step": hl.largest_step(run_dir)},
                   "fig52": f, "neighbourhood": nb, "translation": s, "energy": s}}
    text = hl.tables(results)
    assert "after 5 κ=2 episodes" in text and "| 0 | " in text.split("What RSSGD descends")[1]
    assert hl.claims(results)["learning_lowered_perturbed_cost"] in (0, 1)


def test_risk_seeking_two_basin_study_measures_a_template_run(tmp_path: Path) -> None:
    """experiments/risk_seeking/run.py on the user template with a tiny budget: trials per basin add up,
    the fitted noise sd and the κ = ±2 picks with their true CB are reported."""
    rs = study("risk_seeking")
    tiny = ("algorithm.phases=[{criterion: random, trials: 6}, {criterion: vrts, trials: 2}, "
            "{criterion: replicate, trials: 1}]", "algorithm.model={kind: vhgp, restarts: 1, log_sg_prior: [0.0, 0.5]}")
    row = rs.run_seed("template", 0, tmp_path, ("supported",), (0.0, 0.0), tiny)
    assert "error" not in row, row
    assert sum(row["trials"].values()) == 9
    assert row["true_sd"] == {"quiet": pytest.approx(0.02, abs=1e-4), "noisy": pytest.approx(0.3)}
    picks = row["picks"]["supported"]
    assert [p["kappa"] for p in picks] == [2.0, -2.0]
    tb = rs.two_basins()
    for p in picks:
        mean, sd = tb.truth(np.array([p["theta"]]))
        assert p["true_cb"] == pytest.approx(float(mean[0] + p["kappa"] * sd[0]))
    assert "| template | 0 |" in rs.format_rows([row], ("supported",))
