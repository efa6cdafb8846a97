"""`varisk diff RUN_A RUN_B`: how two runs' resolved configs and provenance differ."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from varisk_cli.cli.common import console, guarded, print_json


def _text(v: Any) -> str:
    """A value in full: a differing value is never cut (the table folds long ones)."""
    return "—" if v is None else v if isinstance(v, str) else json.dumps(v, ensure_ascii=False)


@guarded
def command(
    run_a: Annotated[Path, typer.Argument(help="First run folder.")],
    run_b: Annotated[Path, typer.Argument(help="Second run folder.")],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output (values in full).")] = False,
) -> None:
    """Show the config keys and provenance entries (code version, libraries, host, command line,
    overrides, environment, user-module hash) in which RUN_A and RUN_B differ."""
    from varisk_cli.api import diff_runs
    from varisk_cli.store.run import RunStore

    d = diff_runs(RunStore.open(run_a), RunStore.open(run_b))
    if as_json:
        print_json(d)
        return
    from rich.table import Table

    c = console()
    a, b = d["runs"]
    for tag, r in (("A", a), ("B", b)):
        ext = f", extended {len(r['extensions'])}×" if r["extensions"] else ""
        c.print(f"{tag}: {r['run']} ({r['name']}, {r['status']}, {r['n_trials']} trials, created {r['created']}{ext})", markup=False)
    for what in ("config", "provenance"):
        if not d[what]:
            c.print(f"{what}: identical", markup=False)
            continue
        t = Table(title=f"{what}: {len(d[what])} difference(s)")
        for col in ("key", "A", "B"):
            t.add_column(col, overflow="fold")
        for row in d[what]:
            if "items" in row:  # two lists: the items that differ, each in full
                for it in row["items"]:
                    ia, ib = it["a_index"], it["b_index"]
                    where = (f"[{ib}] (only in B)" if ia is None else f"[{ia}] (only in A)" if ib is None
                             else f"[{ia}]" if ia == ib else f"[{ia}→{ib}]")
                    t.add_row(f"{row['key']}{where}", _text(it["a"]), _text(it["b"]))
            else:
                t.add_row(row["key"], _text(row["a"]), _text(row["b"]))
        c.print(t, markup=False)
