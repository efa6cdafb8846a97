"""The Python API (`varisk_cli.api`) and `varisk trials`: export round-trips equal the store, the
API returns what the CLI prints, and the README's notebook example runs."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from varisk_cli import api
from varisk_cli.cli.app import app
from varisk_cli.store.run import RunStore

from helpers import REPO, write_config

runner = CliRunner()


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small BO run named like the README's quickstart (results/quickstart under a temp folder)."""
    root = tmp_path_factory.mktemp("api")
    cfg = write_config(root, name="quickstart", seed=3, evaluation={"kappas": [-1.5, 0.0, 1.5], "repeats": 3},
                       algorithm={"name": "bo", "model": {"kind": "gp", "restarts": 2},
                                  "phases": [{"criterion": "random", "trials": 6}, {"criterion": "ei", "trials": 3}]},
                       output={"dir": "results"})
    cwd = os.getcwd()
    os.chdir(root)
    try:
        res = runner.invoke(app, ["run", str(cfg), "-q"])
    finally:
        os.chdir(cwd)
    assert res.exit_code == 0, res.output
    return root


def test_trials_columns_equal_the_store(quick: Path) -> None:
    store = RunStore.open(quick / "results" / "quickstart")
    t, cols = store.trials(), api.trials_columns(store)
    assert list(cols)[:3] == ["trial", "theta_x", "cost"] and "term_cost" in cols
    assert np.array_equal(cols["theta_x"], t["theta"][:, 0])
    assert np.array_equal(cols["cost"], t["cost"], equal_nan=True)
    assert np.array_equal(cols["term_cost"], t["terms"][:, 0], equal_nan=True)
    assert np.array_equal(cols["seed"], t["seed"]) and cols["seed"].dtype == np.uint64
    assert list(cols["phase"]) == [0] * 6 + [1] * 3
    assert cols["failed"].dtype == bool


def test_csv_and_json_round_trip(quick: Path, tmp_path: Path) -> None:
    run = quick / "results" / "quickstart"
    cols = api.trials_columns(RunStore.open(run))
    out = tmp_path / "trials.csv"
    res = runner.invoke(app, ["trials", str(run), "--csv", str(out)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert list(rows[0]) == list(cols) and len(rows) == 9
    for i, r in enumerate(rows):
        assert float(r["theta_x"]) == cols["theta_x"][i] and float(r["cost"]) == cols["cost"][i]
        assert int(r["seed"]) == int(cols["seed"][i]) and r["criterion"] == cols["criterion"][i]
        assert (r["failed"] == "True") == bool(cols["failed"][i])
    again = runner.invoke(app, ["trials", str(run), "--csv", str(out)])
    assert again.exit_code == 2 and "--force" in again.output
    res = runner.invoke(app, ["trials", str(run), "--json"])
    assert res.exit_code == 0
    recs = json.loads(res.output)
    assert [r["theta_x"] for r in recs] == cols["theta_x"].tolist()
    assert [r["seed"] for r in recs] == [int(s) for s in cols["seed"]]
    assert [r["kappa"] for r in recs] == [None if math.isnan(k) else k for k in cols["kappa"]]


def test_trials_table_without_pandas(quick: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real = builtins.__import__

    def no_pandas(name: str, *args: object, **kwargs: object) -> object:
        if name == "pandas":
            raise ImportError("no pandas")
        return real(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    rec = api.open_run(quick / "results" / "quickstart").trials()
    assert isinstance(rec, np.recarray) and len(rec) == 9
    assert np.array_equal(rec.theta_x, RunStore.open(quick / "results" / "quickstart").trials()["theta"][:, 0])
    assert rec.criterion[0] == "random"


def test_trials_dataframe_with_pandas(quick: Path) -> None:
    pd = pytest.importorskip("pandas")
    df = api.open_run(quick / "results" / "quickstart").trials()
    assert isinstance(df, pd.DataFrame) and df.shape[0] == 9 and df["phase"].tolist() == [0] * 6 + [1] * 3


def test_api_reselect_equals_cli_json(quick: Path) -> None:
    run = quick / "results" / "quickstart"
    res = runner.invoke(app, ["reselect", str(run), "--kappa", "-1,1", "--json"])
    assert res.exit_code == 0, res.output
    cli = json.loads(res.output)
    mine = api.open_run(run).reselect(kappa=[-1.0, 1.0])
    assert mine["selection"] == cli["selection"] + 1
    assert mine["rows"] == cli["rows"] and mine["weights"] == cli["weights"] and mine["criterion"] == cli["criterion"]
    sel = [r for r in api.open_run(run).selections() if r["selection"] == cli["selection"]]
    assert [r["theta"] for r in sel] == [r["theta"] for r in cli["rows"]]


def test_model_predict_matches_stored_selection(quick: Path) -> None:
    run = api.open_run(quick / "results" / "quickstart")
    model = run.model()
    ev = [r for r in run.selections() if r["label"] == "evaluation"]
    pred = model.predict([[r["theta"]["x"]] for r in ev])
    assert np.allclose(pred["mean"], [r["pred_mean"] for r in ev], rtol=1e-9, atol=1e-12)
    assert np.allclose(pred["sd"], [r["pred_sd"] for r in ev], rtol=1e-9, atol=1e-12)
    assert np.allclose(pred["sd"] ** 2, pred["latent_sd"] ** 2 + pred["noise_sd"] ** 2)


def test_readme_python_example_runs(quick: Path) -> None:
    text = (REPO / "README.md").read_text()
    m = re.search(r"<!-- api-example -->\s*```python\n(.*?)```", text, re.S)
    assert m, "README has no block marked <!-- api-example -->"
    cwd = os.getcwd()
    os.chdir(quick)
    try:
        scope: dict[str, object] = {}
        exec(compile(m.group(1), "README.md", "exec"), scope)
    finally:
        os.chdir(cwd)
    assert "df" in scope and "picks" in scope
