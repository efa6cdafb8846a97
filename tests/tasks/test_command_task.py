"""The `command` task: a simulator in another process, spoken to in JSON lines.

The pendulum wrapped as a command (examples/pendulum_sim.py) gives the trials table of the
in-process noisy pendulum, serial and with two workers; every way a command can fail is an error
row (no cost, stderr kept) and the run completes; bad params are exit-2 errors naming the field.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from varisk_cli.config import load_config
from varisk_cli.executors import make_executor
from varisk_cli.runner import execute
from varisk_cli.store.run import RunStore

from helpers import REPO

SIM = REPO / "examples" / "pendulum_sim.py"


def _pendulum(task: dict[str, Any], out: Path, name: str) -> dict[str, Any]:
    """configs/pendulum_vbo.yaml on a tiny budget (4 random + 2 EI trials, 1 restart, 2 κ × 2)."""
    data = yaml.safe_load((REPO / "configs" / "pendulum_vbo.yaml").read_text())
    data.update(name=name, task=task, output={"dir": str(out)})
    data["algorithm"]["model"]["restarts"] = 1
    data["algorithm"]["phases"][0]["trials"] = 4
    data["algorithm"]["phases"][1]["trials"] = 2
    data["evaluation"] = {"kappas": [0.0, 2.0], "repeats": 2}
    return data


def _load(tmp: Path, data: dict[str, Any]) -> Any:
    path = tmp / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_config(path)


def _table(run: Path) -> dict[str, np.ndarray]:
    t = RunStore.open(run).trials()
    return {k: v for k, v in t.items() if k not in ("wall_time", "shard")}


def _assert_same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if a[k].dtype == object:
            assert list(a[k]) == list(b[k]), k
        else:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_pendulum_as_a_command_gives_the_in_process_trials(tmp_path: Path) -> None:
    out = tmp_path / "results"
    ref_cfg = _load(tmp_path, _pendulum({"name": "noisy_pendulum", "params": {"tau_mean": 4.0, "tau_sd": 0.3}},
                                        out, "inproc"))
    ref = execute(ref_cfg, out / "inproc").run_dir
    command = {"name": "command", "params": {"argv": [sys.executable, str(SIM)], "terms": ["angle", "effort"],
                                             "horizon": 3.5, "timeout": 60}}
    cfg = _load(tmp_path, _pendulum(command, out, "cmd"))
    serial = execute(cfg, out / "serial").run_dir
    ex = make_executor("process", 2)
    try:
        pooled = execute(cfg, out / "pooled", executor=ex).run_dir
    finally:
        ex.close()
    reference = _table(ref)
    assert len(reference["trial"]) == 6 and np.all(np.isfinite(reference["cost"]))
    for run in (serial, pooled):
        _assert_same(reference, _table(run))
        a, b = RunStore.open(ref), RunStore.open(run)
        ea, eb = a.evaluation(a.evaluation_ids()[-1]), b.evaluation(b.evaluation_ids()[-1])
        np.testing.assert_array_equal(ea["costs"], eb["costs"])
        assert b.attrs["status"] == "complete"


FAKE = REPO / "tests" / "fake_sim.py"
#: What each mode of tests/fake_sim.py is recorded as: (an error row?, words in the error).
MODES = {
    "ok": (False, ""), "exit": (True, "exited with status 3; stderr: boom"), "signal": (True, "killed by signal 9"),
    "sleep": (True, "did not finish within 3 s"), "garbage": (True, "not JSON"), "array": (True, "JSON list"),
    "missing": (True, "missing terms ['cost']"), "unknown": (True, "unknown keys ['energy']"),
    "nan": (True, "'cost' is NaN"), "string": (True, "'cost' is \"1.0\""), "big": (False, ""), "failed": (False, ""),
    "bigexit": (True, "status 1; stderr: the last words"),
}


def _fake_run(tmp_path: Path, modes: list[str], **params: Any) -> Any:
    data = {"name": "fake", "seed": 3,
            "task": {"name": "command", "params": {"argv": [sys.executable, str(FAKE), *modes], "timeout": 3.0,
                                                   **params}},
            "policy": {"kind": "scalar", "bounds": {"x": [0.0, 1.0]}},
            "algorithm": {"name": "random", "phases": [{"criterion": "random", "trials": len(modes)}]},
            "output": {"dir": str(tmp_path / "results")}}
    return _load(tmp_path, data)


def test_every_bad_answer_is_an_error_row_and_the_run_completes(tmp_path: Path) -> None:
    import json

    modes = list(MODES)
    cfg = _fake_run(tmp_path, modes, horizon=2.5)
    store = RunStore.open(execute(cfg, tmp_path / "results" / "fake").run_dir)
    assert store.attrs["status"] == "complete" and store.n_trials == len(modes)
    t = store.trials()
    for i, mode in enumerate(modes):
        error_row, words = MODES[mode]
        info = json.loads(t["rollout_info"][i])
        if error_row:
            assert t["failed"][i] and np.isnan(t["cost"][i]) and np.isnan(t["terms"][i]).all(), mode
            assert words in t["error"][i], (mode, t["error"][i])
            if mode == "bigexit":  # the tail is kept, not the megabytes
                assert len(info["stderr"]) == 2000 and info["stderr"].endswith("the last words\n")
            else:
                assert f"fake_sim trial {i} mode {mode}" in info["stderr"], (mode, info)
        else:
            assert np.isfinite(t["cost"][i]) and t["error"][i] == "", (mode, t["error"][i])
            assert bool(t["failed"][i]) == (mode == "failed"), mode
    ok = json.loads(t["rollout_info"][0])
    assert ok == {"mode": "ok", "env_trial": "0", "env_seed": str(int(t["seed"][0])), "cwd": str(Path.cwd()),
                  "horizon": 2.5}
    from varisk_cli.cli.inspect import _summary

    s = _summary(store)
    assert s["errors"] == sum(e for e, _ in MODES.values()) and s["failed_episodes"] == 1


def test_the_cost_comes_from_the_seed(tmp_path: Path) -> None:
    """A deterministic command replays a trial from its stored seed: the same seed, the same cost."""
    import random

    cfg = _fake_run(tmp_path, ["ok"] * 3)
    t = RunStore.open(execute(cfg, tmp_path / "results" / "fake").run_dir).trials()
    for x, seed, cost in zip(t["theta"][:, 0], t["seed"], t["cost"], strict=True):
        assert cost == (x - 0.3) ** 2 + 0.1 * random.Random(int(seed)).gauss(0.0, 1.0)
