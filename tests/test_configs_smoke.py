"""Every config in configs/ validates and runs end to end on a tiny budget."""

from __future__ import annotations

from pathlib import Path

import pytest

from varisk_cli.config import parse, read_yaml, resolve
from varisk_cli.runner import execute
from varisk_cli.store.run import RunStore

CONFIGS = sorted((Path(__file__).resolve().parent.parent / "configs").glob("*.yaml"))


def tiny(data: dict, out: Path) -> dict:
    """The same experiment with 2-3 trials per phase, a 2-point grid and 2 evaluation rollouts."""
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
    full = resolve(parse(read_yaml(path)))
    cfg = resolve(parse(tiny(full.to_dict(), tmp_path)))
    res = execute(cfg, tmp_path / cfg.name)
    store = RunStore.open(res.run_dir)
    assert store.n_trials == sum(p.trials for p in cfg.algorithm.phases)
    assert store.attrs["status"] == "complete"
    if cfg.evaluation.kappas:
        assert store.selection_ids()
