"""The `varisk` command. Commands import their heavy dependencies lazily so `--help` is instant."""

from __future__ import annotations

import typer

from varisk_cli import __version__
from varisk_cli.cli import (
    ask,
    diff,
    evaluate,
    inspect,
    render,
    report,
    reselect,
    run,
    tell,
    trials,
    validate,
    verify,
)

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
app.command("ask")(ask.command)
app.command("tell")(tell.command)
app.command("validate")(validate.command)
app.command("reselect")(reselect.command)
app.command("evaluate")(evaluate.command)
app.command("report")(report.command)
app.command("render")(render.command)
app.command("ls")(inspect.ls)
app.command("show")(inspect.show)
app.command("trials")(trials.command)
app.command("diff")(diff.command)
app.command("verify")(verify.verify)
app.command("repair")(verify.repair)
app.command("tasks")(inspect.tasks)
app.command("algorithms")(inspect.algorithms)


def main() -> None:
    """Run the app; a usage error of the command line (a missing option value, `--workers abc`,
    an unknown command) is one line on standard error with exit 2, like every other varisk
    error, instead of click's framed box."""
    import sys

    _lenient_streams()
    try:
        code = app(standalone_mode=False)
    except typer.Abort:
        print("Aborted!", file=sys.stderr)
        sys.exit(1)
    except typer.TyperException as exc:  # click's errors (typer vendors click)
        if type(exc).__name__ == "NoArgsIsHelpError":  # `varisk` alone: the help, as before
            exc.show()  # type: ignore[attr-defined]
        else:
            ctx = getattr(exc, "ctx", None)
            where = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
            print(f"error: {' '.join(exc.format_message().split())}{where}", file=sys.stderr)
        sys.exit(exc.exit_code)
    sys.exit(code if isinstance(code, int) else 0)


def _lenient_streams() -> None:
    """Under a locale whose encoding has no κ, θ or ± (``LC_ALL=C`` with UTF-8 mode and locale
    coercion off, ``PYTHONIOENCODING=ascii``), print them as ``\\u03ba`` escapes instead of
    failing with exit 1 after the work is done (`varisk ask` had stored its trial, then crashed
    printing its label). `--json` output checks the encoding itself (`common.json_text`), since
    escapes written this way are not JSON's."""
    import sys

    for stream in (sys.stdout, sys.stderr):
        encoding = getattr(stream, "encoding", None)
        try:
            "κθ±…".encode(encoding or "utf-8")
        except (UnicodeEncodeError, LookupError):
            if hasattr(stream, "reconfigure"):
                stream.reconfigure(errors="backslashreplace")
