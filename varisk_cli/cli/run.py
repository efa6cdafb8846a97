"""`varisk run CFG [key.path=value ...]`: execute (or resume) an experiment."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from varisk_cli.cli.common import console, guarded, note, progress_reporter


@guarded
def command(
    config: Annotated[Path, typer.Argument(help="YAML experiment config (see configs/).")],
    overrides: Annotated[list[str] | None, typer.Argument(help="Overrides key.path=value, e.g. seed=3 algorithm.phases.1.trials=30.")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue a run that was interrupted.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing run of the same name.")] = False,
    workers: Annotated[int | None, typer.Option("--workers", min=1, help="Worker processes (implies --executor process unless given).")] = None,
    executor: Annotated[str | None, typer.Option("--executor", help="serial | process | dask.")] = None,
    address: Annotated[str | None, typer.Option("--address", help="Dask scheduler address, tcp://host:port.")] = None,
    seed: Annotated[int | None, typer.Option("--seed", min=0, help="Root seed (overrides `seed`).")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Run folder (default: output.dir/name).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
    wait: Annotated[float, typer.Option("--wait", min=0, help="Seconds to wait for another writer of the run to finish.")] = 0.0,
) -> None:
    """Run the experiment of CONFIG; every rollout is stored in the run folder's HDF5 files."""
    from varisk_cli.config import load_config
    from varisk_cli.runner import execute, run_dir_for

    extra = list(overrides or [])
    if seed is not None:
        extra.append(f"seed={seed}")
    if executor is not None:
        extra.append(f"executor.kind={executor}")
    elif workers is not None and workers > 1:
        extra.append("executor.kind=process")
    if workers is not None:
        extra.append(f"executor.workers={workers}")
    if address is not None:
        extra.append(f"executor.address={address}")
    cfg = load_config(config, extra)
    run_dir = run_dir_for(cfg, out)
    with progress_reporter(cfg.name, quiet) as progress:
        result = execute(cfg, run_dir, resume=resume, force=force, progress=progress, note=note, wait=wait)
    if not quiet:
        c = console()
        what = f"resumed after {result.resumed_from} trials, " if resume else ""
        c.print(f"[bold green]done[/] {result.run_dir}: {what}{result.n_trials} trials in {result.seconds:.1f} s")
        c.print(f"next: varisk report {result.run_dir}   |   varisk reselect {result.run_dir} --kappa 2")
