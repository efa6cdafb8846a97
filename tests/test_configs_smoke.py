"""Every config in configs/ validates and runs end to end on a tiny budget."""

from __future__ import annotations

from pathlib import Path

import pytest

from varisk_cli.config import parse, read_yaml, resolve
from varisk_cli.runner import execute
from varisk_cli.store.run import RunStore

CONFIGS = sorted((Path(__file__).resolve().parent.parent / "configs").glob("*.yaml"))
#: Configs whose task function is a placeholder that the user replaces by an override.
USER_FUNCTION = {"user_template": "userfuncs:bowl2"}


#: Budgets of `python`-task functions that are experiments themselves: the calibration objective
#: measures every fact on 12 + 5 episodes per policy over 4.1 s (19 s a trial, 38 s of the suite);
#: the smoke test needs one episode each (test_calibration.py checks the objective on this budget).
TINY_KWARGS = {"varisk_cli.sim.calibration:objective": {"n_fixed": 1, "n_policy": 1, "horizon": 1.0,
                                                        "lift_poses": 1, "lift_hold": 0.5}}


def tiny(data: dict, out: Path) -> dict:
    """The same experiment with 2-3 trials per phase, a 2-point grid, 2 evaluation rollouts and, for
    a `python` task named in `TINY_KWARGS`, its smallest budget."""
    params = (data.get("task") or {}).get("params") or {}
    if str(params.get("function")) in TINY_KWARGS:
        params["kwargs"] = {**(params.get("kwargs") or {}), **TINY_KWARGS[str(params["function"])]}
    dim = len((data.get("policy") or {}).get("bounds") or {}) or 1
    for ph in data["algorithm"]["phases"]:
        if ph["criterion"] == "grid":
            ph.update(points=2, repeats=1, trials=2**dim)
        else:
            ph["trials"] = min(int(ph["trials"]), 3 if ph["criterion"] == "random" else 2)
    if data["algorithm"].get("name") == "mvbo":
        data["algorithm"]["repeats"] = 2
    ev = data.get("evaluation") or {}
    if ev.get("repeats"):
        ev["repeats"] = 2
    data["output"] = {**(data.get("output") or {}), "dir": str(out)}
    data["executor"] = {"kind": "serial"}
    return data


def test_there_are_configs() -> None:
    assert any(p.name == "quickstart.yaml" for p in CONFIGS)


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_config_runs_on_a_tiny_budget(path: Path, tmp_path: Path) -> None:
    full = resolve(parse(read_yaml(path)), construct=path.stem not in USER_FUNCTION).to_dict()
    if path.stem in USER_FUNCTION:
        full["task"]["params"]["function"] = USER_FUNCTION[path.stem]
    cfg = resolve(parse(tiny(full, tmp_path)))
    res = execute(cfg, tmp_path / cfg.name)
    store = RunStore.open(res.run_dir)
    assert store.n_trials == sum(p.trials for p in cfg.algorithm.phases)
    assert store.attrs["status"] == "complete"
    if cfg.evaluation.kappas:
        assert store.selection_ids()
