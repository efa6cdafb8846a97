"""The `command` task: a simulator in another process, spoken to in JSON lines.

The pendulum wrapped as a command (examples/pendulum_sim.py) gives the trials table of the
in-process noisy pendulum, serial and with two workers; every way a command can fail is an error
row (no cost, stderr kept) and the run completes; bad params are exit-2 errors naming the field.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from varisk_cli.config import load_config
from varisk_cli.executors import make_executor
from varisk_cli.runner import execute
from varisk_cli.store.run import RunStore

from helpers import REPO, assert_same_table, trials_table

SIM = REPO / "examples" / "pendulum_sim.py"


def _pendulum(task: dict[str, Any], out: Path, name: str) -> dict[str, Any]:
    """configs/pendulum_vbo.yaml on a tiny budget (3 random + 2 EI trials, 1 restart, 2 κ × 1)."""
    data = yaml.safe_load((REPO / "configs" / "pendulum_vbo.yaml").read_text())
    data.update(name=name, task=task, output={"dir": str(out)})
    data["algorithm"]["model"]["restarts"] = 1
    data["algorithm"]["phases"][0]["trials"] = 3
    data["algorithm"]["phases"][1]["trials"] = 2
    data["evaluation"] = {"kappas": [0.0, 2.0], "repeats": 1}
    return data


def _load(tmp: Path, data: dict[str, Any]) -> Any:
    path = tmp / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_config(path)


@pytest.mark.slow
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
    reference = trials_table(ref)
    assert len(reference["trial"]) == 5 and np.all(np.isfinite(reference["cost"]))
    for run in (serial, pooled):
        assert_same_table(reference, trials_table(run))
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
    "nan": (True, "'cost' is NaN"), "string": (True, "'cost' is \"1.0\""), "hugeint": (True, "not a finite number"),
    "deep": (True, "not JSON"), "big": (False, ""), "failed": (False, ""),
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
    cfg = _fake_run(tmp_path, ["ok"] * 3)
    store = RunStore.open(execute(cfg, tmp_path / "results" / "fake").run_dir)
    t = store.trials()
    for x, seed, cost in zip(t["theta"][:, 0], t["seed"], t["cost"], strict=True):
        assert cost == (x - 0.3) ** 2 + 0.1 * random.Random(int(seed)).gauss(0.0, 1.0)
    # the simulator's source is in the provenance, so `varisk diff` shows an edited one
    prov = store.provenance()
    assert json.loads(prov["command_files_sha256"]) == {
        sys.executable: hashlib.sha256(Path(sys.executable).read_bytes()).hexdigest(),
        str(FAKE): hashlib.sha256(FAKE.read_bytes()).hexdigest()}
    assert prov["command_cwd"] == str(Path.cwd()) and prov["command_program"] == sys.executable


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (a dead child its new parent has not reaped yet)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def _wait_dead(pids: list[int], seconds: float) -> list[int]:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(map(_alive, pids)):
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


def _pids(folder: Path) -> list[int]:
    return [int(p.name) for p in folder.iterdir()]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups and PR_SET_PDEATHSIG: Linux")
def test_a_timeout_kills_the_whole_process_group_and_leftovers_are_killed(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    pids = tmp_path / "pids"
    pids.mkdir()
    monkeypatch.setenv("FAKE_SIM_PIDS", str(pids))
    cfg = _fake_run(tmp_path, ["spawn", "leave"], timeout=2.0)
    t = RunStore.open(execute(cfg, tmp_path / "results" / "fake").run_dir).trials()
    assert "did not finish within 2 s" in t["error"][0]
    # a helper left running with the command's stdout open neither holds the episode up nor outlives it
    assert t["error"][1] == "" and np.isfinite(t["cost"][1])
    found = _pids(pids)
    assert len(found) == 4
    assert _wait_dead(found, 5.0) == []


def _varisk(*args: str, env: dict[str, str]) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "varisk_cli", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups and PR_SET_PDEATHSIG: Linux")
@pytest.mark.parametrize("workers", [1, 2])
def test_kill_9_of_varisk_run_leaves_no_command_running(tmp_path: Path, workers: int) -> None:
    pids = tmp_path / "pids"
    pids.mkdir()
    _fake_run(tmp_path, ["pid"] * 4, timeout=120.0)
    env = {**os.environ, "FAKE_SIM_PIDS": str(pids)}
    proc = _varisk("run", str(tmp_path / "fake.yaml"), "-q", "--workers", str(workers), env=env)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None and len(_pids(pids)) < workers:
        time.sleep(0.05)
    assert len(_pids(pids)) == workers, "the commands did not start"
    time.sleep(0.2)
    family = _descendants(proc.pid)  # pool workers, commands
    assert set(_pids(pids)) <= set(family)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=10) == -signal.SIGKILL
    assert _wait_dead(family, 10.0) == [], "processes outlived the killed run"


@pytest.mark.parametrize(("params", "field", "words"), [
    ({}, "task.params.argv", "the command to run is missing"),
    ({"argv": []}, "task.params.argv", "missing"),
    ({"argv": "python sim.py"}, "task.params.argv", "must be a list, not one string"),
    ({"argv": ["python", 3]}, "task.params.argv", "valid string"),
    ({"argv": ["no-such-program-for-varisk"]}, "task.params.argv", "not an executable file on PATH"),
    ({"argv": ["./missing_sim.sh"]}, "task.params.argv", "not an executable file relative to"),
    ({"terms": []}, "task.params.terms", "at least one"),
    ({"terms": ["cost", "cost"]}, "task.params.terms", "named twice"),
    ({"terms": ["failed"]}, "task.params.terms", "not a term name"),
    ({"timeout": 0}, "task.params.timeout", "> 0"),
    ({"timeout": -5}, "task.params.timeout", "> 0"),
    ({"timeout": "long"}, "task.params.timeout", "valid number"),
    ({"cwd": "no/such/folder"}, "task.params.cwd", "is not a folder"),
    ({"horizon": float("nan")}, "task.params.horizon", "finite"),
    ({"shell": True}, "task.params.shell", "unknown parameter"),
])
def test_bad_params_are_exit_2_naming_the_field(tmp_path: Path, params: dict[str, Any], field: str, words: str) -> None:
    from typer.testing import CliRunner

    from varisk_cli.cli.app import app

    task_params = {"argv": [sys.executable, str(FAKE)], **params} if params else {}
    data = {"name": "bad", "task": {"name": "command", "params": task_params},
            "policy": {"kind": "scalar", "bounds": {"x": [0.0, 1.0]}},
            "algorithm": {"name": "random", "phases": [{"criterion": "random", "trials": 2}]},
            "output": {"dir": str(tmp_path / "results")}}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    for args in (["validate", str(path)], ["run", str(path), "-q"]):
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 2, res.output
        assert f"{field}:" in res.output and words in res.output and "Traceback" not in res.output, res.output
        assert res.output.count(f"{field}:") == 1, res.output  # one report per problem
    assert not (tmp_path / "results").exists()


def test_an_override_is_checked_too(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from varisk_cli.cli.app import app

    _fake_run(tmp_path, ["ok"])
    res = CliRunner().invoke(app, ["run", str(tmp_path / "fake.yaml"), "task.params.timeout=0", "-q"])
    assert res.exit_code == 2 and "task.params.timeout:" in res.output, res.output
    assert not (tmp_path / "results").exists()


def test_the_command_task_takes_every_policy_kind() -> None:
    from varisk_cli.policies.registry import policy_kinds
    from varisk_cli.tasks.command_task import CommandTask

    assert sorted(CommandTask.policy_kinds) == policy_kinds()


@pytest.mark.slow
def test_batches_on_dask_give_the_serial_trials(tmp_path: Path) -> None:
    """algorithm.batch proposes two trials per decision; the Dask workers run them side by side
    and each command is told its own trial index."""
    from varisk_cli.executors import DaskExecutor

    data = yaml.safe_load(yaml.safe_dump(_fake_run(tmp_path, ["ok"]).to_dict()))
    data["algorithm"] = {"name": "bo", "model": {"kind": "gp", "restarts": 1}, "batch": 2,
                         "phases": [{"criterion": "random", "trials": 2}, {"criterion": "ei", "trials": 4}]}
    cfg = _load(tmp_path, data)
    serial = trials_table(execute(cfg, tmp_path / "serial").run_dir)
    dask = DaskExecutor(2)
    try:
        distributed = trials_table(execute(cfg, tmp_path / "dask", executor=dask).run_dir)
    finally:
        dask.close()
    assert_same_table(serial, distributed)
    assert list(serial["batch_size"][2:]) == [2, 2, 2, 2]
    assert [json.loads(s)["env_trial"] for s in serial["rollout_info"]] == [str(i) for i in range(6)]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups and PR_SET_PDEATHSIG: Linux")
def test_a_second_ctrl_c_stops_a_pool_run_at_once(tmp_path: Path) -> None:
    """Without killing the workers, the pool would first finish every chunk in flight (minutes)."""
    pids = tmp_path / "pids"
    pids.mkdir()
    _fake_run(tmp_path, ["pid"] * 4, timeout=120.0)
    proc = _varisk("run", str(tmp_path / "fake.yaml"), "-q", "--workers", "2", env={**os.environ, "FAKE_SIM_PIDS": str(pids)})
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None and len(_pids(pids)) < 2:
        time.sleep(0.05)
    assert len(_pids(pids)) == 2, "the commands did not start"
    time.sleep(0.2)
    family = _descendants(proc.pid)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=20) == 130
    assert _wait_dead(family, 10.0) == [], "processes outlived the stopped run"
    assert RunStore.open(tmp_path / "results" / "fake").n_trials == 0


def test_varisk_tasks_lists_the_command_task_with_its_params() -> None:
    from typer.testing import CliRunner

    from varisk_cli.cli.app import app

    res = CliRunner().invoke(app, ["tasks", "--json"])
    assert res.exit_code == 0, res.output
    (row,) = [t for t in json.loads(res.output) if t["name"] == "command"]
    assert set(row["params"]) == {"argv", "terms", "timeout", "cwd", "horizon"}
    assert all(p["doc"] for p in row["params"].values())
    assert row["params"]["timeout"]["default"] == "600.0"


def test_direct_rollouts_and_a_command_that_ignores_its_input(tmp_path: Path) -> None:
    """``rollout(theta, rng)`` (no stored seed) sends a seed drawn from the rng: the same generator
    state, the same episode; a command may exit without reading stdin."""
    from varisk_cli.policies.scalar import Scalar
    from varisk_cli.seeding import rng_from_seed
    from varisk_cli.tasks.command_task import CommandParams, CommandTask

    policy = Scalar({"x": (0.0, 1.0)})
    task = CommandTask(CommandParams(argv=(sys.executable, str(FAKE)), cwd=str(tmp_path)), policy)
    a, b = task.rollout(np.array([0.4]), rng_from_seed(5)), task.rollout(np.array([0.4]), rng_from_seed(5))
    assert a.terms == b.terms and a.info["env_trial"] == "" and a.info["cwd"] == str(tmp_path.resolve())
    echo = CommandTask(CommandParams(argv=("sh", "-c", 'echo \'{"cost": 1.5}\''), cwd=str(tmp_path)), policy)
    (r,) = echo.rollout_seeds(np.array([[0.4]]), [1], [0])
    assert r.terms == {"cost": 1.5} and not r.failed
