"""Tasks ubot_brace (thesis 6.3) and ubot_switch (6.4): tiny CLI runs, references to stored runs, bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.config import load_config
from varisk_cli.errors import UserError
from varisk_cli.store.run import RunStore

from helpers import REPO, write_config

runner = CliRunner()


def _run(*args: str) -> tuple[int, str]:
    res = runner.invoke(app, list(args))
    return res.exit_code, res.output


def _tiny(src: str, folder: Path, **params: object) -> Path:
    data = yaml.safe_load((REPO / "configs" / src).read_text())
    data["output"] = {"dir": str(folder / "results")}
    data["task"]["params"].update(params)
    for ph in data["algorithm"]["phases"]:
        ph["trials"] = 2
    data["algorithm"].pop("model", None) if data["algorithm"]["name"] == "random" else None
    if data["algorithm"]["name"] == "rssgd":
        data["algorithm"]["model"] = {"kind": "vhgp", "restarts": 1}
    path = folder / src
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_brace_runs_end_to_end(tmp_path: Path) -> None:
    code, out = _run("run", str(_tiny("ubot_brace.yaml", tmp_path)), "-q")
    assert code == 0, out
    store = RunStore.open(tmp_path / "results" / "ubot-brace")
    assert store.n_trials == 4 and store.attrs["status"] == "complete"
    from varisk_cli.api import open_run

    t = open_run(store.dir).trials()
    infos = [json.loads(s) for s in t["rollout_info"]]
    for i, r in enumerate(infos):
        assert 0.15 < r["hand_contact"] < 0.35, r  # hands on the floor ~1/4 s after the impact
        assert 0.0 <= r["damage_probability"] <= 1.0
        broke = r["peak_cable_l"] > r["strength_l"] or r["peak_cable_r"] > r["strength_r"]
        assert t["term_damage"][i] == float(broke)
    cost = 10 * t["term_damage"] + 0.1 * t["term_accel"] + 5 * t["term_energy"]
    np.testing.assert_allclose(t["cost"], cost, rtol=1e-12)


def test_stiffness_outside_unit_interval_exits_2(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, task={"name": "ubot_brace"}, policy={"kind": "scalar", "bounds": {"stiffness": [0.0, 1.5]}})
    code, out = _run("validate", str(cfg))
    assert code == 2 and "policy.bounds.stiffness" in out and "Traceback" not in out
    cfg = write_config(tmp_path, task={"name": "ubot_switch", "params": {"brace": 1.2}},
                       policy={"kind": "scalar", "bounds": {"threshold": [1.0, 2.5]}})
    code, out = _run("validate", str(cfg))
    assert code == 2 and "task.params.brace" in out


@pytest.fixture(scope="module")
def stored(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A tiny ubot_variable_risk run with a κ = 2 selection, and a synthetic run of another task."""
    folder = tmp_path_factory.mktemp("refs")
    data = yaml.safe_load((REPO / "configs" / "ubot_variable_risk.yaml").read_text())
    data.update(output={"dir": str(folder / "results")}, evaluation={"kappas": [0.0, 2.0], "repeats": 0},
                algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 3}]})
    (folder / "vr.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    assert _run("run", str(folder / "vr.yaml"), "-q")[0] == 0
    other = write_config(folder, evaluation={"kappas": [2.0], "repeats": 0})
    assert _run("run", str(other), "-q")[0] == 0
    return {"vr": folder / "results" / "ubot-variable-risk", "other": folder / "results" / "t", "dir": folder}


def test_switch_runs_with_a_referenced_recovery_policy(stored: dict[str, Path], tmp_path: Path) -> None:
    ref = {"run": str(stored["vr"]), "selection": 0, "kappa": 2}
    path = _tiny("ubot_switch.yaml", tmp_path, recovery=ref, momentum=12.0, momentum_spread=1.0)
    cfg = load_config(path)
    resolved = cfg.to_dict()["task"]["params"]["recovery"]
    sel = RunStore.open(stored["vr"]).selection(0)
    np.testing.assert_allclose(resolved["theta"], np.atleast_2d(sel["theta"])[1])
    assert resolved["kappa"] == 2.0 and resolved["run"] == str(stored["vr"].resolve())
    code, out = _run("run", str(path), "-q")
    assert code == 0, out
    store = RunStore.open(tmp_path / "results" / "ubot-switch")
    prov = store.provenance()
    assert prov["recovery.run"] == str(stored["vr"].resolve()) and prov["recovery.kappa"] == "2.0"
    assert json.loads(prov["recovery.theta"].replace("'", '"')) == pytest.approx(resolved["theta"])
    from varisk_cli.api import open_run

    t = open_run(store.dir).trials()
    for i, s in enumerate(t["rollout_info"]):
        r = json.loads(s)
        assert r["magnitude"] > 1.0  # 11-13 Ns impacts are always inferred
        assert t["term_outcome"][i] == float(r["braced"] or r["late_brace"] or r["fell"])
    # the report's Fig. 6.7 brace-rate panel: eq. 6.2 averaged over the sensed magnitudes
    from varisk_cli.report.extras import switch_brace_rate
    from varisk_cli.sim.detector import brace_probability

    mags = np.array([json.loads(s)["magnitude"] for s in t["rollout_info"]])
    rate = switch_brace_rate(store, [1.0, 1.5, 2.5])
    assert rate is not None
    np.testing.assert_allclose(rate["brace rate at θ*"], [np.mean(brace_probability(mags, th)) for th in (1.0, 1.5, 2.5)])
    # the stored (resolved) config validates again as it is: the resolved reference is not read again
    from varisk_cli.config import parse, resolve

    stored_cfg = yaml.safe_load(store.config_yaml)
    stored_cfg["task"]["params"]["recovery"]["run"] = str(tmp_path / "gone")
    again = resolve(parse(stored_cfg)).to_dict()["task"]["params"]["recovery"]
    assert again["theta"] == resolved["theta"]


@pytest.mark.parametrize("case", ["missing", "other_task", "no_selection"])
def test_bad_references_exit_2_naming_the_field(case: str, stored: dict[str, Path], tmp_path: Path) -> None:
    ref = {"missing": {"run": str(tmp_path / "nope"), "selection": 0, "kappa": 2},
           "other_task": {"run": str(stored["other"]), "selection": 0, "kappa": 2},
           "no_selection": {"run": str(stored["vr"]), "selection": 7, "kappa": 2}}[case]
    field = {"missing": "task.params.recovery.run", "other_task": "task.params.recovery.run",
             "no_selection": "task.params.recovery.selection"}[case]
    path = _tiny("ubot_switch.yaml", tmp_path, recovery=ref)
    with pytest.raises(UserError) as err:
        load_config(path)
    assert err.value.field == field, err.value.render()
    before = sorted(p.name for p in stored["vr"].iterdir())
    code, out = _run("run", str(path), "-q")
    assert code == 2 and field in out and "Traceback" not in out
    assert sorted(p.name for p in stored["vr"].iterdir()) == before
