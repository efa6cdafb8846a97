"""Batch proposals (issue 15): q = 1 is today's run bit for bit, the fantasy model is Gaussian
conditioning, batches are what their rule says, bad batch sizes exit 2, resume mid-batch and
every executor give the table of an uninterrupted serial run."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from algo_harness import drive, phases
from typer.testing import CliRunner

from varisk_cli.algorithms.fantasies import MIN_SEPARATION, Fantasised
from varisk_cli.algorithms.registry import get_algorithm_class
from varisk_cli.cli.app import app
from varisk_cli.config import load_config
from varisk_cli.models import make_model
from varisk_cli.models.gp import GP
from varisk_cli.models.kernels import se
from varisk_cli.policies.scalar import Scalar
from varisk_cli.runner import execute
from varisk_cli.store.run import RunStore

from helpers import assert_same_table, trials_table, write_config

HERE = Path(__file__).parent


def _golden_module() -> Any:
    spec = importlib.util.spec_from_file_location("make_q1_golden", HERE / "make_q1_golden.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


GOLDEN = _golden_module()


def _close(got: Any, want: Any, rtol: float = 1e-5) -> bool:
    """Same structure and strings; numbers equal to ``rtol`` (NaN == NaN); JSON in strings is read."""
    if isinstance(want, str) and want.startswith("{") and isinstance(got, str):
        return _close(json.loads(got), json.loads(want), rtol)
    if isinstance(want, dict):
        return isinstance(got, dict) and got.keys() == want.keys() and all(_close(got[k], want[k], rtol) for k in want)
    if isinstance(want, list):
        return isinstance(got, list) and len(got) == len(want) and all(_close(g, w, rtol) for g, w in zip(got, want, strict=True))
    if isinstance(want, (int, float)) and not isinstance(want, bool):
        return isinstance(got, (int, float)) and bool(np.isclose(got, want, rtol=rtol, atol=1e-9, equal_nan=True))
    return bool(got == want)


@pytest.mark.parametrize("case", sorted(GOLDEN.CASES))
def test_q1_reproduces_the_tables_from_before_batching(tmp_path: Path, case: str) -> None:
    """Tables recorded at commit 65caab0 (before `batch` existed). The default and an explicit
    ``algorithm.batch=1`` must give the same table bit for bit, and that table must be the recorded
    one. Against the recording the floats are compared to 1e-5: the optimisers inside stop at a
    tolerance, so another BLAS or CPU (the recording's Intel against an AMD EPYC) moves the
    proposals by ~1e-7; a change of the proposal logic moves them by far more."""
    golden = json.loads((HERE / "data" / "q1_golden.json").read_text())[case]
    tables = []
    for extra in ((), ("algorithm.batch=1",)):
        (tmp_path / f"x{len(extra)}").mkdir()
        got = GOLDEN.run_case(tmp_path / f"x{len(extra)}", case, GOLDEN.CASES[case], extra)
        assert got.keys() == golden.keys()
        for k in golden:
            assert _close(got[k], golden[k]), (case, extra, k, got[k], golden[k])
        tables.append(got)
    for k in golden:
        assert json.dumps(tables[0][k]) == json.dumps(tables[1][k]), (case, k)  # NaN == NaN, exact floats


def _data(seed: int = 0, n: int = 12, d: int = 2) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, d))
    y = np.sin(4 * X[:, 0]) + X[:, 1] ** 2 + (0.05 + 0.3 * X[:, 0]) * rng.standard_normal(n)
    return X, y


@pytest.mark.parametrize("lie", ["mean", "max"])
def test_fantasised_gp_is_the_gp_refitted_on_the_lies_with_its_hyperparameters(lie: str) -> None:
    X, y = _data()
    gp = make_model("gp", restarts=2, random_state=np.random.default_rng(1)).fit(X, y)
    assert isinstance(gp, GP)
    F = np.array([[0.3, 0.6], [0.8, 0.1]])
    fant = Fantasised(gp, F, lie)
    lies = gp.moments(F).a if lie == "mean" else np.full(2, y.max())
    # the GP with the same hyperparameters, constant mean and standardisation, on data + lies
    Xa, za = np.vstack([X, F]), gp.std_.transform(np.concatenate([y, lies]))
    K = se(Xa, None, gp.log_sf_, gp.log_ls_) + (np.exp(2 * gp.log_sn_) + gp.jitter_) * np.eye(len(Xa))
    Q = np.random.default_rng(2).uniform(size=(30, 2))
    Ks = se(Q, Xa, gp.log_sf_, gp.log_ls_)
    sd = gp.std_.sd_
    ref_a = (gp.mean_s_ + Ks @ np.linalg.solve(K, za - gp.mean_s_)) * sd + gp.std_.mean_
    ref_c2 = (np.exp(2 * gp.log_sf_) - np.einsum("ij,ji->i", Ks, np.linalg.solve(K, Ks.T))) * sd**2
    m = fant.moments(Q)
    np.testing.assert_allclose(m.a, ref_a, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(m.c2, ref_c2, rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(m.mu, gp.moments(Q).mu)


@pytest.mark.parametrize("kind", ["gp", "vhgp"])
def test_fantasised_gradients_match_finite_differences(kind: str) -> None:
    X, y = _data(3, n=15)
    model = make_model(kind, restarts=2, random_state=np.random.default_rng(0)).fit(X, y)
    fant = Fantasised(model, np.array([[0.4, 0.5], [0.45, 0.55], [0.9, 0.2]]), "max")
    Q = np.random.default_rng(4).uniform(size=(6, 2))
    m = fant.moments(Q, grad=True)
    assert m.da is not None and m.dc2 is not None
    h = 1e-6
    for d in range(2):
        e = np.zeros(2)
        e[d] = h
        up, dn = fant.moments(Q + e), fant.moments(Q - e)
        np.testing.assert_allclose(m.da[:, d], (up.a - dn.a) / (2 * h), rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(m.dc2[:, d], (up.c2 - dn.c2) / (2 * h), rtol=1e-4, atol=1e-6)
    # conditioning never raises the latent variance, and shrinks it at the pending points
    base = model.moments(Q)
    assert np.all(m.c2 <= base.c2 + 1e-12)
    assert np.all(fant.moments(fant.F).c2 < model.moments(fant.F).c2)


def _two_minima(theta: np.ndarray, rng: np.random.Generator) -> float:
    x = float(theta[0])
    mean = 1.0 - 0.8 * np.exp(-((x - 0.25) / 0.08) ** 2) - 0.8 * np.exp(-((x - 0.75) / 0.08) ** 2)
    return float(mean + (0.03 if x < 0.5 else 0.3) * rng.standard_normal())


def _alg(name: str, specs: list[tuple[str, int, dict]], **settings: Any) -> Any:
    policy = Scalar({"x": (0.0, 1.0)})
    return get_algorithm_class(name)(policy, {"model": {"kind": "gp", "restarts": 2}, **settings}, phases(*specs))


def test_vbo_batches_have_q_members_from_one_fit_and_member_zero_is_the_q1_proposal() -> None:
    specs = [("random", 6, {}), ("ei", 6, {"epsilon": 0.0, "xi": 0.1})]
    # n_max = 6, as the runner's (the trials left in the phase): the random phase comes at once
    _, p1, _ = drive(_alg("vbo", specs, starts=8), _two_minima, seed=5, batch=6)
    _, p3, _ = drive(_alg("vbo", specs, starts=8, batch=3), _two_minima, seed=5, batch=6, stop_after=9)
    batch = p3[6:9]
    assert [p.info["batch_member"] for p in batch] == [0, 1, 2]
    np.testing.assert_array_equal(batch[0].theta, p1[6].theta)  # same history, same rng children
    xs = [float(p.theta[0]) for p in batch]
    assert len({round(x, 6) for x in xs}) == 3, xs  # EI falls near a pending point: no repeats
    assert {p.info["n_data"] for p in batch} == {6}  # one fit of the 6 trials before the decision


def test_cb_with_the_believer_repeats_its_pick_which_is_replaced_and_the_liar_spreads_the_batch() -> None:
    """Documented behaviour: under lie `mean` CB(κ = 0) is the unchanged mean, so every member's
    optimum is the first member's minimum again: each repeat is rejected (``info.repeat_rejected``)
    and the best optimum `MIN_SEPARATION` away taken — distinct, but in the same basin. The
    constant liar (`max`, the default) raises the mean near pending points and spreads the batch."""
    specs = [("random", 8, {}), ("cb", 3, {"kappa": 0.0})]
    out, props = {}, {}
    for lie in ("mean", "max"):
        _, props[lie], _ = drive(_alg("vbo", specs, starts=8, batch=3, batch_lie=lie), _two_minima, seed=2, batch=3)
        out[lie] = np.array([float(p.theta[0]) for p in props[lie][8:]])
    member0 = out["mean"][0]
    for p in props["mean"][9:]:
        assert abs(p.info["repeat_rejected"][0] - member0) < MIN_SEPARATION, p.info  # the believer repeated
    assert np.ptp(out["mean"]) < 0.05, out  # ... and the replacements stay beside the pick
    assert min(abs(a - b) for i, a in enumerate(out["mean"]) for b in out["mean"][:i]) >= MIN_SEPARATION - 1e-9
    assert np.ptp(out["max"]) > 0.02, out
    assert not any("repeat_rejected" in p.info for p in props["max"][8:])


@pytest.mark.parametrize("lie", [None, "mean"])
def test_ei_batch_members_are_distinct_under_the_default_and_the_believer(lie: str | None) -> None:
    """No θ twice within a batch of EI members on a noisy model (VHGP), with the default lie and
    with `mean`: the kriging believer shrinks only c*², which EI on v*² = c*² + e^g barely feels,
    and before the distinct-member rule it handed out the same θ in most q = 4 batches."""
    specs = [("random", 8, {}), ("ei", 8, {"epsilon": 0.0, "xi": 1.0})]
    extra = {} if lie is None else {"batch_lie": lie}
    alg = get_algorithm_class("vbo")(Scalar({"x": (0.0, 1.0)}),
                                     {"model": {"kind": "vhgp", "restarts": 1}, "starts": 4, "batch": 4, **extra},
                                     phases(*specs))
    _, props, _ = drive(alg, _two_minima, seed=1, batch=4)
    assert lie is not None or props[8].info["batch_lie"] == "max"
    for d in (8, 12):
        xs = np.array([float(p.theta[0]) for p in props[d:d + 4]])
        gaps = [abs(a - b) for i, a in enumerate(xs) for b in xs[:i]]
        assert min(gaps) >= MIN_SEPARATION - 1e-9, xs


def test_rssgd_batch_update_is_the_average_of_its_members_terms() -> None:
    alg = _alg("rssgd", [("rssgd", 8, {})], batch=4, sigma=0.1, kappa=0.5, min_neighbors=100)
    hist, props, _ = drive(alg, _two_minima, seed=3, batch=4)
    first, second = props[:4], props[4:]
    assert {p.info["batch"] for p in first} == {0} and {p.info["batch"] for p in second} == {4}
    assert all(p.info["center"] == first[0].info["center"] for p in first)
    # the second batch's centre: the global-baseline update (κ term 0) averaged over the first four
    c0 = np.array(first[0].info["center"])
    y = hist.cost[:4]
    j_tilde, r_tilde = y.mean(), y.std()
    step = float(np.clip(0.5 / r_tilde, 0.01, 0.5))
    z = hist.theta[:4] - c0  # unit box = physical box here
    expect = np.clip(c0 - step * np.mean((y - j_tilde)[:, None] * z, axis=0), 0.0, 1.0)
    np.testing.assert_allclose(second[0].info["center"], expect, rtol=1e-12)


runner = CliRunner()


@pytest.mark.parametrize(("algorithm", "needle"), [
    ({"name": "vbo", "batch": 0, "phases": [{"criterion": "random", "trials": 3}, {"criterion": "ei", "trials": 4}]},
     "batch size q of at least 1"),
    ({"name": "bo", "batch": 5, "phases": [{"criterion": "random", "trials": 3}, {"criterion": "ei", "trials": 4}]},
     "batch 5 is larger than phase 1 (ei), which has 4 trials"),
    ({"name": "rssgd", "batch": 9, "phases": [{"criterion": "rssgd", "trials": 8}]}, "larger than phase 0"),
    ({"name": "vbo", "batch": 2.5, "phases": [{"criterion": "ei", "trials": 4}]}, "whole number"),
    ({"name": "random", "batch": 2, "phases": [{"criterion": "random", "trials": 4}]}, "together already"),
    ({"name": "grid", "batch": 2, "phases": [{"criterion": "grid", "trials": 4, "points": 4}]}, "together already"),
    ({"name": "cmaes", "batch": 2, "phases": [{"criterion": "cmaes", "trials": 4}]}, "popsize"),
    ({"name": "mvbo", "batch": 2, "phases": [{"criterion": "mvbo", "trials": 10}]}, "repeats"),
    ({"name": "vbo", "batch": 2, "batch_lie": "min", "phases": [{"criterion": "ei", "trials": 4}]}, "batch_lie"),
])
def test_bad_batch_sizes_exit_2_naming_the_field(tmp_path: Path, algorithm: dict, needle: str) -> None:
    path = write_config(tmp_path, algorithm=algorithm)
    for args in (["validate", str(path)], ["run", str(path), "-q"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 2, res.output
        assert "algorithm.batch" in res.output and needle in res.output, res.output
        assert "Traceback" not in res.output
    assert not (tmp_path / "results").exists()


def _batch_config(tmp: Path, name: str = "b", **output: Any) -> Any:
    return load_config(write_config(
        tmp, name=name, seed=7,
        algorithm={"name": "vbo", "model": {"kind": "gp", "restarts": 2}, "starts": 6, "batch": 4,
                   "phases": [{"criterion": "random", "trials": 4}, {"criterion": "ei", "trials": 8, "epsilon": 0.25},
                              {"criterion": "rcb", "trials": 4}]},
        output={"dir": str(tmp / "results"), **output}))




def test_a_run_cut_inside_a_batch_resumes_to_the_uninterrupted_table(tmp_path: Path) -> None:
    cfg = _batch_config(tmp_path, shard_size=2)  # a batch of 4 fills two shards
    run = execute(cfg, tmp_path / "full").run_dir
    full = trials_table(run)
    assert list(full["batch_size"]) == [4] * 16 and list(full["decision"][4:8]) == [4] * 4
    shards = sorted((run / "shards").glob("shard_*.h5"))
    for p in shards[3:]:  # as a kill after the first half of the ei phase's first batch leaves it
        p.unlink()
    (run / "shards" / "shard_000003.h5.tmp").write_bytes(b"half-written")
    n, notes = RunStore.open(run).rebuild_index()  # the full run's index still links the lost shards
    assert (n, notes) == (6, ["run.h5 indexed 16 trials but the shards hold 6: a shard file is missing; "
                              "trials 6 to 15 will be run again"])
    execute(cfg, run, resume=True)
    assert_same_table(full, trials_table(run))


@pytest.mark.slow
def test_serial_process_and_dask_give_identical_tables_for_q4(tmp_path: Path) -> None:
    from varisk_cli.executors import DaskExecutor, ProcessExecutor, SerialExecutor

    cfg = _batch_config(tmp_path)
    tables = {"serial": trials_table(execute(cfg, tmp_path / "serial", executor=SerialExecutor()).run_dir)}
    for name, make in (("process", lambda: ProcessExecutor(2)), ("dask", lambda: DaskExecutor(2))):
        ex = make()
        try:
            tables[name] = trials_table(execute(cfg, tmp_path / name, executor=ex).run_dir)
        finally:
            ex.close()
    assert list(tables["serial"]["batch_size"][4:]) == [4] * 12
    assert_same_table(tables["serial"], tables["process"])
    assert_same_table(tables["serial"], tables["dask"])


@pytest.mark.slow
def test_a_scheduler_whose_workers_cannot_build_the_task_is_refused_before_anything_runs() -> None:
    from distributed import LocalCluster

    from varisk_cli.errors import UserError
    from varisk_cli.executors import DaskExecutor
    from varisk_cli.factory import TaskSpec

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    try:
        ex = DaskExecutor(1, cluster.scheduler_address)  # as `--address`: the workers are not ours
        try:
            good = TaskSpec("synthetic_two_minima", "{}", json.dumps({"kind": "scalar", "bounds": {"x": [0, 1]}}))
            ex.check(good)
            bad = TaskSpec("python", json.dumps({"function": "no_such_module_15:f", "terms": ["cost"]}),
                           json.dumps({"kind": "scalar", "bounds": {"x": [0, 1]}}))
            with pytest.raises(UserError, match="cannot build the task: cannot import module 'no_such_module_15'"):
                ex.check(bad)
        finally:
            ex.close()
    finally:
        cluster.close()


def test_extending_a_batched_run_equals_the_larger_budget_and_a_cut_batch_is_refused(tmp_path: Path) -> None:
    from varisk_cli.errors import UserError

    cfg = _batch_config(tmp_path)  # last phase rcb: 4 trials, batch 4
    ext = execute(cfg, tmp_path / "ext").run_dir
    bigger = load_config(write_config(tmp_path, name="b2", seed=7, algorithm={
        **cfg.to_dict()["algorithm"], "phases": [*cfg.to_dict()["algorithm"]["phases"][:2],
                                                 {**cfg.to_dict()["algorithm"]["phases"][2], "trials": 10}]},
        output={"dir": str(tmp_path / "results")}), ["name=b"])
    execute(bigger, ext, resume=True)
    assert_same_table(trials_table(execute(bigger, tmp_path / "ref").run_dir), trials_table(ext))
    even_bigger = load_config(write_config(tmp_path, name="b3", seed=7, algorithm={
        **bigger.to_dict()["algorithm"], "phases": [*bigger.to_dict()["algorithm"]["phases"][:2],
                                                    {**bigger.to_dict()["algorithm"]["phases"][2], "trials": 12}]},
        output={"dir": str(tmp_path / "results")}), ["name=b"])
    with pytest.raises(UserError, match=r"end inside a batch of algorithm\.batch=4"):
        execute(even_bigger, ext, resume=True)  # 10 trials ended on a cut batch of 2


@pytest.mark.slow
def test_sigkill_inside_a_batch_then_resume_gives_the_uninterrupted_table(tmp_path: Path) -> None:
    """A real `varisk run` killed once the store holds part of a batch (shards of 2, batches of 4)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from helpers import TESTS

    def config(folder: Path) -> Path:
        return write_config(folder, name="kb", seed=5,
                            task={"name": "python", "params": {"function": "userfuncs:quadratic",
                                                               "terms": ["cost", "energy"], "kwargs": {"sleep": 0.2}}},
                            algorithm={"name": "vbo", "model": {"kind": "gp", "restarts": 2}, "starts": 6, "batch": 4,
                                       "phases": [{"criterion": "random", "trials": 4},
                                                  {"criterion": "ei", "trials": 8, "epsilon": 0.0}]},
                            output={"dir": str(folder / "results"), "shard_size": 2})

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}

    def varisk(*args: str) -> subprocess.Popen[bytes]:
        return subprocess.Popen([sys.executable, "-m", "varisk_cli", *args], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)

    (tmp_path / "ref").mkdir()
    assert varisk("run", str(config(tmp_path / "ref")), "-q").wait(timeout=300) == 0
    reference = trials_table(tmp_path / "ref" / "results" / "kb")
    (tmp_path / "kill").mkdir()
    cfg = config(tmp_path / "kill")
    run = tmp_path / "kill" / "results" / "kb"
    proc = varisk("run", str(cfg), "-q")
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:  # shards 0-1: random phase; 2: first half of a batch
        if len(list((run / "shards").glob("shard_*.h5"))) >= 3:
            break
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "the run finished before it could be killed"
    recovered, _ = RunStore.open(run).rebuild_index()
    print(f"killed with {recovered} trials stored (a batch of 4 starts at 4 and at 8)")
    assert 4 < recovered < 12  # inside the ei phase; 6 when the kill lands in the first batch (0.4 s a shard)
    assert varisk("run", str(cfg), "-q", "--resume").wait(timeout=300) == 0
    assert_same_table(reference, trials_table(run))
