"""Sweeps (`varisk run CFG -m ...`): expansion, member names, the sweep record, the aggregated report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from varisk_cli import sweep
from varisk_cli.cli.app import app
from varisk_cli.errors import UserError
from varisk_cli.store.run import RunStore

from helpers import write_config

runner = CliRunner()


def test_choices_ranges_lists_and_single_values() -> None:
    assert sweep.split_choices("0:5") == ["0", "1", "2", "3", "4"]
    assert sweep.split_choices("1:7:3") == ["1", "4"]
    assert sweep.split_choices("gp,vhgp") == ["gp", "vhgp"]
    assert sweep.split_choices("[-2,0,2]") == ["[-2,0,2]"]
    assert sweep.split_choices("[1,2],[3,4]") == ["[1,2]", "[3,4]"]
    assert sweep.split_choices("'a,b'") == ["'a,b'"]
    assert sweep.split_choices("pkg.mod:fn") == ["pkg.mod:fn"]
    with pytest.raises(UserError, match="empty"):
        sweep.split_choices("3:3")
    with pytest.raises(UserError, match="empty one"):
        sweep.split_choices("a,,b")


def test_members_are_the_product_with_templated_names() -> None:
    members, found = sweep.members("pend", ["seed=0:2", "algorithm.model.kind=gp,vhgp", "evaluation.repeats=3"])
    assert [k for k, _ in found] == ["seed", "algorithm.model.kind"]
    assert [m.name for m in members] == ["pend-seed0-gp", "pend-seed0-vhgp", "pend-seed1-gp", "pend-seed1-vhgp"]
    assert members[1].overrides == ("evaluation.repeats=3", "seed=0", "algorithm.model.kind=vhgp", "name=pend-seed0-vhgp")
    assert members[1].values == {"seed": "0", "algorithm.model.kind": "vhgp"}
    only_seed, _ = sweep.members("x", ["seed=0:3"])
    assert [m.name for m in only_seed] == ["x-seed0", "x-seed1", "x-seed2"]
    custom, _ = sweep.members("x", ["seed=4,5"], "{name}_s{seed}")
    assert [m.name for m in custom] == ["x_s4", "x_s5"]


@pytest.mark.parametrize(("overrides", "template", "match"), [
    (["seed=1"], None, "at least one override with several values"),
    (["seed=0:2", "seed=3"], None, "given twice"),
    (["seed=0:2"], "{name}", "share the name"),
    (["seed=0:2"], "{name}-{kappa}", "neither name nor a swept key"),
    (["seed=0:2"], "{name}/{seed}", "not a valid run name"),
    (["seed=0:2", "name=x"], None, "--name-template"),
])
def test_bad_sweeps_are_user_errors(overrides: list[str], template: str | None, match: str) -> None:
    with pytest.raises(UserError, match=match):
        sweep.members("x", overrides, template)


@pytest.fixture
def swept(tmp_path: Path) -> Path:
    cfg = write_config(tmp_path, evaluation={"kappas": [-1.0, 1.0], "repeats": 4},
                       algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 8}]})
    res = runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:3"])
    assert res.exit_code == 0, res.output
    return tmp_path / "results" / "t-sweep"


def test_sweep_runs_every_member_and_records_them(swept: Path, tmp_path: Path) -> None:
    rec = json.loads((swept / "sweep.json").read_text())
    assert rec["axes"] == {"seed": ["0", "1", "2"]} and rec["name_template"] == "{name}-seed{seed}"
    assert [m["name"] for m in rec["members"]] == ["t-seed0", "t-seed1", "t-seed2"]
    for i, m in enumerate(rec["members"]):
        store = RunStore.open(swept / m["run"])
        assert store.attrs["name"] == m["name"] and int(store.attrs["seed"]) == i and store.attrs["status"] == "complete"
        assert json.loads(store.provenance()["overrides"]) == m["overrides"]
    # the same member run alone gives the same trials table: a sweep is nothing but its members
    alone = runner.invoke(app, ["run", str(tmp_path / "t.yaml"), "-q", "seed=1", "--out", str(tmp_path / "alone")])
    assert alone.exit_code == 0, alone.output
    a, b = RunStore.open(tmp_path / "alone").trials(), RunStore.open(swept / "t-seed1").trials()
    assert np.array_equal(a["theta"], b["theta"]) and np.array_equal(a["cost"], b["cost"])


def test_sweep_refuses_to_overwrite_and_resumes(swept: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "t.yaml"
    before = (swept / "t-seed0" / "run.h5").read_bytes()
    res = runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:3"])
    assert res.exit_code == 2 and "--resume" in res.output and "Traceback" not in res.output
    assert (swept / "t-seed0" / "run.h5").read_bytes() == before
    res = runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:2"])
    assert res.exit_code == 2 and "other members" in res.output
    res = runner.invoke(app, ["run", str(cfg), "-m", "seed=0:3", "--resume"])
    assert res.exit_code == 0 and res.output.count("nothing to do") == 3, res.output


def test_a_bad_member_config_writes_nothing(tmp_path: Path) -> None:
    cfg = write_config(tmp_path)
    res = runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:2", "algorithm.phases.0.trials=5,-1"])
    assert res.exit_code == 2 and "trials" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "results").exists()


def test_report_of_a_sweep_aggregates_seeds(swept: Path) -> None:
    res = runner.invoke(app, ["report", str(swept), "--json"])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    agg = rep["runs"][-1]["across_seeds"]
    assert len(agg) == 1 and agg[0]["seeds"] == [0, 1, 2]
    picks = {r["kappa"]: r for r in agg[0]["picks"]}
    assert set(picks) == {-1.0, 1.0}
    # recomputed from the stores: evaluated mean over seeds of each seed's evaluation sample mean
    means = []
    for m in ("t-seed0", "t-seed1", "t-seed2"):
        s = RunStore.open(swept / m)
        ev = s.evaluation(s.evaluation_ids()[-1])
        means.append(float(np.asarray(ev["mean"])[1]))
    assert picks[1.0]["eval_mean"]["mean"] == pytest.approx(np.mean(means))
    assert picks[1.0]["eval_mean"]["sd"] == pytest.approx(np.std(means, ddof=1))
    assert picks[1.0]["rollouts"] == 12
    html = Path(rep["html"]).read_text()
    assert "across seeds" in html and Path(rep["html"]).parent == swept / "report"


def test_a_huge_sweep_is_refused_before_any_member_is_built(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """10⁸ members (issue 26, item 5): counted arithmetically and refused with exit 2 before a
    single choice list, config or folder is made."""
    built: list[str] = []
    real = sweep.split_choices

    def spy(raw: str) -> list[str]:
        built.append(raw)
        return real(raw)

    monkeypatch.setattr(sweep, "split_choices", spy)
    cfg = write_config(tmp_path)
    for args in (["seed=0:100000000"], ["seed=0:3000", "algorithm.phases.0.trials=1:3000"]):
        res = runner.invoke(app, ["run", str(cfg), "-m", *args])
        assert res.exit_code == 2 and "more than the limit of 1,000" in res.output and "--max-members" in res.output, res.output
    assert not any(":" in raw for raw in built), built  # no range was expanded
    assert not (tmp_path / "results").exists()
    assert sweep.check_size(["seed=0:100000000"], max_members=10**8) == 10**8
    res = runner.invoke(app, ["run", str(cfg), "-m", "seed=0:3", "--max-members", "2"])
    assert res.exit_code == 2 and "3 members" in res.output, res.output
    res = runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:3", "--max-members", "3"])
    assert res.exit_code == 0, res.output


def test_resume_gives_a_sweep_more_members_and_more_trials(tmp_path: Path) -> None:
    cfg = write_config(tmp_path)
    assert runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:2"]).exit_code == 0
    folder = tmp_path / "results" / "t-sweep"
    res = runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:3"])
    assert res.exit_code == 2 and "--resume to extend it" in res.output, res.output
    res = runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:3", "--resume"])
    assert res.exit_code == 0, res.output
    assert [m["name"] for m in sweep.read_record(folder)["members"]] == ["t-seed0", "t-seed1", "t-seed2"]
    res = runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:3", "algorithm.phases.0.trials=8", "--resume"])
    assert res.exit_code == 0, res.output
    assert [RunStore.open(folder / f"t-seed{s}").n_trials for s in range(3)] == [8, 8, 8]
