"""Config validation: every bad input is a ConfigError/UserError naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from varisk_cli.config import ConfigError, apply_overrides, load_config
from varisk_cli.errors import UserError

from helpers import write_config


def _err(path: Path, overrides: tuple[str, ...] = ()) -> str:
    with pytest.raises(UserError) as info:
        load_config(path, overrides)
    return info.value.render()


def test_resolved_config_fills_defaults(cfg_path: Path) -> None:
    cfg = load_config(cfg_path)
    d = cfg.to_dict()
    assert d["cost"]["weights"] == {"cost": 1.0}
    assert d["task"]["params"] == {"noise_scale": 1.0}
    assert d["executor"]["kind"] == "serial"
    assert len(cfg.digest()) == 64


def test_round_trip_of_resolved_config_is_stable(cfg_path: Path, tmp_path: Path) -> None:
    cfg = load_config(cfg_path)
    again = tmp_path / "again.yaml"
    again.write_text(cfg.to_yaml())
    assert load_config(again).to_dict() == cfg.to_dict()


def test_overrides(cfg_path: Path) -> None:
    cfg = load_config(cfg_path, ["seed=3", "algorithm.phases.0.trials=9", "task.params.noise_scale=2"])
    assert cfg.seed == 3 and cfg.algorithm.phases[0].trials == 9 and cfg.task.params["noise_scale"] == 2.0


@pytest.mark.parametrize("override,field", [
    ("algorithm.phases.3.trials=1", "algorithm.phases.3.trials"),
    ("nosuch=1", "nosuch"),
    ("algorithm.nosuch.deep=1", "algorithm.nosuch.deep"),
    ("seed", "seed"),
])
def test_override_of_missing_key(cfg_path: Path, override: str, field: str) -> None:
    assert field in _err(cfg_path, (override,))


@pytest.mark.parametrize("config,hint", [("pendulum_cmaes.yaml", "popsize"), ("pendulum_mvbo.yaml", "repeats")])
def test_batch_override_of_an_algorithm_without_one_names_its_own_setting(config: str, hint: str) -> None:
    """`algorithm.batch=2` on the command line gets the same message as in the YAML."""
    root = Path(__file__).resolve().parents[1] / "configs"
    with pytest.raises(UserError) as err:
        load_config(root / config, ["algorithm.batch=2"])
    assert err.value.field == "algorithm.batch" and hint in err.value.fix + err.value.message
    assert load_config(root / "pendulum_vbo.yaml", ["algorithm.batch=2"]).to_dict()["algorithm"]["batch"] == 2
    with pytest.raises(UserError, match="unknown key"):
        load_config(root / "pendulum_vbo.yaml", ["algorithm.nosuch=1"])


def test_malformed_yaml(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("name: x\ntask: {name: [unclosed\n")
    assert "not valid YAML" in _err(p)


def test_missing_file(tmp_path: Path) -> None:
    assert "no such config file" in _err(tmp_path / "nope.yaml")


@pytest.mark.parametrize("changes,expect", [
    ({"extra_key": 1}, "extra_key: unknown key"),
    ({"seed": "abc"}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"policy": {"kind": "scalar", "bounds": {"x": [1.0, 0.0]}}}, "must be below its upper bound"),
    ({"policy": {"kind": "scalar", "bounds": {"x": [0.0, float("nan")]}}}, "finite"),
    ({"policy": {"kind": "scalar", "bounds": {"x": [0.0, float("inf")]}}}, "finite"),
    ({"algorithm": {"name": "random", "phases": [{"criterion": "random", "trials": 0}]}}, "algorithm.phases.0.trials"),
    ({"algorithm": {"name": "random", "phases": [{"criterion": "random", "trials": -3}]}}, "algorithm.phases.0.trials"),
    ({"algorithm": {"name": "random", "phases": []}}, "algorithm.phases"),
    ({"task": {"name": "nosuch"}}, "Known tasks:"),
    ({"policy": {"kind": "nosuch", "bounds": {"x": [0, 1]}}}, "Known policy kinds:"),
    ({"policy": {"kind": "bang_bang"}}, "cannot execute 'bang_bang'"),
    ({"algorithm": {"name": "nosuch", "phases": [{"criterion": "random", "trials": 1}]}}, "Known algorithms:"),
    ({"algorithm": {"name": "random", "phases": [{"criterion": "nosuch", "trials": 1}]}}, "Known criteria:"),
    ({"algorithm": {"name": "random", "phases": [{"criterion": "random", "trials": 1, "bogus": 2}]}}, "algorithm.phases.0.bogus: unknown key"),
    ({"cost": {"weights": {"nosuch": 1.0}}}, "cost.weights.nosuch"),
    ({"cost": {"weights": {"cost": float("nan")}}}, "finite"),
    ({"task": {"name": "synthetic_two_minima", "params": {"nosuch": 1}}}, "task.params.nosuch"),
    ({"task": {"name": "synthetic_two_minima", "params": {"noise_scale": "loud"}}}, "task.params.noise_scale"),
    ({"task": {"name": "synthetic_two_minima", "params": {"noise_scale": float("nan")}}}, "task.params.noise_scale"),
    ({"evaluation": {"kappas": [1.0], "repeats": -1}}, "evaluation.repeats"),
    ({"name": "has space"}, "name"),
])
def test_bad_inputs_name_the_field(tmp_path: Path, changes: dict, expect: str) -> None:
    assert expect in _err(write_config(tmp_path, **changes))


def test_several_problems_are_all_listed(tmp_path: Path) -> None:
    p = write_config(tmp_path, cost={"weights": {"a": 1.0, "b": 2.0}})
    with pytest.raises(ConfigError) as info:
        load_config(p)
    assert len(info.value.problems) == 2 and "2 problem(s)" in info.value.render()


def test_top_level_must_be_mapping(tmp_path: Path) -> None:
    p = tmp_path / "list.yaml"
    p.write_text(yaml.safe_dump([1, 2]))
    assert "mapping" in _err(p)


def test_apply_overrides_leaves_input_unchanged() -> None:
    d = {"a": {"b": 1}}
    assert apply_overrides(d, ["a.b=2"]) == {"a": {"b": 2}} and d == {"a": {"b": 1}}


@pytest.mark.parametrize("phase,field", [
    ({"criterion": "grid", "trials": 4, "points": 0, "repeats": 1}, "algorithm.phases.0.points"),
    ({"criterion": "grid", "trials": 4, "points": 2, "repeats": 0}, "algorithm.phases.0.repeats"),
    ({"criterion": "grid", "trials": 4, "points": 2, "repeats": -2}, "algorithm.phases.0.repeats"),
    ({"criterion": "grid", "trials": 9, "points": 2, "repeats": 1}, "algorithm.phases.0.trials"),
])
def test_algorithm_checks_surface_at_validation(tmp_path: Path, phase: dict, field: str) -> None:
    assert field in _err(write_config(tmp_path, algorithm={"name": "grid", "phases": [phase]}))


def test_unimportable_user_function_is_a_config_error(tmp_path: Path) -> None:
    p = write_config(tmp_path, task={"name": "python", "params": {"function": "no_such_module_xyz:f"}})
    assert "task.params.function" in _err(p)


def test_bad_model_block_is_reported_at_validation(tmp_path: Path) -> None:
    alg = {"name": "vbo", "model": {"kind": "vhgp", "optimizer": "bfgs"},
           "phases": [{"criterion": "random", "trials": 2}]}
    assert "algorithm.model" in _err(write_config(tmp_path, algorithm=alg))


def test_an_override_replaces_a_function_that_does_not_import_before_it_is_checked(tmp_path: Path) -> None:
    """issue 28: the file's own task.params.function is never imported when an override replaces it;
    without the override it still is, and is reported."""
    path = write_config(tmp_path, task={"name": "python", "params": {"function": "no_such_pkg.mod:cost"}})
    assert "cannot import module 'no_such_pkg.mod'" in _err(path)
    cfg = load_config(path, ["task.params.function=userfuncs:flaky"])
    assert cfg.task.params["function"] == "userfuncs:flaky"
    assert "cannot import module 'still_missing'" in _err(path, ("task.params.function=still_missing:fn",))


def test_user_template_takes_function_and_bounds_from_overrides() -> None:
    path = Path(__file__).resolve().parents[1] / "configs" / "user_template.yaml"
    cfg = load_config(path, ["task.params.function=userfuncs:flaky", "policy.bounds={x: [0, 2], y: [0, 1]}"])
    assert cfg.to_dict()["policy"]["bounds"] == {"x": [0.0, 2.0], "y": [0.0, 1.0]}
    assert "cannot import module 'mypackage.mymodule'" in _err(path)
