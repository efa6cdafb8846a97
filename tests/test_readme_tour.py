"""The README's tour runs as written, in order (issue 27, point 3): no line collides with an
earlier one's output, and every later line finds the runs the earlier ones made.

What keeps it honest and fast: the lines are read from README.md, not copied here, and run in
order in a fresh folder with the repository's configs — every command, argument, option, name
and override of the README is used as written. Only budgets shrink: each `varisk run` line gets
tiny-budget overrides *before* its own (so the README's own overrides still win), and a README
override of a phase's trials is lowered to the tiny budget, plus 2 where the line extends a run
with `--resume` (an extension still extends). Optional parts in ``[...]`` are left out. Lines
that need the MuJoCo uBot (minutes per run) are skipped here; `varisk validate` of a uBot config
is quick and runs. The tour's runs ran at full size when the README was written.
"""

from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from varisk_cli.cli.app import app

from helpers import REPO

runner = CliRunner()

#: Tiny budgets per config of the tour's quick lines (applied before the line's own overrides).
TINY: dict[str, list[str]] = {
    "quickstart.yaml": ["algorithm.phases.0.trials=4", "algorithm.phases.1.trials=2", "algorithm.model.restarts=1",
                        "evaluation.repeats=2"],
    "pendulum_vbo.yaml": ["algorithm.phases.0.trials=4", "algorithm.phases.1.trials=4", "algorithm.model.restarts=1",
                          "evaluation.repeats=2"],
    "pendulum_grid.yaml": ["algorithm.phases.0.trials=8", "algorithm.phases.0.points=2", "algorithm.phases.0.repeats=2"],
    "synthetic_local_rssgd.yaml": ["algorithm.phases.0.trials=12", "algorithm.model.restarts=1"],
}


def tour_lines() -> list[str]:
    text = (REPO / "README.md").read_text()
    block = text.split("## A tour of the CLI", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


def _argv(line: str) -> list[str]:
    """The command of a tour line: its comment and optional ``[...]`` parts removed."""
    argv = shlex.split(line, comments=True)
    out, depth = [], 0
    for a in argv:
        depth += a.count("[")
        if depth == 0:
            out.append(a)
        depth -= a.count("]")
    assert out[0] == "varisk", line
    return out[1:]


def _shrunk(argv: list[str]) -> list[str]:
    config = Path(argv[1]).name
    if config not in TINY:
        raise KeyError(config)
    tiny = {o.split("=", 1)[0]: int(o.split("=", 1)[1]) for o in TINY[config] if re.search(r"phases\.\d+\.trials=", o)}
    extends = "--resume" in argv
    own = []
    for a in argv[2:]:
        key = a.split("=", 1)[0]
        if key in tiny:
            a = f"{key}={tiny[key] + (2 if extends else 0)}"
        own.append(a)
    return [argv[0], argv[1], *TINY[config], *own]


def _slow(argv: list[str]) -> bool:
    return argv[0] != "validate" and any("ubot" in a for a in argv)


@pytest.mark.slow
def test_the_tour_runs_in_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shutil.copytree(REPO / "configs", tmp_path / "configs")
    monkeypatch.chdir(tmp_path)
    ran = 0
    for line in tour_lines():
        argv = _argv(line)
        if _slow(argv):
            continue
        if argv[0] == "run":
            argv = _shrunk(argv)
        res = runner.invoke(app, argv)
        assert res.exit_code == 0, f"{line}\n→ varisk {shlex.join(argv)}\n{res.output}"
        ran += 1
    assert ran >= 20
    # where the tour says things land
    assert (tmp_path / "results" / "quickstart" / "report" / "index.html").is_file()
    assert (tmp_path / "results" / "report-pendulum-vbo-pendulum-vbo-q4" / "index.html").is_file()
    assert not (tmp_path / "report").exists()  # a multi-run report no longer lands in the working directory
    assert len(list((tmp_path / "results" / "quickstart-sweep").glob("quickstart-seed*"))) == 5
