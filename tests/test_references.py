"""Policy references to another run's selections (`varisk_cli.references`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from varisk_cli.config import load_config
from varisk_cli.errors import UserError
from varisk_cli.offline import reselect_run
from varisk_cli.references import Reference, check_compatible, parse_reference, resolve
from varisk_cli.runner import execute, run_dir_for
from varisk_cli.store.run import RunStore

from helpers import write_config


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    folder = tmp_path_factory.mktemp("ref")
    cfg = load_config(write_config(folder, name="src"))
    run_dir = run_dir_for(cfg)
    execute(cfg, run_dir)
    store = RunStore.open(run_dir)
    sid = reselect_run(store, kappas=[0.0, 2.0], model={"kind": "gp", "restarts": 2}, starts=4, seed=0)
    return run_dir, sid


def test_parse_string_and_mapping() -> None:
    assert parse_reference("results/a:3", "f") == Reference("results/a", 3)
    assert parse_reference("results/a:3:1", "f") == Reference("results/a", 3, None, 1)
    assert parse_reference("C:/x/a:3", "f") == Reference("C:/x/a", 3)
    assert parse_reference({"run": "r", "selection": 2, "kappa": 2}, "f") == Reference("r", 2, 2.0)
    for bad, field in [("results/a", "f"), ({"run": "r"}, "f.selection"), ({"run": "r", "selection": -1}, "f.selection"),
                       ({"run": "r", "selection": 0, "kappa": "x"}, "f.kappa"), ({"run": "r", "selection": 0, "nope": 1}, "f.nope"),
                       ({"run": "r", "selection": 0, "kappa": 1, "row": 0}, "f"), (3, "f")]:
        with pytest.raises(UserError) as e:
            parse_reference(bad, "f")
        assert e.value.field == field, bad


def test_resolve_row_by_kappa(run: tuple[Path, int]) -> None:
    run_dir, sid = run
    sel = RunStore.open(run_dir).selection(sid)
    sp = resolve({"run": str(run_dir), "selection": sid, "kappa": 2}, "start")
    assert sp.row == 1 and sp.kappa == 2.0 and sp.task == "synthetic_two_minima"
    np.testing.assert_array_equal(sp.theta, np.atleast_2d(sel["theta"])[1])
    assert sp.policy["kind"] == "scalar"
    prov = sp.provenance("start")
    assert prov["start.selection"] == str(sid) and prov["start.row"] == "1"
    assert resolve(f"{run_dir}:{sid}:0", "start").kappa == 0.0
    # relative to a base folder
    rel = resolve({"run": run_dir.name, "selection": sid, "row": 0}, "start", base_dir=run_dir.parent)
    assert rel.run == str(run_dir.resolve())


def test_resolve_errors_name_the_field(run: tuple[Path, int], tmp_path: Path) -> None:
    run_dir, sid = run
    cases = [({"run": str(tmp_path / "none"), "selection": 0}, "start.run"),
             ({"run": str(run_dir), "selection": 99}, "start.selection"),
             ({"run": str(run_dir), "selection": sid, "kappa": 7}, "start.kappa"),
             ({"run": str(run_dir), "selection": sid, "row": 5}, "start.row"),
             ({"run": str(run_dir), "selection": sid}, "start")]
    for ref, field in cases:
        with pytest.raises(UserError) as e:
            resolve(ref, "start")
        assert e.value.field == field, (ref, e.value.render())
        assert e.value.fix


def test_check_compatible(run: tuple[Path, int]) -> None:
    run_dir, sid = run
    sp = resolve({"run": str(run_dir), "selection": sid, "row": 0}, "start")
    check_compatible(sp, policy={"kind": "scalar", "bounds": {"x": [0.0, 1.0]}}, field="start", task="synthetic_two_minima")
    for policy, task, what in [({"kind": "scalar", "bounds": {"x": [0.0, 1.0]}}, "noisy_pendulum", "task"),
                               ({"kind": "spline", "bounds": {"x": [0.0, 1.0]}}, None, "kind"),
                               ({"kind": "scalar", "bounds": {"y": [0.0, 1.0]}}, None, "parameters"),
                               ({"kind": "scalar", "bounds": {"x": [0.0, 2.0]}}, None, "bounds")]:
        with pytest.raises(UserError) as e:
            check_compatible(sp, policy=policy, field="start", task=task)
        assert e.value.field == "start.run" and what in e.value.message, e.value.render()
