"""A run that starts from a policy selected in another stored run (`algorithm.start`, `--from`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.config import ConfigError, load_config
from varisk_cli.offline import reselect_run
from varisk_cli.runner import execute, run_dir_for
from varisk_cli.store.run import RunStore

from helpers import write_config

RSSGD = {"name": "rssgd", "model": {"kind": "gp", "restarts": 1}, "kappa": 2.0,
         "phases": [{"criterion": "rssgd", "trials": 3}]}


def _cli(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(app, list(args))
    return res.exit_code, res.output


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    folder = tmp_path_factory.mktemp("src")
    cfg = load_config(write_config(folder, name="src", algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 8}]}))
    run_dir = run_dir_for(cfg)
    execute(cfg, run_dir)
    sid = reselect_run(RunStore.open(run_dir), kappas=[0.0, 2.0], model={"kind": "gp", "restarts": 1}, starts=4, seed=0)
    return run_dir, sid


def test_start_from_a_selection_sets_theta0_records_provenance_and_resumes(source: tuple[Path, int], tmp_path: Path) -> None:
    run_dir, sid = source
    theta = np.atleast_2d(RunStore.open(run_dir).selection(sid)["theta"])[1]
    path = write_config(tmp_path, name="cont", algorithm={**RSSGD, "start": {"run": str(run_dir), "selection": sid, "kappa": 2}})
    cfg = load_config(path)
    alg = cfg.to_dict()["algorithm"]
    assert alg["theta0"] == [float(theta[0])]
    assert alg["start"] == {"run": str(run_dir.resolve()), "selection": sid, "row": 1, "kappa": 2.0, "theta": [float(theta[0])]}
    res = execute(cfg, run_dir_for(cfg))
    store = RunStore.open(res.run_dir)
    prov = store.provenance()
    assert prov["start.run"] == str(run_dir.resolve()) and prov["start.selection"] == str(sid) and prov["start.row"] == "1"
    assert json.loads(prov["start.theta"].replace("'", '"')) == [float(theta[0])]
    first = store.history().info[0]["center"]
    assert first == pytest.approx([float(theta[0])])
    # the stored (resolved) config validates again without the other run: resume/extend keep working
    stored = yaml.safe_load(store.config_yaml)
    moved = {**stored, "algorithm": {**stored["algorithm"], "start": {**stored["algorithm"]["start"], "run": str(tmp_path / "gone")}}}
    from varisk_cli.config import parse, resolve

    assert resolve(parse(moved)).to_dict()["algorithm"]["theta0"] == [float(theta[0])]


def test_from_on_the_command_line(source: tuple[Path, int], tmp_path: Path) -> None:
    run_dir, sid = source
    path = write_config(tmp_path, name="cli", algorithm={**RSSGD, "theta0": [0.9]})
    code, out = _cli("run", str(path), "--from", f"{run_dir}:{sid}:0", "-q")
    assert code == 0, out
    store = RunStore.open(tmp_path / "results" / "cli")
    theta = np.atleast_2d(RunStore.open(run_dir).selection(sid)["theta"])[0]
    assert store.provenance()["start.row"] == "0"
    assert store.history().info[0]["center"] == pytest.approx([float(theta[0])])


@pytest.mark.parametrize("change, field", [
    ({"selection": 99}, "algorithm.start.selection"),
    ({"run": "nowhere"}, "algorithm.start.run"),
    ({"kappa": 7.0}, "algorithm.start.kappa"),
])
def test_bad_references_exit_2_naming_the_field(source: tuple[Path, int], tmp_path: Path, change: dict, field: str) -> None:
    run_dir, sid = source
    ref = {"run": str(run_dir), "selection": sid, "kappa": 2.0, **change}
    path = write_config(tmp_path, name="bad", algorithm={**RSSGD, "start": ref})
    with pytest.raises(ConfigError) as e:
        load_config(path)
    assert field in [p.field for p in e.value.problems], e.value.render()
    code, out = _cli("run", str(path))
    assert code == 2 and field in out and "Traceback" not in out
    assert not (tmp_path / "results" / "bad").exists()


def test_another_task_or_algorithm_or_theta0_is_refused(source: tuple[Path, int], tmp_path: Path) -> None:
    run_dir, sid = source
    other = write_config(tmp_path, name="other", task={"name": "synthetic_local"}, algorithm=RSSGD)
    code, out = _cli("run", str(other), "--from", f"{run_dir}:{sid}:1")
    assert code == 2 and "algorithm.start.run" in out and "synthetic_two_minima" in out
    vbo = write_config(tmp_path, name="vbo", algorithm={"name": "vbo", "phases": [{"criterion": "random", "trials": 2}]})
    code, out = _cli("run", str(vbo), "--from", f"{run_dir}:{sid}:1")
    assert code == 2 and "algorithm.start" in out and "no initial policy" in out
    both = write_config(tmp_path, name="both", algorithm={**RSSGD, "theta0": [0.123], "start": f"{run_dir}:{sid}:1"})
    with pytest.raises(ConfigError) as e:
        load_config(both)
    assert "theta0" in e.value.render()
    assert not any((tmp_path / "results" / n).exists() for n in ("other", "vbo", "both"))


def test_a_weight_for_a_term_the_run_lacks_exits_2(source: tuple[Path, int]) -> None:
    run_dir, _ = source
    code, out = _cli("reselect", str(run_dir), "--kappa", "0", "--weight", "energy=10")
    assert code == 2 and "--weight" in out and "cost" in out


def test_reselect_centres_on_rssgd_s_final_policy(source: tuple[Path, int], tmp_path: Path) -> None:
    run_dir, _ = source
    path = write_config(tmp_path, name="fin", algorithm={**RSSGD, "phases": [{"criterion": "rssgd", "trials": 6}]})
    code, out = _cli("run", str(path), "-q")
    assert code == 0, out
    fin = tmp_path / "results" / "fin"
    code, out = _cli("reselect", str(fin), "--local", "--center", "final", "--radius", "2", "--kappa", "0", "--json")
    assert code == 0, out
    from varisk_cli.offline import final_rssgd_policy

    store = RunStore.open(fin)
    sel = store.selection(store.selection_ids()[-1])
    center = final_rssgd_policy(store)
    assert center is not None
    np.testing.assert_allclose(sel["center"], center)
    code, out = _cli("reselect", str(run_dir), "--local", "--center", "final", "--radius", "2", "--kappa", "0")
    assert code == 2 and "--center" in out and "RSSGD" in out
