"""`varisk run CFG --resume` with a larger last phase extends a finished run: the same trials,
proposals and model snapshots as running the larger budget from the start."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app
from varisk_cli.store.run import RunStore

from helpers import write_config

runner = CliRunner()

ALG = {"name": "bo", "model": {"kind": "gp", "restarts": 2},
       "phases": [{"criterion": "random", "trials": 4}, {"criterion": "ei", "trials": 3}]}


def _run(*args: str) -> str:
    res = runner.invoke(app, list(args))
    assert res.exit_code == 0, res.output
    return res.output


@pytest.fixture
def cfg(tmp_path: Path) -> Path:
    return write_config(tmp_path, algorithm=ALG, evaluation={"kappas": [-1.0, 1.0], "repeats": 2})


def test_extending_equals_the_larger_budget_from_the_start(cfg: Path, tmp_path: Path) -> None:
    ext, ref = tmp_path / "ext", tmp_path / "ref"
    _run("run", str(cfg), "-q", "--out", str(ext))
    out = _run("run", str(cfg), "algorithm.phases.1.trials=6", "--resume", "--out", str(ext))
    assert "from a budget of 7 to 10 trials" in " ".join(out.split())
    _run("run", str(cfg), "algorithm.phases.1.trials=6", "-q", "--out", str(ref))
    a, b = RunStore.open(ext), RunStore.open(ref)
    ta, tb = a.trials(), b.trials()
    for col in ("trial", "theta", "cost", "terms", "seed", "phase", "decision", "batch_size", "criterion", "kappa", "info"):
        x, y = np.asarray(ta[col]), np.asarray(tb[col])
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), col
    # the decision snapshots are the same models; only the extended run keeps the old end-of-run fit's file
    assert a.model_trials() == b.model_trials()
    for k in b.model_trials():
        sa, sb = a.model_snapshot(k), b.model_snapshot(k)
        assert sorted(sa) == sorted(sb)
        for key, v in sb.items():
            if isinstance(v, np.ndarray) and v.dtype.kind == "f":
                assert np.array_equal(sa[key], v, equal_nan=True), (k, key)
            else:
                assert np.array_equal(np.asarray(sa[key]), np.asarray(v)), (k, key)
    assert a.config_yaml == b.config_yaml and a.attrs["config_hash"] == b.attrs["config_hash"]
    ext_rec = json.loads(a.attrs["extensions"])
    assert ext_rec[-1]["from_budget"] == 7 and ext_rec[-1]["to_budget"] == 10 and ext_rec[-1]["n_trials"] == 7
    assert a.attrs["status"] == "complete"
    # the end-of-run selection was made again on the 10 trials, next to the old one
    labels = [a.selection(s)["label"] for s in a.selection_ids()]
    assert labels.count("evaluation") == 2 and len(a.evaluation_ids()) == 2
    assert int(a.selection(a.selection_ids()[-1])["n_data"]) == 10
    # and resuming once more has nothing to do
    assert "nothing to do" in _run("run", str(cfg), "algorithm.phases.1.trials=6", "--resume", "--out", str(ext))


@pytest.mark.parametrize("change", ["algorithm.phases.1.trials=2", "algorithm.phases.0.trials=6", "seed=5"])
def test_other_changes_are_still_refused(cfg: Path, tmp_path: Path, change: str) -> None:
    run = tmp_path / "r"
    _run("run", str(cfg), "-q", "--out", str(run))
    before = (run / "run.h5").read_bytes()
    res = runner.invoke(app, ["run", str(cfg), change, "--resume", "--out", str(run)])
    assert res.exit_code == 2 and "differs from the one stored" in res.output and "Traceback" not in res.output
    assert (run / "run.h5").read_bytes() == before


def test_the_starting_command_resumes_an_extended_run_as_stored(cfg: Path, tmp_path: Path) -> None:
    """After an extension, `--resume` with the config the run was started with continues the run
    as it is stored (issue 27: the README's plain `--resume` used to exit 2, "stored 6, given 3")."""
    run = tmp_path / "ext"
    _run("run", str(cfg), "-q", "--out", str(run))
    _run("run", str(cfg), "algorithm.phases.1.trials=6", "-q", "--resume", "--out", str(run))
    before = RunStore.open(run).trials()
    res = runner.invoke(app, ["run", str(cfg), "--resume", "--out", str(run)])
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    assert "extended to 10 trials since it was started with this config's 7: resuming it as stored" in text
    assert "already complete (10 trials)" in text
    after = RunStore.open(run)
    assert after.n_trials == 10 and json.loads(json.dumps(after.attrs["config"])).count("trials: 6") == 1
    np.testing.assert_array_equal(after.trials()["theta"], before["theta"])
    # a smaller budget that is not the one the run was extended from is still refused
    res = runner.invoke(app, ["run", str(cfg), "algorithm.phases.0.trials=3", "--resume", "--out", str(run)])
    assert res.exit_code == 2 and "differs from the one stored" in " ".join(res.output.split())
