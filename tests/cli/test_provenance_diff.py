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


def test_diff_shows_lists_item_by_item_and_never_cuts_a_value(tmp_path: Path) -> None:
    """Two runs whose overrides differ in one long item among others (issue 27, point 4): that
    item is its own row, shown in full on both sides; the shared ones are not rows."""
    from helpers import write_config

    long_a = "task.params.noise_scale=" + "1" * 90
    cfg = write_config(tmp_path, task={"name": "synthetic_two_minima", "params": {"noise_scale": 1.0}})
    common = ["seed=0", "algorithm.phases.0.trials=3"]
    for name, extra in (("a", [long_a]), ("b", ["task.params.noise_scale=2", "seed=1"])):
        res = runner.invoke(app, ["run", str(cfg), *common, *extra, "-q", "--out", str(tmp_path / name)])
        assert res.exit_code == 0, res.output
    d = json.loads(runner.invoke(app, ["diff", str(tmp_path / "a"), str(tmp_path / "b"), "--json"]).output)
    items = next(r for r in d["provenance"] if r["key"] == "overrides")["items"]
    assert items == [{"a_index": 2, "b_index": 2, "a": long_a, "b": "task.params.noise_scale=2"},
                     {"a_index": None, "b_index": 3, "a": None, "b": "seed=1"}]
    res = runner.invoke(app, ["diff", str(tmp_path / "a"), str(tmp_path / "b")])
    assert res.exit_code == 0 and "…" not in res.output
    cells = [line.split("│") for line in res.output.splitlines() if line.count("│") == 4]
    keys, col_a = "".join(c[1].strip() for c in cells), "".join(c[2].strip() for c in cells)
    assert long_a in col_a  # folded over lines, never cut
    assert "overrides[2]" in keys and "overrides[3](onlyinB)" in keys.replace(" ", "")
