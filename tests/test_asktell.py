"""`varisk ask` / `varisk tell` (issue 23): an external run driven from outside equals the in-process
run of the same function, config and seed; pending trials, tell's checks, abandon, series,
evaluation rollouts, and the commands that read or refuse an external run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from varisk_cli.api import external_run, open_run
from varisk_cli.cli.app import app
from varisk_cli.config import load_config
from varisk_cli.errors import UserError
from varisk_cli.runner import execute
from varisk_cli.seeding import rng_from_seed
from varisk_cli.store.run import RunStore

import userfuncs
from helpers import TESTS, assert_same_table, trials_table, write_config

runner = CliRunner()
TERMS = ["cost", "energy"]


def _config(folder: Path, *, task: str = "external", name: str = "ext", algorithm: dict[str, Any] | None = None,
            evaluation: dict[str, Any] | None = None, params: dict[str, Any] | None = None,
            output: dict[str, Any] | None = None) -> Path:
    if task == "external":
        t: dict[str, Any] = {"name": "external", "params": {"terms": TERMS, **(params or {})}}
    else:
        t = {"name": "python", "params": {"function": "userfuncs:quadratic", "terms": TERMS}}
    return write_config(
        folder, name=name, seed=3, task=t,
        algorithm=algorithm or {"name": "bo", "model": {"kind": "gp", "restarts": 1}, "starts": 4,
                                "phases": [{"criterion": "random", "trials": 3}, {"criterion": "ei", "trials": 2}]},
        evaluation=evaluation if evaluation is not None else {"kappas": [0.0, 2.0], "repeats": 1},
        output={"dir": str(folder / "results"), **(output or {})},
    )


def _answer(t: dict[str, Any]) -> dict[str, float]:
    """What the robot reports: the python task's function with the trial's own seed."""
    return dict(userfuncs.quadratic(t["theta"], rng_from_seed(t["seed"])))


def _drive(run: Any) -> None:
    while trials := run.ask():
        run.tell(trials[0]["trial"], terms=_answer(trials[0]))


def _invoke(*args: str) -> tuple[int, str]:
    res = runner.invoke(app, list(args))
    return res.exit_code, res.output


SMALL = {"name": "bo", "model": {"kind": "gp", "restarts": 1}, "starts": 4,
         "phases": [{"criterion": "random", "trials": 2}, {"criterion": "ei", "trials": 2}]}


@pytest.mark.slow
def test_a_shell_loop_gives_the_trials_table_of_the_python_task(tmp_path: Path) -> None:
    cfg = _config(tmp_path, algorithm=SMALL, evaluation={"kappas": [2.0], "repeats": 1})
    script = tmp_path / "robot.py"
    script.write_text("import json, sys\nimport numpy as np\nimport userfuncs\n"
                      "t = json.loads(sys.stdin.read())\n"
                      "out = userfuncs.quadratic(t['theta'], np.random.default_rng(np.random.SeedSequence(t['seed'])))\n"
                      "print(' '.join(f'--term {k}={v!r}' for k, v in out.items()))\n")
    loop = tmp_path / "loop.sh"
    loop.write_text(f"""set -e
varisk ask {cfg} --json > /dev/null
run={tmp_path}/results/ext
while true; do
  trial=$(varisk ask "$run" --json)
  case "$trial" in *'"status": "complete"'*) echo "$trial"; break;; esac
  id=$(echo "$trial" | python -c 'import json, sys; print(json.load(sys.stdin)["trial"])')
  varisk tell "$run" "$id" $(echo "$trial" | python {script}) > /dev/null
done
""")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    out = subprocess.run(["bash", str(loop)], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"status": "complete"}

    py_dir = tmp_path / "py"
    py_dir.mkdir()
    execute(load_config(_config(py_dir, task="python", name="py", algorithm=SMALL,
                                 evaluation={"kappas": [2.0], "repeats": 1})), py_dir / "results" / "py")
    ext, py = RunStore.open(tmp_path / "results" / "ext"), RunStore.open(py_dir / "results" / "py")
    assert_same_table(trials_table(ext.dir), trials_table(py.dir))
    assert ext.attrs["status"] == "complete" and ext.end_steps() == py.end_steps()
    for sid in py.selection_ids():  # the end-of-run picks and their evaluation are the same too
        np.testing.assert_array_equal(ext.selection(sid)["theta"], py.selection(sid)["theta"])
    np.testing.assert_array_equal(ext.evaluation(0)["costs"], py.evaluation(0)["costs"])
    np.testing.assert_array_equal(ext.evaluation(0)["seeds"], py.evaluation(0)["seeds"])
    with h5py.File(ext.dir / "run.h5", "r") as f:  # plain h5py reads it: no trial is pending any more
        assert f.attrs["status"] == "complete" and len(f["pending"]) == 0 and f["trials/cost"].shape == (4,)


def test_ask_is_idempotent_and_n_hands_out_a_batch(tmp_path: Path) -> None:
    run = external_run(_config(tmp_path))
    assert run.attrs["status"] == "waiting"
    first = run.ask()
    assert [t["trial"] for t in first] == [0] and first[0]["kind"] == "learning" and first[0]["status"] == "pending"
    assert run.ask() == first  # a script that crashed after ask asks again
    three = run.ask(n=3)
    assert [t["trial"] for t in three] == [0, 1, 2] and three[0] == first[0]
    for t in three:
        run.tell(t["trial"], terms=_answer(t))
    # a batch of 2 ei trials at once (bo's fantasies), though the config's batch is 1
    batch = run.ask(n=2)
    assert [t["criterion"] for t in batch] == ["ei", "ei"]
    store = RunStore.open(run.path)
    assert store.pending(3)["batch_size"] == 2
    assert [json.loads(store.pending(i)["info"])["batch_member"] for i in (3, 4)] == [0, 1]
    run.tell(4, terms=_answer(batch[1]))  # told out of order: waits for trial 3 to reach the table
    assert open_run(run.path).store.n_trials == 3
    run.tell(3, terms=_answer(batch[0]))
    assert open_run(run.path).store.n_trials == 5


def test_pending_trials_are_fantasies_of_a_later_decision(tmp_path: Path) -> None:
    run = external_run(_config(tmp_path))
    _drive_learning(run, 3)
    (a,) = run.ask()
    (a2, b) = run.ask(n=2)  # trial 3 stays pending; trial 4 is proposed with it as a fantasy
    assert a2 == a and b["trial"] == 4
    store = RunStore.open(run.path)
    assert store.pending(3)["decision"] == 3 and store.pending(4)["decision"] == 4
    assert store.pending(4)["batch_size"] == 1


def _spread(trials: list[dict[str, Any]]) -> float:
    """The smallest distance between two trials' θ (max over parameters)."""
    th = np.array([list(t["theta"].values()) for t in trials])
    return float(min(np.abs(th[i] - th[j]).max() for i in range(len(th)) for j in range(i)))


def test_ask_n_and_pending_fantasies_hand_out_distinct_thetas(tmp_path: Path) -> None:
    """`ask -n 2` on a config with the default lie (`batch_lie: max`, the constant liar) hands out
    two different θ, and so does a decision made while an earlier trial is pending (the kriging
    believer, once the default, re-proposed the pending θ)."""
    run = external_run(_config(tmp_path))
    _drive_learning(run, 3)
    assert _spread(run.ask(n=2)) > 1e-3
    for t in run.ask(n=2):
        run.tell(t["trial"], terms=_answer(t))
    assert json.loads(RunStore.open(run.path).trials()["info"][4])["batch_lie"] == "max"
    (tmp_path / "b").mkdir()
    other = external_run(_config(tmp_path / "b", algorithm={
        "name": "vbo", "model": {"kind": "vhgp", "restarts": 1}, "starts": 4,
        "phases": [{"criterion": "random", "trials": 3}, {"criterion": "ei", "trials": 3, "epsilon": 0.0}]}))
    _drive_learning(other, 3)
    assert len(other.ask()) == 1
    assert _spread(other.ask(n=2)) > 1e-3  # trial 3 pending, trial 4 proposed beside it


def _drive_learning(run: Any, n: int) -> None:
    for _ in range(n):
        (t,) = run.ask()
        run.tell(t["trial"], terms=_answer(t))


def test_tell_checks_every_term_and_writes_nothing_on_an_error(tmp_path: Path) -> None:
    run = external_run(_config(tmp_path))
    (t,) = run.ask()
    rd = str(run.path)
    before = (run.path / "run.h5").read_bytes()
    cases = [
        (["--term", "cost=1", "--term", "energy=1", "--term", "torque=2"], "--term torque"),
        (["--term", "cost=1"], "--term energy"),
        (["--term", "cost=nan", "--term", "energy=1"], "--term cost"),
        (["--term", "cost=1", "--term", "energy=inf"], "--term energy"),
        (["--term", "cost=abc", "--term", "energy=1"], "--term cost"),
        (["--cost", "1"], "--cost"),  # two terms: --cost cannot say which
        ([], "--term"),
    ]
    for extra, field in cases:
        code, out = _invoke("tell", rd, "0", *extra)
        assert code == 2, out
        assert field in out, (extra, out)
    for trial, why in (("7", "never asked"), ("1", "not asked yet")):
        code, out = _invoke("tell", rd, trial, "--term", "cost=1", "--term", "energy=1")
        assert code == 2 and why in out, out
    assert (run.path / "run.h5").read_bytes() == before  # nothing written
    run.tell(0, terms=_answer(t))
    code, out = _invoke("tell", rd, "0", "--term", "cost=1", "--term", "energy=1")
    assert code == 2 and "told already" in out


def test_failed_and_failure_term_and_note(tmp_path: Path) -> None:
    run = external_run(_config(tmp_path, params={"failure_term": "energy"}))
    run.ask()
    code, out = _invoke("tell", str(run.path), "0", "--term", "cost=0.5", "--term", "energy=0", "--failed",
                        "--note", "fell backwards")
    assert code == 0, out
    (b,) = run.ask()
    run.tell(b["trial"], terms={"cost": 0.2, "energy": 1.0})  # nonzero failure term: failed
    (c,) = run.ask()
    run.tell(c["trial"], terms={"cost": 0.1, "energy": 0.0})
    t = RunStore.open(run.path).trials()
    assert list(t["failed"]) == [1, 1, 0]
    np.testing.assert_array_equal(t["cost"], [0.5, 1.2, 0.1])  # a failed episode keeps its cost
    assert json.loads(t["rollout_info"][0]) == {"note": "fell backwards"}


def test_abandon_keeps_an_error_row_and_the_phase_gets_a_replacement(tmp_path: Path) -> None:
    run = external_run(_config(tmp_path))
    (t0,) = run.ask()
    run.tell(0, abandon=True, note="robot not ready")
    code, out = _invoke("tell", str(run.path), "0", "--abandon")
    assert code == 2 and "told already" in out
    _drive(run)
    store = RunStore.open(run.path)
    t = store.trials()
    assert len(t["trial"]) == 6 and store.attrs["status"] == "complete"  # 5 trials count, the abandoned one is kept
    assert t["error"][0] == "abandoned: robot not ready" and t["failed"][0] == 1 and np.isnan(t["cost"][0])
    assert json.loads(t["rollout_info"][0]) == {"abandoned": True, "note": "robot not ready"}
    assert list(t["phase"]) == [0, 0, 0, 0, 1, 1]  # phase 0 ran one more trial in its place
    assert not np.array_equal(t["theta"][1], t0["theta"])  # a random phase replaces it (a new draw)


def test_an_abandoned_evaluation_rollout_is_asked_again(tmp_path: Path) -> None:
    run = external_run(_config(tmp_path))
    for _ in range(5):
        (t,) = run.ask()
        run.tell(t["trial"], terms=_answer(t))
    (e,) = run.ask()
    assert e["kind"] == "evaluation" and e["label"] == "κ=0" and e["repeat"] == 1 and e["repeats"] == 1
    run.tell(e["trial"], abandon=True, note="sensor unplugged")
    seen = []
    while trials := run.ask():
        seen.append(trials[0])
        run.tell(trials[0]["trial"], terms=_answer(trials[0]))
    again = next(s for s in seen if s["label"] == "κ=0")
    assert again["seed"] == e["seed"] and again["theta"] == e["theta"] and again["trial"] != e["trial"]
    store = RunStore.open(run.path)
    ev = store.evaluation(0)
    assert json.loads(ev["abandoned"])[0]["trial"] == e["trial"] and store.attrs["status"] == "complete"


def test_series_from_csv_and_npz(tmp_path: Path) -> None:
    run = external_run(_config(tmp_path, params={"series": ["t", "current"]}))
    csv = tmp_path / "log.csv"
    csv.write_text("t,current\n0.0,1.5\n0.1,2.5\n")
    npz = tmp_path / "log.npz"
    np.savez(npz, t=np.arange(3.0), current=np.ones(3))
    bad = tmp_path / "bad.csv"
    bad.write_text("t,voltage\n0,1\n")
    run.ask(n=2)
    rd = str(run.path)
    code, out = _invoke("tell", rd, "0", "--term", "cost=1", "--term", "energy=1", "--series", str(bad))
    assert code == 2 and "voltage" in out
    twice = tmp_path / "twice.csv"
    twice.write_text("t,t,current\n0,1,2\n")
    uneven = tmp_path / "uneven.npz"
    np.savez(uneven, t=np.arange(3.0), current=np.ones(2))
    scalar = tmp_path / "scalar.npz"
    np.savez(scalar, t=np.float64(1.0), current=np.ones(1))
    for f, says in ((twice, "more than once"), (uneven, "different lengths"), (scalar, "not an array of numbers")):
        code, out = _invoke("tell", rd, "0", "--term", "cost=1", "--term", "energy=1", "--series", str(f))
        assert code == 2 and says in out, out
    with pytest.raises(UserError, match="not an array of numbers"):
        run.tell(0, terms={"cost": 1.0, "energy": 1.0}, series={"t": ["a", "b"], "current": [1.0, 2.0]})
    for trial, f in (("0", csv), ("1", npz)):
        code, out = _invoke("tell", rd, trial, "--term", "cost=1", "--term", "energy=1", "--series", str(f), "--json")
        assert code == 0 and json.loads(out)["series_stored"] is True, out
    store = RunStore.open(run.path)
    np.testing.assert_array_equal(store.rollout(0)["current"], [1.5, 2.5])
    np.testing.assert_array_equal(store.rollout(1)["t"], [0.0, 1.0, 2.0])


def test_series_names_that_cannot_be_stored_are_refused(tmp_path: Path) -> None:
    """Without declared series any column names come in: 'a/b' was silently lost (it nests
    groups), '' and '.' failed with exit 1 after the lock was taken."""
    run = external_run(_config(tmp_path))
    run.ask()
    for i, header in enumerate(("t,a/b", ",current", ".,current")):
        f = tmp_path / f"log{i}.csv"
        f.write_text(f"{header}\n0,1\n")
        code, out = _invoke("tell", str(run.path), "0", "--term", "cost=1", "--term", "energy=1", "--series", str(f))
        assert code == 2 and "cannot name a stored series" in out, out
    assert RunStore.open(run.path).n_trials == 0


def test_a_series_the_run_does_not_store_is_noted_and_the_terms_are_kept(tmp_path: Path) -> None:
    """`output.series: false`: `tell --series` records the trial and says on stderr that the series
    was not stored (it was dropped silently); the file is not even read, so a log the run was not
    set up to keep never costs the trial's measured terms."""
    run = external_run(_config(tmp_path, params={"series": ["t", "current"]}, output={"series": False}))
    csv = tmp_path / "log.csv"
    csv.write_text("t,current\n0.0,1.5\n0.1,2.5\n")
    run.ask(n=3)
    res = runner.invoke(app, ["tell", str(run.path), "0", "--term", "cost=1", "--term", "energy=2", "--series", str(csv)])
    assert res.exit_code == 0, res.output
    assert f"--series {csv} was not stored" in res.stderr and "output.series: false" in res.stderr
    assert res.stderr.strip().count("\n") == 0  # one line
    bad = tmp_path / "voltage.csv"  # undeclared columns: refused on a run that stores series; here never read
    bad.write_text("voltage\n1\n")
    res = runner.invoke(app, ["tell", str(run.path), "1", "--term", "cost=3", "--term", "energy=4", "--series", str(bad),
                              "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["series_stored"] is False and "was not stored" in res.stderr
    assert run.tell(2, terms={"cost": 5.0, "energy": 6.0}, series={"t": [0.0]})["series_stored"] is False
    store = RunStore.open(run.path)
    assert store.trials()["terms"].tolist() == [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]
    assert all(store.rollout(i) == {} for i in range(3))


def test_evaluate_reselect_and_report_on_a_complete_external_run(tmp_path: Path) -> None:
    run = external_run(_config(tmp_path))
    code, out = _invoke("evaluate", str(run.path), "--selection", "0", "--repeats", "2")
    assert code == 2 and "not all told" in out
    _drive(run)
    rd = str(run.path)
    code, out = _invoke("reselect", rd, "--kappa", "1", "--json")
    assert code == 0, out
    sid = json.loads(out)["selection"]
    code, out = _invoke("evaluate", rd, "--selection", str(sid), "--repeats", "2", "--json")
    assert code == 0, out
    ids = json.loads(out)["pending"]
    assert len(ids) == 2 and RunStore.open(run.path).attrs["status"] == "waiting"
    code, out = _invoke("ls", str(tmp_path / "results"), "--json")
    assert json.loads(out)["runs"][0]["pending"]["pending"] == 0  # created, not asked yet
    asked = run.ask(n=2)
    assert [t["trial"] for t in asked] == ids and all(t["selection"] == sid for t in asked)
    code, out = _invoke("show", rd, "--json")
    summary = json.loads(out)
    assert summary["status"] == "waiting" and summary["pending"]["pending"] == 2 and summary["pending"]["age_s"] >= 0
    code, out = _invoke("report", rd, "--out", str(tmp_path / "rep"))
    assert code == 0 and "pending trials 2" in out, out
    for t in asked:
        run.tell(t["trial"], terms=_answer(t))
    store = RunStore.open(run.path)
    assert store.attrs["status"] == "complete" and len(store.evaluation_ids()) == 2
    assert run.ask() == []
    code, out = _invoke("report", rd, "--out", str(tmp_path / "rep2"), "--json")
    assert code == 0 and json.loads(out)["runs"][0]["status"] == "complete"


def test_run_refuses_an_external_config_and_validate_knows_it(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    code, out = _invoke("run", str(cfg))
    assert code == 2 and "varisk ask" in out and not (tmp_path / "results").exists()
    code, out = _invoke("validate", str(cfg))
    assert code == 0 and "external" in out
    code, out = _invoke("validate", str(_config(tmp_path, params={"failure_term": "torque"})))
    assert code == 2 and "failure_term" in out
    py = _config(tmp_path, task="python", name="py")
    code, out = _invoke("ask", str(py))
    assert code == 2 and "varisk run" in out


def test_rssgd_waits_for_its_answers(tmp_path: Path) -> None:
    run = external_run(_config(tmp_path, algorithm={"name": "rssgd", "theta0": [0.5], "model": {"kind": "gp", "restarts": 1}, "phases": [
        {"criterion": "rssgd", "trials": 3}]}, evaluation={"kappas": []}))
    (a,) = run.ask()
    assert run.ask(n=2) == [a]  # its next update needs trial 0's cost
    code, out = _invoke("ask", str(run.path), "-n", "2")
    assert code == 0 and "tell them first" in out
    _drive(run)
    assert RunStore.open(run.path).attrs["status"] == "complete"


@pytest.mark.parametrize("q", [2])
def test_ask_n_with_rssgd_draws_q_perturbations(tmp_path: Path, q: int) -> None:
    run = external_run(_config(tmp_path, algorithm={"name": "rssgd", "theta0": [0.5], "model": {"kind": "gp", "restarts": 1}, "phases": [
        {"criterion": "rssgd", "trials": 4}]}, evaluation={"kappas": []}))
    batch = run.ask(n=q)
    assert len(batch) == q and RunStore.open(run.path).pending(0)["batch_size"] == q


def test_a_pending_trial_moves_the_next_proposal_away() -> None:
    """`ModelBased.propose(pending=F)` conditions on F: asked for a trial while its own unconditioned
    pick is pending, bo proposes somewhere else (the constant liar raises the mean there)."""
    from varisk_cli.algorithms.base import History, PhaseSpec
    from varisk_cli.algorithms.bo import BO
    from varisk_cli.policies.scalar import Scalar

    policy = Scalar({"x": (0.0, 1.0)})
    phase = PhaseSpec(0, "ei", 5, {"xi": 0.0, "epsilon": 0.0})
    bo = BO(policy, {"model": {"kind": "gp", "restarts": 1}, "starts": 8, "batch_lie": "max"}, [phase])
    x = np.array([[0.1], [0.35], [0.6], [0.9]])
    y = (x[:, 0] - 0.3) ** 2
    hist = History(x, y, y[:, None], ("cost",), np.zeros(4, bool), np.zeros(4, int), [{}] * 4)
    (alone,) = bo.propose(hist, phase, 1, np.random.default_rng(0))
    (beside,) = bo.propose(hist, phase, 1, np.random.default_rng(0), pending=alone.theta[None])
    assert abs(float(beside.theta[0] - alone.theta[0])) > 0.02


def test_rebuild_index_keeps_the_pending_records(tmp_path: Path) -> None:
    """`--resume`'s rebuild (or a repair) of an external run's index keeps its proposed and told
    records, so the run goes on as if nothing happened."""
    run = external_run(_config(tmp_path))
    trials = run.ask(n=3)
    run.tell(2, terms=_answer(trials[2]))  # told, waiting for 0 and 1
    store = RunStore.open(run.path)
    before = {i: store.pending(i)["told_flag"] for i in store.pending_ids()}
    n, notes = store.rebuild_index()
    assert n == 0 and notes == []
    store = RunStore.open(run.path)
    assert {i: store.pending(i)["told_flag"] for i in store.pending_ids()} == before == {0: 0, 1: 0, 2: 1}
    for t in trials[:2]:
        run.tell(t["trial"], terms=_answer(t))
    assert RunStore.open(run.path).n_trials == 3


def test_ask_names_a_target_that_does_not_exist(tmp_path: Path) -> None:
    code, out = _invoke("ask", str(tmp_path / "robot.yml"))
    assert code == 2 and "does not exist" in out and "Traceback" not in out
    assert not (tmp_path / "robot.yml").exists()


def test_cost_for_a_task_with_one_term_and_abandon_takes_no_terms(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, name="one", seed=0, task={"name": "external", "params": {"terms": ["cost"]}},
                       output={"dir": str(tmp_path / "results")})
    code, out = _invoke("ask", str(cfg), "--json")
    assert code == 0 and json.loads(out)["trial"] == 0
    rd = str(tmp_path / "results" / "one")
    code, out = _invoke("tell", rd, "0", "--abandon", "--cost", "1")
    assert code == 2 and "--abandon" in out
    code, out = _invoke("tell", rd, "0", "--cost", "nan")
    assert code == 2 and out.startswith("error: --cost:"), out  # the option the user gave, not --term
    code, out = _invoke("tell", rd, "0", "--cost", "1.5", "--json")
    assert code == 0 and json.loads(out) == {"trial": 0, "status": "told", "kind": "learning", "failed": False,
                                             "run_status": "waiting", "terms": {"cost": 1.5}, "cost": 1.5}
    assert RunStore.open(rd).trials()["cost"].tolist() == [1.5]
