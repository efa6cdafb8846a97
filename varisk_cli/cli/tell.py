"""`varisk tell RUN TRIAL --term NAME=VALUE ... [--failed] [--note TEXT] | --abandon`: record a trial."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from varisk_cli.cli.common import console, guarded, note, print_json_line

#: `--wait` default (asktell.LOCK_WAIT_S, kept here so `--help` imports nothing heavy)
WAIT_S = 120.0


@guarded
def command(
    run: Annotated[Path, typer.Argument(help="Run folder of the external run.")],
    trial: Annotated[int, typer.Argument(help="Trial id `varisk ask` handed out.")],
    term: Annotated[list[str] | None, typer.Option("--term", help="A cost term's value, NAME=VALUE (repeat for every term).")] = None,
    cost: Annotated[float | None, typer.Option("--cost", help="The value of a task's only term.")] = None,
    failed: Annotated[bool, typer.Option("--failed", help="The episode failed (the robot fell); its terms are still its cost.")] = False,
    abandon: Annotated[bool, typer.Option("--abandon", help="The trial produced no cost (robot not ready, sensor failed): kept as an error row, proposed again or replaced.")] = False,
    note_text: Annotated[str, typer.Option("--note", help="Free text stored with the trial.")] = "",
    series: Annotated[Path | None, typer.Option("--series", help="Time series of the trial: a CSV file with a header row, or an NPZ file (named columns).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print what was recorded as one JSON object.")] = False,
    wait: Annotated[float, typer.Option("--wait", min=0, help="Seconds to wait for another writer of the run (another tell, an ask).")] = WAIT_S,
) -> None:
    """Record the cost terms of a trial `varisk ask` handed out (validated by name; nothing is written on an error)."""
    from varisk_cli.asktell import tell
    from varisk_cli.errors import UserError

    if run.name == "run.h5":
        run = run.parent
    terms: dict[str, float] = {}
    for item in term or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UserError("--term", f"{item!r} is not NAME=VALUE", "e.g. --term energy=12.5", item)
        if name in terms:
            raise UserError(f"--term {name}", f"term {name!r} is given twice", "give each term once", item)
        try:
            terms[name] = float(value)
        except ValueError:
            raise UserError(f"--term {name}", f"the value of {name!r} is not a number: {value!r}",
                            "give a finite number, e.g. --term energy=12.5", item) from None
    if not abandon and not terms and cost is None:
        raise UserError("--term", "no cost given", "give --term NAME=VALUE for every term (or --cost VALUE for a task "
                        "with one term), or --abandon if the trial produced no cost")
    out, store = tell(run, trial, terms=terms, cost=cost, failed=failed, abandon=abandon, note_text=note_text,
                      series=series, wait=wait, note=note)
    if as_json:
        print_json_line(out)
        return
    c = console()
    if abandon:
        c.print(f"abandoned trial {trial}: kept as an error row; it is proposed again or replaced", markup=False)
    else:
        shown = ", ".join(f"{k}={v:g}" for k, v in out["terms"].items())
        c.print(f"told trial {trial}: cost {out['cost']:.6g} ({shown}){' · failed' if out['failed'] else ''}", markup=False)
    if out.get("problem"):
        note(out["problem"])
    if out["run_status"] == "complete":
        c.print(f"{store.dir} is complete. next: varisk report {store.dir}", markup=False)
    else:
        c.print(f"next: varisk ask {store.dir}", markup=False)
