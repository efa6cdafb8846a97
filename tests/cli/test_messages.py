"""CLI messages (issue 14.6): markup never eats brackets, the resume hint is the exact command,
a resume with nothing left says so, `tasks` shows parameters, `ls` tells falls from errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app

from helpers import REPO, write_config

runner = CliRunner()


def test_errors_keep_their_brackets(tmp_path: Path) -> None:
    cfg = write_config(tmp_path)
    res = runner.invoke(app, ["run", str(cfg), "name=[bold]x"])
    assert res.exit_code == 2 and "[bold]x" in res.output and "Traceback" not in res.output


def test_interrupt_prints_the_exact_resume_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import varisk_cli.runner

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(varisk_cli.runner, "execute", interrupted)
    cfg = write_config(tmp_path)
    res = runner.invoke(app, ["run", str(cfg), "seed=3", "algorithm.phases.0.trials=4", "--workers", "2"])
    assert res.exit_code == 130
    assert f"varisk run {cfg} seed=3 algorithm.phases.0.trials=4 --workers 2 --resume" in " ".join(res.output.split())


def test_resume_of_a_complete_run_has_nothing_to_do(tmp_path: Path) -> None:
    cfg = write_config(tmp_path)
    assert runner.invoke(app, ["run", str(cfg), "-q"]).exit_code == 0
    res = runner.invoke(app, ["run", str(cfg), "--resume"])
    assert res.exit_code == 0 and "already complete" in res.output and "nothing to do" in res.output
    assert "resumed after" not in res.output


def test_tasks_table_shows_parameters() -> None:
    res = runner.invoke(app, ["tasks"])
    assert res.exit_code == 0 and "tau_mean=4.0" in res.output and "noise_scale=1.0" in res.output


def test_ls_counts_failed_episodes_and_errors_apart(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, task={"name": "python", "params": {"function": "userfuncs:flaky"}},
                       algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 12}]})
    assert runner.invoke(app, ["run", str(cfg), "-q"]).exit_code == 0
    res = runner.invoke(app, ["ls", str(tmp_path / "results"), "--json"])
    row = json.loads(res.output)["runs"][0]
    assert row["errors"] == row["failed"] > 0 and row["failed_episodes"] == 0
    res = runner.invoke(app, ["ls", str(tmp_path / "results")])
    assert "failed episodes" in res.output and "errors" in res.output


def test_shell_completion_is_offered() -> None:
    res = runner.invoke(app, ["--help"])
    assert "--install-completion" in res.output


def _varisk(*args: str, cwd: Path | None = None) -> tuple[int, str]:
    """The real command line (click's own usage errors happen before CliRunner's app is called)."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "varisk_cli", *args], capture_output=True, text=True, timeout=120,
                          cwd=cwd or REPO)
    return proc.returncode, proc.stdout + proc.stderr


@pytest.mark.parametrize("changes,expect", [
    # a misspelt required key: the typo and the key it stands for, once (not "criterion: Field required")
    ({"algorithm": {"name": "random", "phases": [{"critrion": "random", "trials": 2}]}},
     "algorithm.phases.0.critrion: unknown key 'critrion' — did you mean 'criterion'? Rename it to criterion."),
    ({"evaluation": {"critrion": "cb"}}, "evaluation.critrion: unknown key 'critrion' — did you mean 'criterion'?"),
    ({"task": {"nme": "synthetic_two_minima"}}, "task.nme: unknown key 'nme' — did you mean 'name'?"),
    ({"executr": {"workers": 2}}, "executr: unknown key 'executr' — did you mean 'executor'?"),
    ({"zzz": 1}, "zzz: unknown key 'zzz'. Remove it; the keys here: algorithm, cost, evaluation,"),
    ({"task": {"name": "synthetic_two_minima", "params": {"noise_scal": 1.0}}},
     "task.params.noise_scal: unknown parameter 'noise_scal' of task 'synthetic_two_minima' — did you mean 'noise_scale'?"),
    ({"algorithm": {"name": "vbo", "model": {"kind": "vhgp", "restart": 3},
                    "phases": [{"criterion": "random", "trials": 2}, {"criterion": "ei", "trials": 1}]}},
     "algorithm.model.restart: the vhgp model has no setting 'restart' — did you mean 'restarts'? Its settings: kind, restarts,"),
    ({"algorithm": {"name": "vbo", "model": {"kind": "vhpg"}, "phases": [{"criterion": "random", "trials": 2}]}},
     "algorithm.model.kind: unknown model kind 'vhpg' — did you mean 'vhgp'?"),
])
def test_a_typo_is_named_with_what_it_stands_for(tmp_path: Path, changes: dict, expect: str) -> None:
    res = runner.invoke(app, ["validate", str(write_config(tmp_path, **changes))])
    text = " ".join(res.output.split())
    assert res.exit_code == 2 and expect in text and "Field required" not in text and "__init__" not in text
    assert text.count("error:") == 1 and "problem(s)" not in text


def test_a_folder_given_as_the_config_says_so(tmp_path: Path) -> None:
    write_config(tmp_path)
    res = runner.invoke(app, ["validate", str(tmp_path)])
    text = " ".join(res.output.split())
    assert res.exit_code == 2 and f"{tmp_path} is a folder, not a config file" in text and "t.yaml" in text


@pytest.mark.parametrize("args,expect", [
    (["reselect", "results/x", "--kappa"], "error: Option '--kappa' requires an argument."),
    (["run", "configs/quickstart.yaml", "--workers", "abc"], "error: Invalid value for '--workers':"),
    (["nosuch"], "error: No such command 'nosuch'."),
    (["run"], "error: Missing argument 'config'."),
])
def test_command_line_usage_errors_are_one_line(args: list[str], expect: str) -> None:
    code, out = _varisk(*args)
    assert code == 2 and out.startswith(expect) and out.count("\n") == 1, out
    assert "╭" not in out and "Traceback" not in out


def test_trials_columns_are_not_duplicated(tmp_path: Path) -> None:
    one = write_config(tmp_path, name="one")  # one term `cost` with weight 1: the total is that term
    assert runner.invoke(app, ["run", str(one), "-q"]).exit_code == 0
    res = runner.invoke(app, ["trials", str(tmp_path / "results" / "one")])
    head = next(line for line in res.output.splitlines() if "trial" in line and "┃" in line)
    cols = [c.strip() for c in head.split("┃") if c.strip()]
    assert cols.count("cost") == 1 and "cost = term cost" in " ".join(res.output.split())
    two = write_config(tmp_path, name="two", task={"name": "python", "params": {
        "function": "userfuncs:named_like_columns", "terms": ["cost", "diverged"]}},
        cost={"weights": {"cost": 1.0, "diverged": 2.0}})
    assert runner.invoke(app, ["run", str(two), "-q"]).exit_code == 0
    res = runner.invoke(app, ["trials", str(tmp_path / "results" / "two")])
    head = next(line for line in res.output.splitlines() if "trial" in line and "┃" in line)
    cols = [c.strip() for c in head.split("┃") if c.strip()]
    assert len(cols) == len(set(cols)) and {"cost", "term cost", "term diverged", "diverged"} <= set(cols)


def test_evaluation_progress_counts_rollouts(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, evaluation={"kappas": [1.0], "repeats": 3},
                       algorithm={"name": "bo", "model": {"kind": "gp", "restarts": 1},
                                  "phases": [{"criterion": "random", "trials": 5}]})
    res = runner.invoke(app, ["run", str(cfg)])
    assert res.exit_code == 0, res.output
    import re

    lines = [line for line in res.output.splitlines() if re.search(r": \d+/\d+ ", line)]  # the progress lines
    assert any("5/5 trials" in line for line in lines)
    assert any("3/3 evaluation rollouts (1 policies)" in line for line in lines), lines
    assert not any("trials" in line and "evaluat" in line for line in lines)


def test_ls_lists_the_members_of_sweep_folders(tmp_path: Path) -> None:
    cfg = write_config(tmp_path)
    assert runner.invoke(app, ["run", str(cfg), "-q", "-m", "seed=0:2"]).exit_code == 0
    assert runner.invoke(app, ["run", str(cfg), "-q"]).exit_code == 0
    listed = json.loads(runner.invoke(app, ["ls", str(tmp_path / "results"), "--json"]).output)["runs"]
    names = sorted((r.get("sweep", "").rsplit("/", 1)[-1], Path(r["run"]).name) for r in listed)
    assert names == [("", "t"), ("t-sweep", "t-seed0"), ("t-sweep", "t-seed1")]
    res = runner.invoke(app, ["ls", str(tmp_path / "results" / "t-sweep")])
    assert res.exit_code == 0 and "t-sweep/t-seed0" in res.output and "t-sweep/t-seed1" in res.output


def test_the_two_range_syntaxes_say_how_they_differ() -> None:
    import re

    def flat(text: str) -> str:  # the help's box drawn around wrapped lines, and spaces, removed
        return re.sub(r"[\s│]", "", text)

    run_help = flat(runner.invoke(app, ["run", "--help"]).output)
    sel_help = flat(runner.invoke(app, ["reselect", "--help"]).output)
    assert flat("start:stop (the integers start..stop-1, as Python's range; not reselect's start:stop:count)") in run_help
    assert flat("-2:2:9 = 9 values from -2 to 2, both included") in sel_help and "excludesstop" in sel_help
