"""Inputs a user can get wrong (issue 12, items 6-8): each is exit 2 with the field and the fix,
no traceback, nothing on disk changed — and user functions cannot fabricate costs or abort runs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.config import load_config
from varisk_cli.errors import UserError
from varisk_cli.runner import execute, run_dir_for
from varisk_cli.store.run import RunStore

from helpers import write_config

runner = CliRunner()


def _cli(*args: str) -> tuple[int, str]:
    res = runner.invoke(app, list(args))
    return res.exit_code, res.output


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def _refused(folder: Path, needle: str, *args: str) -> None:
    before = _listing(folder)
    code, out = _cli(*args)
    assert code == 2, out
    assert needle in out and "Traceback" not in out, out
    assert _listing(folder) == before


def _python_task(function: str, **params: object) -> dict:
    return {"name": "python", "params": {"function": f"userfuncs:{function}", **params}}


ALIAS_BOMB = "\n".join(["a: &a [x, x, x, x, x, x, x, x, x]"]
                       + [f"{c}: &{c} [{', '.join([f'*{p}'] * 9)}]" for p, c in zip("abcdefgh", "bcdefghi", strict=True)])


@pytest.mark.parametrize(("content", "needle"), [
    (b"\xff\xfe\x00name: x", "not UTF-8 text"),
    (b"\x89HDF\r\n\x1a\n" + b"\x00" * 64, "is an HDF5 file"),
    (ALIAS_BOMB.encode(), "expands to more than"),
    (b"a: &a [*a]", "recursive"),
    (b"name: one\nseed: 1\nname: two\n", "appears twice"),
    (b"task: {name: python, name: synthetic_two_minima}", "task.name: the key appears twice"),
    (b"x: " + b"[" * 5000 + b"]" * 5000, "CONFIG"),
    (b"name: big\n" + b"#" * (1 << 20), "a config is at most"),
])
def test_config_files_that_are_not_configs(tmp_path: Path, content: bytes, needle: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    _refused(tmp_path, needle, "validate", str(path))
    _refused(tmp_path, needle, "run", str(path), "-q")


@pytest.mark.parametrize(("changes", "needle"), [
    ({"policy": {"kind": "scalar", "bounds": {"x": [0.0, 1.0], "y": [0.0, 1.0]}}}, "takes exactly the parameters ['x']"),
    ({"executor": {"kind": "dask", "address": "foo://bar:1"}}, "executor.address"),
    ({"executor": {"kind": "dask", "address": "tcp://host"}}, "executor.address"),
    ({"evaluation": {"kappas": [0.0] * 1001}}, "evaluation.kappas"),
    ({"task": _python_task("quadratic", timeout=-1.0)}, "timeout"),
    ({"task": _python_task("quadratic", terms=["cost", "cost"])}, "twice"),
])
def test_config_values_refused(tmp_path: Path, changes: dict, needle: str) -> None:
    path = write_config(tmp_path, **changes)
    _refused(tmp_path, needle, "validate", str(path))
    _refused(tmp_path, needle, "run", str(path), "-q")


@pytest.mark.parametrize(("override", "needle"), [
    ("seed=100000000000000000000000", "seed"),
    ("policy.bounds.x=[-1e308,1e308]", "span overflows"),
    ("executor.workers=100000", "executor.workers"),
    ("evaluation.repeats=1000000000", "evaluation.repeats"),
    ("output.dir=", "output.dir"),
    ("seed=&a [*a]", "seed: the value a YAML alias refers to a node that contains it"),
])
def test_override_values_refused(tmp_path: Path, override: str, needle: str) -> None:
    path = write_config(tmp_path)
    _refused(tmp_path, needle, "validate", str(path), override)
    _refused(tmp_path, needle, "run", str(path), override, "-q")


def test_a_run_name_too_long_for_a_folder(tmp_path: Path) -> None:
    path = write_config(tmp_path)
    _refused(tmp_path, "name: String should have at most 100 characters", "run", str(path), "name=" + "a" * 300, "-q")


def test_output_dir_that_is_a_file(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("mine")
    path = write_config(tmp_path, output={"dir": str(tmp_path / "afile")})
    _refused(tmp_path, "is a file, not a folder", "run", str(path), "-q")
    path = write_config(tmp_path, output={"dir": str(tmp_path / "afile" / "deeper")})
    _refused(tmp_path, "is a file, not a folder", "run", str(path), "-q")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_output_dir_not_writable(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        path = write_config(tmp_path, output={"dir": str(ro)})
        _refused(tmp_path, "not writable", "run", str(path), "-q")
    finally:
        ro.chmod(0o700)


def test_validate_warns_about_large_budgets(tmp_path: Path) -> None:
    path = write_config(tmp_path, algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 20000}]},
                        evaluation={"kappas": [0.0, 1.0], "repeats": 6000})
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 0
    assert "20000 trials in all" in res.output and "12000 new rollouts" in res.output


def test_kappa_sweeps_are_capped(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    for k in ("0:1:100000000", "0:1:1001", ",".join(["1"] * 1001)):
        _refused(tmp_path, "at most 1000", "reselect", str(run), "--kappa", k)


def test_a_local_centre_outside_the_bounds_is_blamed_on_center(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    _refused(tmp_path, "--center: the centre is not a feasible policy", "reselect", str(run), "--kappa", "1",
             "--local", "--center", "7")
    _refused(tmp_path, "--center: the centre is not a feasible policy", "reselect", str(run), "--kappa", "1",
             "--local", "--center", "7", "--radius", "0.2")


def _run_python(tmp_path: Path, function: str, **params: object) -> RunStore:
    cfg = load_config(write_config(tmp_path, task=_python_task(function, **params),
                                   algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 8}]}))
    try:
        execute(cfg, run_dir_for(cfg))
    except UserError as exc:
        assert "trials failed" in exc.message
    return RunStore.open(run_dir_for(cfg))


@pytest.mark.parametrize("value", ["1.5", True, None, [1.0], {"cost": "2"}, {"cost": False}])
def test_a_user_function_must_return_real_numbers(tmp_path: Path, value: object) -> None:
    store = _run_python(tmp_path, "returns", kwargs={"value": value})
    t = store.trials()
    assert t["failed"].all()
    assert all("expected a number" in e for e in t["error"]), list(t["error"])
    assert store.attrs["status"] == "failed"


def test_a_user_function_returning_numpy_numbers_is_fine(tmp_path: Path) -> None:
    import numpy as np

    store = _run_python(tmp_path, "returns", kwargs={"value": float(np.float32(1.5))})
    assert not store.trials()["failed"].any()


@pytest.mark.parametrize("how", ["exit", "interrupt"])
def test_system_exit_and_keyboard_interrupt_in_user_code_are_failed_trials(tmp_path: Path, how: str) -> None:
    store = _run_python(tmp_path, "exits", kwargs={"how": how})
    t = store.trials()
    high = t["theta"][:, 0] > 0.5
    assert high.any() and (~high).any()
    assert t["failed"][high].all() and not t["failed"][~high].any()
    assert all(("SystemExit" if how == "exit" else "KeyboardInterrupt") in e for e in t["error"][high])
    assert store.attrs["status"] == "complete"


def test_a_user_function_that_never_returns_times_out(tmp_path: Path) -> None:
    store = _run_python(tmp_path, "hangs", timeout=0.2)
    t = store.trials()
    high = t["theta"][:, 0] > 0.5
    assert high.any() and t["failed"][high].all() and not t["failed"][~high].any()
    assert all("did not return within 0.2 s" in e for e in t["error"][high])


def test_the_timeout_also_works_off_the_main_thread() -> None:
    import threading

    from varisk_cli.tasks.python_task import _TimedOut, call_with_timeout

    box: dict[str, object] = {}

    def body() -> None:
        try:
            call_with_timeout(lambda: __import__("time").sleep(5), 0.1)
        except _TimedOut:
            box["timed_out"] = True

    th = threading.Thread(target=body)
    th.start()
    th.join(3)
    assert box == {"timed_out": True}


def test_a_run_whose_every_trial_failed_ends_failed_with_the_first_error(tmp_path: Path) -> None:
    path = write_config(tmp_path, task=_python_task("always_fails"), evaluation={"kappas": [1.0]})
    code, out = _cli("run", str(path), "-q")
    assert code == 2 and "all 6 trials failed" in out and "sensor unplugged" in out, out
    store = RunStore.open(tmp_path / "results" / "t")
    assert store.attrs["status"] == "failed" and "sensor unplugged" in store.attrs["failure"]
    assert store.selection_ids() == []
    assert not (tmp_path / "results" / "t" / ".lock").exists()


def test_the_config_stored_in_a_run_still_loads(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    assert yaml.safe_load(RunStore.open(run).config_yaml)["name"] == "t"
