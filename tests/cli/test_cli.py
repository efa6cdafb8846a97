"""The CLI through typer's CliRunner: every command, JSON output, exit codes for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app

from helpers import write_config

runner = CliRunner()


def _run(*args: str) -> tuple[int, str]:
    res = runner.invoke(app, list(args))
    return res.exit_code, res.output


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    cfg = write_config(tmp_path, evaluation={"kappas": [-1.0, 1.0], "repeats": 0},
                       algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 12}]})
    code, out = _run("run", str(cfg), "-q")
    assert code == 0, out
    return tmp_path / "results" / "t"


def test_help_lists_commands() -> None:
    code, out = _run("--help")
    assert code == 0
    for cmd in ("run", "reselect", "evaluate", "report", "validate", "ls", "show", "tasks"):
        assert cmd in out


def test_validate_prints_resolved_config(cfg_path: Path) -> None:
    code, out = _run("validate", str(cfg_path), "--json")
    assert code == 0
    assert json.loads(out)["cost"]["weights"] == {"cost": 1.0}


def test_validate_bad_config_exits_2_without_traceback(tmp_path: Path) -> None:
    code, out = _run("validate", str(write_config(tmp_path, task={"name": "nosuch"})))
    assert code == 2 and "Known tasks" in out and "Traceback" not in out


def test_run_show_ls_report_json(run_dir: Path, tmp_path: Path) -> None:
    code, out = _run("show", str(run_dir), "--json")
    assert code == 0 and json.loads(out)["n_trials"] == 12
    code, out = _run("show", str(run_dir))  # a run varisk simulates has nothing pending outside it
    assert code == 0 and "status: complete" in out and "pending" not in out
    code, out = _run("show", str(run_dir), "--trial", "2", "--json")
    assert code == 0 and json.loads(out)["trial"] == 2
    code, out = _run("show", str(run_dir), "--config")
    assert code == 0 and "synthetic_two_minima" in out
    code, out = _run("ls", str(run_dir.parent), "--json")
    assert code == 0 and json.loads(out)["runs"][0]["name"] == "t"
    code, out = _run("report", str(run_dir), "--json", "--out", str(tmp_path / "rep"))
    assert code == 0, out
    rep = json.loads(out)
    assert Path(rep["html"]).is_file() and all(Path(p).is_file() for p in rep["runs"][0]["figures"])
    html = Path(rep["html"]).read_text()
    assert "data:image/png;base64" in html and "selected policies" in html


def test_run_refuses_existing_and_resumes(run_dir: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "t.yaml"
    code, out = _run("run", str(cfg), "-q")
    assert code == 2 and "--resume" in out
    code, out = _run("run", str(cfg), "-q", "--resume")
    assert code == 0, out
    code, out = _run("run", str(cfg), "-q", "--resume", "seed=9")
    assert code == 2 and "differs from the one stored" in out


def test_show_and_report_on_something_that_is_not_a_run(tmp_path: Path) -> None:
    for cmd in ("show", "report"):
        code, out = _run(cmd, str(tmp_path))
        assert code == 2 and "not a readable varisk run" in out
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "run.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 50)
    code, out = _run("show", str(bad))
    assert code == 2 and "truncated" in out


def test_reselect_and_evaluate(run_dir: Path) -> None:
    code, out = _run("reselect", str(run_dir), "--kappa", "-1:1:3", "--json")
    assert code == 0, out
    sel = json.loads(out)
    assert [r["kappa"] for r in sel["rows"]] == [-1.0, 0.0, 1.0]
    assert 0.0 <= sel["mean_share"] <= 1.5  # the model's mean share of the costs' spread, stored with it
    code, out = _run("evaluate", str(run_dir), "--selection", str(sel["selection"]), "--repeats", "3", "--json")
    assert code == 0, out
    ev = json.loads(out)
    assert len(ev["policies"]) == 3 and len(ev["tests"]) == 3


@pytest.mark.parametrize("args,needle", [
    (["--kappa", "abc"], "κ must be a number"),
    (["--kappa", "nan"], "finite"),
    (["--kappa", "1", "--criterion", "nosuch"], "cannot select policies by"),
    (["--kappa", "1", "--weight", "nosuch=2"], "no cost term 'nosuch'"),
    (["--kappa", "1", "--weight", "cost"], "term=number"),
    (["--kappa", "1", "--local"], "positive neighbourhood radius"),
    (["--kappa", "1", "--radius", "0.1"], "only applies with --local"),
    (["--kappa", "1", "--widen"], "--widen only applies with --local"),
    (["--kappa", "1", "--criterion", "gamma"], "not defined under the VHGP"),
    (["--criterion", "cvar", "--alpha", "1.5"], "strictly between 0 and 1"),
    (["--criterion", "cvar", "--spread", "latent"], "unknown spread"),
    (["--criterion", "cb"], "needs a risk factor"),
])
def test_reselect_bad_input_changes_nothing(run_dir: Path, args: list[str], needle: str) -> None:
    before = (run_dir / "run.h5").read_bytes()
    code, out = _run("reselect", str(run_dir), *args)
    assert code == 2 and needle in out, out
    assert (run_dir / "run.h5").read_bytes() == before


def test_evaluate_scores_a_reweighted_selection_under_its_own_weights(run_dir: Path) -> None:
    from varisk_cli.store.run import RunStore

    code, out = _run("reselect", str(run_dir), "--kappa", "0", "--weight", "cost=2", "--json")
    assert code == 0, out
    sid = json.loads(out)["selection"]
    code, out = _run("evaluate", str(run_dir), "--selection", str(sid), "--repeats", "3", "--json")
    assert code == 0, out
    ev = json.loads(out)
    assert ev["weights"] == {"cost": 2.0}
    stored = RunStore.open(run_dir).evaluation(ev["evaluation"])
    np.testing.assert_allclose(stored["costs"], 2.0 * stored["terms"][..., 0], rtol=1e-12)
    assert ev["policies"][0]["mean"] == pytest.approx(float(np.mean(stored["costs"][0])), rel=1e-12)
    # --weight wins over the selection's; --theta defaults to the run's weights
    code, out = _run("evaluate", str(run_dir), "--theta", "0.3", "--repeats", "2", "--weight", "cost=3", "--json")
    assert code == 0 and json.loads(out)["weights"] == {"cost": 3.0}, out
    code, out = _run("evaluate", str(run_dir), "--theta", "0.3", "--repeats", "2", "--json")
    assert code == 0 and json.loads(out)["weights"] == {"cost": 1.0}, out
    before = (run_dir / "run.h5").read_bytes()
    code, out = _run("evaluate", str(run_dir), "--theta", "0.3", "--weight", "nosuch=1")
    assert code == 2 and "no cost term 'nosuch'" in out, out
    assert (run_dir / "run.h5").read_bytes() == before


def test_evaluate_bad_input(run_dir: Path) -> None:
    code, out = _run("evaluate", str(run_dir), "--selection", "99")
    assert code == 2 and "no selection 99" in out
    code, out = _run("evaluate", str(run_dir), "--theta", "2.0")
    assert code == 2 and "outside its bounds" in out
    code, out = _run("evaluate", str(run_dir))
    assert code == 2


def test_tasks_json() -> None:
    code, out = _run("tasks", "--json")
    assert code == 0 and {"synthetic_two_minima", "python"} <= {t["name"] for t in json.loads(out)}


def test_reselect_without_model_capable_data_or_neighbours(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, name="one", algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 1}]})
    code, out = _run("run", str(cfg), "-q")
    assert code == 0, out
    code, out = _run("reselect", str(tmp_path / "results" / "one"), "--kappa", "1")
    assert code == 2 and "a model needs at least" in out


def test_reselect_local_with_no_data_near_the_centre(run_dir: Path) -> None:
    before = (run_dir / "run.h5").read_bytes()
    code, out = _run("reselect", str(run_dir), "--kappa", "1", "--local", "--center", "0.999", "--radius", "0.0001")
    assert code == 2 and "within unit distance" in out, out
    assert (run_dir / "run.h5").read_bytes() == before


def test_reselect_widen_grows_the_neighbourhood_to_five_trials(run_dir: Path) -> None:
    """``--widen``: the radius becomes the 5th-nearest trial's unit distance, stored and printed."""
    import h5py

    from varisk_cli.store.run import RunStore

    store = RunStore.open(run_dir)
    theta, names = store.trials()["theta"], store.theta_names
    from varisk_cli.factory import make_policy
    from varisk_cli.modelling import unit_box
    from varisk_cli.offline import stored_config

    box = unit_box(make_policy(stored_config(store).to_dict()["policy"]))
    center = theta[0]
    fifth = np.sort(np.linalg.norm(box.to_unit(theta) - box.to_unit(center), axis=1))[4]
    code, out = _run("reselect", str(run_dir), "--kappa", "1", "--local", "--center", ",".join(map(str, center)),
                     "--radius", "0.0001", "--widen", "--json")
    assert code == 0, out
    sel = json.loads(out)
    assert sel["radius"] == pytest.approx(fifth, rel=1e-6) and sel["n_data"] == 5
    with h5py.File(run_dir / "run.h5", "r") as f:
        assert float(f[f"selections/{sel['selection']}"].attrs["radius"]) == pytest.approx(fifth, rel=1e-6)
    assert len(names) == len(center)


def test_reselect_by_cvar_and_var_without_kappa(run_dir: Path) -> None:
    code, out = _run("reselect", str(run_dir), "--criterion", "cvar", "--alpha", "0.9", "--json")
    assert code == 0, out
    sel = json.loads(out)
    assert len(sel["rows"]) == 1
    code, out = _run("reselect", str(run_dir), "--criterion", "var", "--alpha", "0.2", "--spread", "noise", "--json")
    assert code == 0, out
    code, out = _run("reselect", str(run_dir), "--kappa", "-2", "--spread", "supported", "--json")
    assert code == 0, out
    sel = json.loads(out)
    assert sel["criterion"] == "cb" and sel["rows"][0]["kappa"] == -2.0


def test_report_prints_a_progress_line_per_step_unless_json_or_quiet(run_dir: Path, tmp_path: Path) -> None:
    code, out = _run("report", str(run_dir), "--out", str(tmp_path / "rep"))
    assert code == 0, out
    steps = [line for line in out.splitlines() if line.startswith("report: ") and line.endswith(" s)")]
    assert steps[0].startswith("report: trials and learning curve (") and steps[-1].startswith("report: index.html (")
    assert len(steps) >= 4
    for args in (["--json"], ["-q"]):
        code, out = _run("report", str(run_dir), "--out", str(tmp_path / "rep"), *args)
        assert code == 0 and not [line for line in out.splitlines() if line.endswith(" s)")]
