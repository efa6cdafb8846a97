"""Provenance of a run (command line, overrides, environment, a user module's source hash) and
`varisk diff`."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.store.provenance import ENV_VARS
from varisk_cli.store.run import RunStore

from helpers import write_config

runner = CliRunner()

MODULE = '''
def episode(theta, rng):
    return (theta["x"] - 0.4) ** 2 + 0.05 * rng.standard_normal()
'''


@pytest.fixture
def user_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, request: pytest.FixtureRequest) -> tuple[Path, Path, Path]:
    name = f"myrig_{request.node.name}"  # each test its own module: built tasks are cached per process
    mod = tmp_path / f"{name}.py"
    mod.write_text(MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    cfg = write_config(tmp_path, task={"name": "python", "params": {"function": f"{name}:episode"}})
    res = runner.invoke(app, ["run", str(cfg), "-q", "seed=4", "--out", str(tmp_path / "a")])
    assert res.exit_code == 0, res.output
    mod.write_text(MODULE.replace("0.05", "0.5"))  # the user edits the function between two runs
    res = runner.invoke(app, ["run", str(cfg), "-q", "--out", str(tmp_path / "b")])
    assert res.exit_code == 0, res.output
    return tmp_path / "a", tmp_path / "b", mod


def test_provenance_fields_are_stored(user_runs: tuple[Path, Path, Path]) -> None:
    a, _, mod = user_runs
    prov = RunStore.open(a).provenance()
    for key in ("git_commit", "python", "numpy", "host", "command", "config_file", "config_file_sha256", "overrides",
                "user_module", "user_module_path", "user_module_sha256", *[f"env_{v}" for v in ENV_VARS]):
        assert key in prov, key
    assert json.loads(prov["overrides"]) == ["seed=4"]
    assert prov["env_MUJOCO_GL"] == "osmesa" and prov["env_OPENBLAS_NUM_THREADS"] != "unset"
    assert Path(prov["user_module_path"]) == mod
    assert prov["user_module_sha256"] == hashlib.sha256(MODULE.encode()).hexdigest()
    assert prov["config_file_sha256"] == hashlib.sha256(Path(prov["config_file"]).read_bytes()).hexdigest()
    # also as prov_<key> root attributes, for h5dump users
    assert RunStore.open(a).attrs["prov_user_module_sha256"] == prov["user_module_sha256"]


def test_diff_shows_config_and_provenance_differences(user_runs: tuple[Path, Path, Path]) -> None:
    a, b, _ = user_runs
    res = runner.invoke(app, ["diff", str(a), str(b), "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    assert d["config"] == [{"key": "seed", "a": 4, "b": 1}]
    keys = {r["key"]: r for r in d["provenance"]}
    assert "user_module_sha256" in keys and "overrides" in keys
    assert keys["overrides"]["a"] == '["seed=4"]' and keys["overrides"]["b"] == "[]"
    assert "git_commit" not in keys
    res = runner.invoke(app, ["diff", str(a), str(b)])
    assert res.exit_code == 0 and "user_module_sha256" in res.output and "seed" in res.output
    res = runner.invoke(app, ["diff", str(a), str(a)])
    assert res.exit_code == 0 and "config: identical" in res.output and "provenance: identical" in res.output
    res = runner.invoke(app, ["diff", str(a), str(a.parent / "nosuch")])
    assert res.exit_code == 2 and "does not exist" in res.output
