"""The `varisk` command. Commands import their heavy dependencies lazily so `--help` is instant."""

from __future__ import annotations

import typer

from varisk_cli import __version__
from varisk_cli.cli import diff, evaluate, inspect, render, report, reselect, run, trials, validate

app = typer.Typer(
    name="varisk",
    help="Variable-risk policy search: learn cost distributions from few rollouts, pick policies for any risk attitude.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"varisk {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version.")) -> None:
    """varisk: experiment management for variable-risk policy search (Kuindersma 2012)."""


app.command("run")(run.command)
app.command("validate")(validate.command)
app.command("reselect")(reselect.command)
app.command("evaluate")(evaluate.command)
app.command("report")(report.command)
app.command("render")(render.command)
app.command("ls")(inspect.ls)
app.command("show")(inspect.show)
app.command("trials")(trials.command)
app.command("diff")(diff.command)
app.command("tasks")(inspect.tasks)
app.command("algorithms")(inspect.algorithms)


def main() -> None:
    app()
