"""Selections say what they are (issue 27, points 2 and 6): the trials each was fitted on, its
criterion with κ, α and spread, weights that are not the run's, "stale" once the run has more
trials; and a pick where the model extrapolates is flagged in the terminal `report` and
`reselect`, not only in the HTML."""

from __future__ import annotations

import json
import math
from pathlib import Path

from typer.testing import CliRunner

from varisk_cli.api import open_run
from varisk_cli.cli.app import app

from helpers import write_config

runner = CliRunner()

ALG = {"name": "vbo", "model": {"kind": "vhgp", "restarts": 1},
       "phases": [{"criterion": "random", "trials": 8}, {"criterion": "ei", "trials": 2}]}


def _ok(*args: str) -> str:
    res = runner.invoke(app, list(args))
    assert res.exit_code == 0, res.output
    return res.output


def test_extended_reweighted_cvar_and_supported_picks_read_apart(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, name="q", task={"name": "synthetic_two_minima"}, algorithm=ALG,
                       evaluation={"kappas": [-1.5, 1.5], "repeats": 0})
    run = tmp_path / "results" / "q"
    _ok("run", str(cfg), "-q")
    _ok("run", str(cfg), "algorithm.phases.1.trials=4", "-q", "--resume")  # 10 → 12 trials
    _ok("reselect", str(run), "--kappa", "2", "--weight", "cost=10")
    cvar = _ok("reselect", str(run), "--criterion", "cvar", "--alpha", "0.8")
    _ok("reselect", str(run), "--kappa", "-2", "--spread", "supported")

    rows = open_run(run).selections()
    by = {(r["selection"], r["kappa"] if math.isfinite(r["kappa"]) else None): r for r in rows}
    old, new = by[(0, 1.5)], by[(1, 1.5)]
    assert (old["fitted_on"], old["stale"]) == (10, True) and (new["fitted_on"], new["stale"]) == (12, False)
    assert old["text"] != new["text"] and "stale: the run has 12 trials now" in old["text"]
    assert by[(2, 2.0)]["changed_weights"] == {"cost": 10.0} and "weights cost=10" in by[(2, 2.0)]["text"]
    assert by[(1, 1.5)]["changed_weights"] == {}
    c = by[(3, None)]
    assert c["what"].startswith("cvar α=0.8 = ") and math.isfinite(c["value"])
    assert f"{c['value']:.4g}" in cvar and "CVaR (α=0.8)" in cvar and "nan" not in cvar
    assert by[(4, -2.0)]["what"] == "cb κ=-2 spread=supported"

    shown = json.loads(_ok("show", str(run), "--json"))
    assert [(e["from_budget"], e["to_budget"]) for e in shown["extensions"]] == [(10, 12)]
    assert open_run(run).extensions == shown["extensions"]

    text = " ".join(_ok("report", str(run), "--out", str(tmp_path / "rep")).split())
    assert "selection 0 (evaluation: cb κ=1.5, fitted on 10 trials, stale: the run has 12 trials now)" in text
    assert "selection 1 (evaluation: cb κ=1.5, fitted on 12 trials)" in text
    assert "weights cost=10" in text and "cvar α=0.8 =" in text and "spread=supported" in text
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "fitted on" in page and "stale (10 trials then)" in page and "weights cost=10" in page


def test_an_extrapolated_pick_is_flagged_in_the_terminal(tmp_path: Path) -> None:
    # four random trials on [0, 1]: a strongly risk-seeking CB pick lands where the model knows least
    cfg = write_config(tmp_path, name="e", task={"name": "synthetic_two_minima"},
                       algorithm={"name": "vbo", "model": {"kind": "gp", "restarts": 1},
                                  "phases": [{"criterion": "random", "trials": 4}]},
                       evaluation={"kappas": [-3.0], "repeats": 0})
    run = tmp_path / "results" / "e"
    _ok("run", str(cfg), "-q")
    out = " ".join(_ok("reselect", str(run), "--kappa", "-3,0").split())
    rec = json.loads(_ok("reselect", str(run), "--kappa", "-3,0", "--json"))
    flagged = [r for r in rec["rows"] if r["extrapolates"]]
    assert flagged, rec["rows"]  # the case is built to extrapolate
    for r in rec["rows"]:
        assert (f"! extrapolated at κ={r['kappa']:g}:" in out) == bool(r["extrapolates"])
    report = " ".join(_ok("report", str(run), "--out", str(tmp_path / "rep")).split())
    assert "! extrapolated:" in report and "evaluate it (varisk evaluate" in report
