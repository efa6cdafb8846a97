"""`varisk verify RUN` (every file, every checksum, the index against the files) and `varisk repair
RUN` (rebuild a damaged or lost run.h5 from the shards, record files and run.json)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from varisk_cli.cli.common import EXIT_USAGE, console, err_console, guarded, note, print_json


@guarded
def verify(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print problems and notes as JSON.")] = False,
) -> None:
    """Check every file of RUN: each dataset read (Fletcher-32), each checksum, cost = Σ w·terms,
    and the index against the shards and record files. Exit 0 when all is well, 2 naming what is
    wrong."""
    from varisk_cli.errors import UserError
    from varisk_cli.store.run import verify_run
    from varisk_cli.store.schema import INDEX, SHARDS, SIDECAR

    path = run.parent if run.name == INDEX and run.is_file() else run
    if not path.is_dir() or not any((path / p).exists() for p in (INDEX, SIDECAR, SHARDS)):
        raise UserError("RUN", f"{path} is not a run folder (no run.h5, run.json or shards/ in it)",
                        "give the folder `varisk run` wrote; `varisk ls` lists runs")
    problems, notes, files, checks = verify_run(path)
    if as_json:
        print_json({"run": str(path), "ok": not problems, "problems": problems, "notes": notes, "files": files,
                    "checksums": checks})
    else:
        for msg in notes:
            note(msg)
        if problems:
            err = err_console()
            err.print(f"{path}: {len(problems)} problem(s):", markup=False)
            for msg in problems:
                err.print(f"  - {msg}", markup=False)
            err.print(f"`varisk repair {path}` rebuilds run.h5 and moves damaged files to quarantine/; "
                      "`varisk run CONFIG --resume` then runs again what they held", markup=False)
        else:
            console().print(f"{path}: ok ({files} files, {checks} checksums verified)", markup=False)
    if problems:
        raise typer.Exit(EXIT_USAGE)


@guarded
def repair(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    wait: Annotated[float, typer.Option("--wait", min=0, help="Seconds to wait for another writer of the run to finish.")] = 0.0,
) -> None:
    """Rebuild RUN's index (run.h5) from its shards, record files and run.json, moving damaged
    files to quarantine/ (what `--resume` does first, without running anything)."""
    from varisk_cli.store.lock import RunLock
    from varisk_cli.store.run import RunStore
    from varisk_cli.store.schema import INDEX, LOCK

    path = run.parent if run.name == INDEX and run.is_file() else run
    store = RunStore.open(path, repair=True)
    with RunLock(store.dir / LOCK, wait=wait, command="varisk repair", note=note):
        store = RunStore.open(path, repair=True)  # again, under the lock
        n, notes = store.rebuild_index()
    for msg in notes:
        note(msg)
    store = RunStore.open(path)
    status = store.attrs.get("status")
    c = console()
    c.print(f"repaired {path}: {n} trials, status {status}, end-of-run steps done: "
            f"{', '.join(store.end_steps()) or 'none'}", markup=False)
    if status != "complete":
        c.print(f"next: varisk run CONFIG --resume   (runs what is missing; CONFIG: `varisk show {path} --config`)",
                markup=False)
