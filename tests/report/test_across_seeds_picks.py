"""Across seeds, θ* is shown as the seeds' picks, clustered when they split between basins, not as
a mean ± sd no seed picked; κ sweeps draw θ* as steps (issue 27, point 5)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.report import aggregate, model_plots
from varisk_cli.store.run import RunStore

from helpers import write_config

runner = CliRunner()


def test_clusters_split_two_basins_and_keep_one_together() -> None:
    theta = np.array([[0.25], [0.74], [0.76], [0.75], [0.26]])
    assert aggregate.clusters(theta, np.zeros(1), np.ones(1)) == [[1, 2, 3], [0, 4]]
    assert aggregate.clusters(theta[1:4], np.zeros(1), np.ones(1)) == [[0, 1, 2]]
    # unit-scaled: the same picks on a box ten times wider are one cluster
    assert aggregate.clusters(theta, np.zeros(1), np.full(1, 10.0)) == [[0, 1, 2, 3, 4]]


def test_a_two_basin_pick_is_shown_per_seed_in_the_report(tmp_path: Path) -> None:
    picks = {0: 0.74, 1: 0.76, 2: 0.25}  # two seeds in one basin, one in the other
    runs = []
    for seed, x in picks.items():
        cfg = write_config(tmp_path, name=f"s{seed}", seed=seed)
        assert runner.invoke(app, ["run", str(cfg), "-q"]).exit_code == 0
        run = tmp_path / "results" / f"s{seed}"
        RunStore.open(run).add_selection({"label": "evaluation", "criterion": json.dumps(["cb"]), "kappa": np.array([-1.5]),
                                          "theta": np.array([[x]]), "pred_mean": np.array([0.2]), "pred_sd": np.array([0.1]),
                                          "weights": json.dumps({"cost": 1.0}), "local": False})
        runs.append(str(run))
    (row,) = aggregate.seed_table([RunStore.open(r) for r in runs])
    assert row["multimodal"] and [c["seeds"] for c in row["clusters"]] == [[0, 1], [2]]
    assert [p["theta"]["x"] for p in row["per_seed"]] == [0.74, 0.76, 0.25]
    res = runner.invoke(app, ["report", *runs, "--out", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    assert "0.75 (2) | 0.25 (1)" in text and "± 0.29" not in text  # not the mean 0.583 ± 0.29 of both basins
    assert "seed 0: x=0.74; seed 1: x=0.76; seed 2: x=0.25" in text
    assert (tmp_path / "rep" / "seeds_theta.png").read_bytes()[:4] == b"\x89PNG"
    assert "each cluster's mean θ*" in (tmp_path / "rep" / "index.html").read_text()


def test_kappa_sweeps_draw_theta_as_steps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}

    def keep(fig: Any, path: Path) -> Path:
        seen["fig"] = fig
        return path

    monkeypatch.setattr(model_plots, "_save", keep)
    sweep = {"kappa": np.array([-2.0, 0.0, 2.0]), "theta": np.array([[0.9], [0.9], [0.2]]),
             "pred_mean": np.array([1.0, 1.1, 1.2]), "pred_sd": np.array([0.3, 0.2, 0.1])}
    model_plots.kappa_sweep_figure(sweep, ["x"], np.zeros(1), np.ones(1), tmp_path / "s.png", "t")
    theta_ax = seen["fig"].axes[0]
    drawn = [ln for ln in theta_ax.get_lines() if ln.get_linestyle() not in ("None", ":")]  # not the κ = 0 guide
    assert [ln.get_drawstyle() for ln in drawn] == ["steps-mid"]
