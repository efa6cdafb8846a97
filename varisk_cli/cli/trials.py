"""`varisk trials RUN [--csv FILE | --json]`: the trials table out of the store (Optuna's
`trials_dataframe`), built by `varisk_cli.api.trials_columns` as the Python API's is."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer

from varisk_cli.cli.common import console, guarded, print_json


def _cell(v: Any) -> str:
    """CSV text of one value: floats in full precision (repr round-trips exactly), NaN as `nan`."""
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return str(v)


def write_csv(path: Path | None, cols: dict[str, Any]) -> str:
    """The columns as CSV text; written to ``path`` atomically (temporary file, fsync, rename)."""
    import csv
    import io
    import os

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(cols))
    n = len(next(iter(cols.values()))) if cols else 0
    for i in range(n):
        w.writerow([_cell(v[i].item() if hasattr(v[i], "item") else v[i]) for v in cols.values()])
    text = buf.getvalue()
    if path is not None:
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    return text


@guarded
def command(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    csv: Annotated[Path | None, typer.Option("--csv", help="Write the table as CSV to FILE (`-`: standard output).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON record per trial.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --csv FILE.")] = False,
) -> None:
    """Export RUN's trials: θ by name, total cost, every cost term, flags, seed, phase, criterion, κ."""
    from varisk_cli.api import trials_columns, trials_records
    from varisk_cli.errors import UserError
    from varisk_cli.store.run import RunStore, check_output_path

    if csv is not None and as_json:
        raise UserError("--csv/--json", "give one output format", "use --csv FILE or --json, not both")
    store = RunStore.open(run)
    if as_json:
        print_json([{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
                    for r in trials_records(store)])
        return
    cols = trials_columns(store)
    if csv is not None:
        if str(csv) == "-":
            typer.echo(write_csv(None, cols), nl=False)
            return
        check_output_path(csv, "--csv")
        if csv.exists() and not force:
            raise UserError("--csv", f"{csv} already exists", "give another file name, or --force to overwrite it")
        if not csv.parent.is_dir():
            raise UserError("--csv", f"the folder {csv.parent} does not exist", "create it first or give another path")
        write_csv(csv, cols)
        console().print(f"{store.n_trials} trials, {len(cols)} columns → {csv}", markup=False)
        return
    if store.n_trials == 0:  # an empty table says less than what gives the run its first trial
        console().print(f"{store.dir} has no trials yet: {store.no_trials_yet()}", markup=False, soft_wrap=True)
        return
    import numpy as np
    from rich.table import Table

    fixed = ["cost", "failed", "diverged", "phase", "criterion", "kappa"]
    # a term equal to the total (one term, weight 1) is the cost column already; a term named like a
    # fixed column (a uBot's `diverged` term, quickstart's `cost`) is headed "term <name>"
    same = [k for k in cols if k.startswith("term_") and np.array_equal(cols[k], cols["cost"], equal_nan=True)]
    terms = [k for k in cols if k.startswith("term_") and k not in same]
    shown = ["trial", *[k for k in cols if k.startswith("theta_")], "cost", *terms, *fixed[1:]]
    note = f"; cost = term {same[0].removeprefix('term_')}" if len(same) == 1 and len(store.term_names) == 1 else ""
    t = Table(title=f"trials of {store.dir} ({store.n_trials}; --csv FILE or --json for every column{note})")
    names = [k.removeprefix("theta_") for k in cols if k.startswith("theta_")]
    for k in shown:
        head = k.removeprefix("theta_").removeprefix("term_") if k.startswith(("theta_", "term_")) else k
        if k.startswith("term_") and (head in fixed or head in names or head == "trial"):
            head = f"term {head}"
        t.add_column(head)
    for i in range(store.n_trials):
        t.add_row(*[f"{cols[k][i]:.4g}" if isinstance(cols[k][i], float) else str(cols[k][i]) for k in shown])
    console().print(t, markup=False)
