"""The runner end to end on tiny budgets: storage, resume, refusals, user-task failures, executors."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from varisk_cli.config import load_config
from varisk_cli.errors import UserError
from varisk_cli.executors import ProcessExecutor, SerialExecutor
from varisk_cli.runner import execute, run_dir_for
from varisk_cli.seeding import rng_from_seed
from varisk_cli.store.run import RunStore
from varisk_cli.store.schema import SCHEMA_VERSION

from helpers import assert_same_table, trials_table, write_config


def test_run_stores_every_rollout_readable_with_plain_h5py(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    res = execute(cfg, run_dir_for(cfg))
    assert res.n_trials == 6
    with h5py.File(res.run_dir / "run.h5", "r") as f:
        assert f.attrs["schema"] == "varisk-run" and f.attrs["schema_version"] == SCHEMA_VERSION
        assert f.attrs["status"] == "complete" and "git_commit" in json.loads(f.attrs["provenance"])
        assert f["trials/theta"].shape == (6, 1) and list(f["trials/terms"].attrs["names"]) == ["cost"]
        assert sorted(f["rollouts"], key=int) == [str(i) for i in range(6)]
        eps = f["rollouts/3/noise"][()]
        seed = int(f["trials/seed"][3])
        x = float(f["trials/theta"][3, 0])
        cost = float(f["trials/cost"][3])
    # the stored seed replays the rollout exactly
    assert eps[0] == rng_from_seed(seed).standard_normal()
    from varisk_cli.tasks.synthetic import SyntheticTwoMinima
    m, s = SyntheticTwoMinima.mean_fn(np.array([x]))[0], SyntheticTwoMinima.sd_fn(np.array([x]))[0]
    assert cost == pytest.approx(m + s * eps[0])


def test_same_seed_same_table_and_different_seed_differs(tmp_path: Path) -> None:
    a = load_config(write_config(tmp_path, name="a"))
    b = load_config(write_config(tmp_path, name="b"))
    c = load_config(write_config(tmp_path, name="c", seed=2))
    ra, rb, rc = (execute(x, run_dir_for(x)).run_dir for x in (a, b, c))
    assert_same_table(trials_table(ra), trials_table(rb))
    assert not np.array_equal(trials_table(ra)["theta"], trials_table(rc)["theta"])


def test_existing_run_is_never_overwritten_without_force(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    before = (run / "run.h5").read_bytes()
    with pytest.raises(UserError, match="--resume to continue it, --force to replace it"):
        execute(cfg, run)
    assert (run / "run.h5").read_bytes() == before
    execute(cfg, run, force=True)
    assert RunStore.open(run).n_trials == 6


def test_force_refuses_a_folder_that_is_not_a_run(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    target = tmp_path / "precious"
    target.mkdir()
    (target / "thesis.tex").write_text("keep me")
    with pytest.raises(UserError, match="not a varisk run"):
        execute(cfg, target, force=True)
    assert (target / "thesis.tex").read_text() == "keep me"


def test_resume_with_a_different_config_is_refused(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    other = load_config(write_config(tmp_path), ["seed=5"])
    with pytest.raises(UserError, match="first difference: seed"):
        execute(other, run, resume=True)


def test_resume_of_a_complete_run_changes_nothing(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    before = trials_table(run)
    execute(cfg, run, resume=True)
    assert_same_table(before, trials_table(run))


def test_resume_after_losing_the_last_shards_gives_the_same_table(tmp_path: Path) -> None:
    phases = [{"criterion": "random", "trials": 7}, {"criterion": "random", "trials": 5}]
    cfg = load_config(write_config(tmp_path, algorithm={"name": "random", "phases": phases},
                                   output={"dir": str(tmp_path / "results"), "shard_size": 2}))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    full = trials_table(run)
    shards = sorted((run / "shards").glob("shard_*.h5"))
    for p in shards[3:]:  # a crash in the middle of the first phase's batch
        p.unlink()
    (run / "shards" / "shard_000009.h5.tmp").write_bytes(b"half-written")
    n, notes = RunStore.open(run).rebuild_index()  # deleted last shards: said, then run again (issue 26)
    assert n == 6 and len(notes) == 1 and "the shards hold 6" in notes[0] and "trials 6 to 11 will be run again" in notes[0]
    execute(cfg, run, resume=True)
    assert_same_table(full, trials_table(run))
    assert not list((run / "shards").glob("*.tmp"))


def test_python_task_failures_are_stored_and_the_run_goes_on(tmp_path: Path) -> None:
    cfg = load_config(write_config(
        tmp_path, task={"name": "python", "params": {"function": "userfuncs:flaky"}},
        algorithm={"name": "grid", "phases": [{"criterion": "grid", "trials": 10, "points": 10, "repeats": 1}]}))
    run = execute(cfg, run_dir_for(cfg)).run_dir
    t = RunStore.open(run).trials()
    x = t["theta"][:, 0]
    raised = x > 0.7
    nan = x < 0.2
    assert t["failed"][raised | nan].all() and not t["failed"][~(raised | nan)].any()
    assert all("the rig tipped over" in e for e in t["error"][raised])
    assert all("NaN" in e for e in t["error"][nan])
    assert np.isnan(t["cost"][raised]).all()


def test_python_task_with_several_terms_and_weights(tmp_path: Path) -> None:
    cfg = load_config(write_config(
        tmp_path, task={"name": "python", "params": {"function": "userfuncs:quadratic", "terms": ["cost", "energy"]}},
        cost={"weights": {"cost": 1.0, "energy": 0.5}}))
    store = RunStore.open(execute(cfg, run_dir_for(cfg)).run_dir)
    h = store.history()
    np.testing.assert_allclose(h.cost, h.terms @ np.array([1.0, 0.5]))
    np.testing.assert_allclose(store.history(weights={"cost": 1.0, "energy": 0.0}).cost, h.terms[:, 0])


def test_unknown_user_function_is_a_user_error_and_nothing_is_written(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="no callable 'nosuch'"):
        load_config(write_config(tmp_path, task={"name": "python", "params": {"function": "userfuncs:nosuch"}}))
    assert not (tmp_path / "results").exists()


def test_an_unreachable_dask_scheduler_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from varisk_cli import executors

    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 0.5)  # the refusal, not the 10 s wait, is under test
    cfg = load_config(write_config(tmp_path), ["executor.kind=dask", "executor.address=tcp://127.0.0.1:9"])
    with pytest.raises(UserError, match="cannot reach a Dask scheduler"):
        execute(cfg, run_dir_for(cfg))
    assert not run_dir_for(cfg).exists()


@pytest.mark.slow
def test_serial_process_and_dask_give_identical_tables(tmp_path: Path) -> None:
    base = load_config(write_config(tmp_path, name="s"), ["algorithm.phases.0.trials=9"])
    r_serial = execute(base, tmp_path / "serial", executor=SerialExecutor()).run_dir
    pool = ProcessExecutor(2)
    try:
        r_pool = execute(base, tmp_path / "pool", executor=pool).run_dir
    finally:
        pool.close()
    from varisk_cli.executors import DaskExecutor

    dask = DaskExecutor(2)
    try:
        r_dask = execute(base, tmp_path / "dask", executor=dask).run_dir
    finally:
        dask.close()
    assert_same_table(trials_table(r_serial), trials_table(r_pool))
    assert_same_table(trials_table(r_serial), trials_table(r_dask))


def test_evaluation_spread_reaches_the_end_of_run_selection(tmp_path: Path) -> None:
    """`evaluation.spread: supported` (configs/user_template.yaml) is the spread of the stored end-of-run
    selection; the default stores none (the thesis' total), as before."""
    path = write_config(tmp_path, evaluation={"kappas": [-2.0, 2.0], "spread": "supported"},
                        algorithm={"name": "vbo", "model": {"kind": "gp", "restarts": 1}, "starts": 3,
                                   "phases": [{"criterion": "random", "trials": 6}]})
    store = RunStore.open(execute(load_config(path), tmp_path / "sup").run_dir)
    sel = store.selection(store.selection_ids()[0])
    assert json.loads(sel["criterion_options"]) == {"spread": "supported"}
    plain = RunStore.open(execute(load_config(path, ["evaluation.spread=total"]), tmp_path / "tot").run_dir)
    assert json.loads(plain.selection(plain.selection_ids()[0])["criterion_options"]) == {}
