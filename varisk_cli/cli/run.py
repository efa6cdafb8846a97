"""`varisk run CFG [key.path=value ...]`: execute (or resume) an experiment, or a sweep with -m."""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from varisk_cli.cli.common import EXIT_INTERRUPTED, console, err_console, guarded, note, progress_reporter


@guarded
def command(
    config: Annotated[Path, typer.Argument(help="YAML experiment config (see configs/).")],
    overrides: Annotated[list[str] | None, typer.Argument(help="Overrides key.path=value, e.g. seed=3 algorithm.phases.1.trials=30; with -m, key=a,b,c or key=start:stop (the integers start..stop-1, as Python's range; not reselect's start:stop:count).")] = None,
    multirun: Annotated[bool, typer.Option("--multirun", "-m", help="Sweep: run the product of every override with several values (a,b,c or the integer range start:stop, stop excluded).")] = False,
    name_template: Annotated[str | None, typer.Option("--name-template", help="With -m: member names, e.g. '{name}-seed{seed}' (default: {name} plus -<key><value> per swept key).")] = None,
    sweep_name: Annotated[str | None, typer.Option("--sweep-name", help="With -m: the sweep folder under output.dir (default: <name>-sweep).")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue a run (or, with -m, every member of a sweep) that was interrupted.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing run of the same name.")] = False,
    workers: Annotated[int | None, typer.Option("--workers", min=1, help="Worker processes (implies --executor process unless given).")] = None,
    executor: Annotated[str | None, typer.Option("--executor", help="serial | process | dask.")] = None,
    address: Annotated[str | None, typer.Option("--address", help="Dask scheduler address, tcp://host:port.")] = None,
    seed: Annotated[int | None, typer.Option("--seed", min=0, help="Root seed (overrides `seed`).")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Run folder (default: output.dir/name); with -m, the sweep folder.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
    wait: Annotated[float, typer.Option("--wait", min=0, help="Seconds to wait for another writer of the run to finish.")] = 0.0,
    max_members: Annotated[int, typer.Option("--max-members", min=1, help="With -m: the most members a sweep may have (default 1000).")] = 1000,
    from_: Annotated[str | None, typer.Option("--from", help="Start from a policy another run selected: RUN:SELECTION[:ROW] (sets algorithm.start; rssgd, cmaes).")] = None,
) -> None:
    """Run the experiment of CONFIG; every rollout is stored in the run folder's HDF5 files."""
    from varisk_cli.errors import UserError

    given = list(overrides or [])
    extra = list(given)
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
    resume_cmd = shlex.join(["varisk", "run", str(config), *given, *_options(workers, executor, address, seed, out),
                             *(["-m"] if multirun else []), *(["--name-template", name_template] if name_template else []),
                             *(["--sweep-name", sweep_name] if sweep_name else []),
                             *(["--wait", f"{wait:g}"] if wait else []), *(["--from", from_] if from_ else []),
                             *(["--max-members", str(max_members)] if max_members != 1000 else []), "--resume"])
    if not multirun and (name_template or sweep_name):
        raise UserError("--name-template/--sweep-name", "these options name the members of a sweep", "add -m, or drop them")
    if multirun and from_:
        raise UserError("--from", "a sweep cannot start from a stored selection", "set algorithm.start in the config instead")
    try:
        if multirun:
            _sweep(config, extra, name_template, sweep_name, resume, force, out, quiet, wait, max_members)
        else:
            _single(config, extra, resume, force, out, quiet, wait, from_)
    except KeyboardInterrupt:
        err_console().print(f"interrupted: finished trials are stored; continue with: {resume_cmd}", markup=False)
        raise typer.Exit(EXIT_INTERRUPTED) from None


def _options(workers: int | None, executor: str | None, address: str | None, seed: int | None, out: Path | None) -> list[str]:
    opts: list[str] = []
    for flag, value in (("--workers", workers), ("--executor", executor), ("--address", address), ("--seed", seed), ("--out", out)):
        if value is not None:
            opts += [flag, str(value)]
    return opts


def _invocation(config: Path, overrides: list[str]) -> dict[str, str]:
    """Provenance of the command: the process' command line, the config file and its sha256, and
    the overrides applied on top of it."""
    import hashlib
    import json

    try:
        digest = hashlib.sha256(config.read_bytes()).hexdigest()
    except OSError:
        digest = "unreadable"
    return {"command": shlex.join(sys.argv), "cwd": os.getcwd(), "config_file": str(config.resolve()),
            "config_file_sha256": digest, "overrides": json.dumps(overrides)}


def _single(config: Path, extra: list[str], resume: bool, force: bool, out: Path | None, quiet: bool, wait: float,
            from_: str | None = None) -> None:
    from varisk_cli.config import load_config, parse, resolve
    from varisk_cli.runner import execute, run_dir_for

    cfg = load_config(config, extra)
    if from_ is not None:  # --from replaces the config's own start (algorithm.start / theta0)
        data = cfg.to_dict()
        data["algorithm"] = {**data["algorithm"], "start": from_}
        if "theta0" in data["algorithm"]:
            data["algorithm"]["theta0"] = []
        cfg = resolve(parse(data))
    run_dir = run_dir_for(cfg, out)
    with progress_reporter(cfg.name, quiet) as progress:
        result = execute(cfg, run_dir, resume=resume, force=force, progress=progress, invocation=_invocation(config, extra),
                         note=note, wait=wait)
    if not quiet:
        _done(result, resume)


def _done(result: Any, resume: bool, hint: bool = True) -> None:
    c = console()
    if result.extended_from is not None:
        c.print(f"extended {result.run_dir} from a budget of {result.extended_from} to {result.n_trials} trials "
                "(recorded in the run's `extensions` attribute; end-of-run selections made again)", markup=False)
    if resume and result.resumed_from == result.n_trials and not result.selections:
        c.print(f"{result.run_dir}: already complete ({result.n_trials} trials) — nothing to do", markup=False)
    else:
        what = f"resumed after {result.resumed_from} trials, " if resume else ""
        c.print(f"[bold green]done[/] {result.run_dir}: {what}{result.n_trials} trials in {result.seconds:.1f} s")
    if hint:
        c.print(f"next: varisk report {result.run_dir}   |   varisk reselect {result.run_dir} --kappa 2", markup=False)


def _sweep(config: Path, extra: list[str], template: str | None, sweep_name: str | None, resume: bool, force: bool,
           out: Path | None, quiet: bool, wait: float, max_members: int = 1000) -> None:
    """Validate every member first (nothing is written when one is wrong), record the sweep, then
    run the members one after another, each through its configured executor."""
    from varisk_cli import sweep
    from varisk_cli.config import load_config, slug_ok
    from varisk_cli.errors import UserError
    from varisk_cli.executors import make_executor
    from varisk_cli.runner import check_target, execute
    from varisk_cli.store.run import is_run

    fixed, found = sweep.axes(extra, max_members)  # counts the members before building any
    base = load_config(config, fixed)
    members, found = sweep.members(base.name, extra, template, max_members)
    if sweep_name is not None and not slug_ok(sweep_name):
        raise UserError("--sweep-name", "a sweep name may hold letters, digits and _ . - only", "e.g. --sweep-name pendulum-seeds", sweep_name)
    folder = out or Path(base.output.dir) / (sweep_name or f"{base.name}-sweep")
    cfgs = [load_config(config, list(m.overrides)) for m in members]
    data = sweep.record(config=str(config), command=sys.argv, template=template or sweep.default_template(found),
                        fixed=fixed, found=found, members_=members)
    if sweep.is_sweep(folder):
        old = sweep.read_record(folder)
        # --resume may give a sweep more members (every old one kept, by name) or more trials in the
        # last phase (each member is then extended, as a run's --resume extends it)
        grows = resume and {m["name"] for m in old["members"]} <= {m.name for m in members}
        if [m["overrides"] for m in old["members"]] != [m["overrides"] for m in data["members"]] and not force and not grows:
            raise UserError("-m", f"{folder} holds a sweep with other members",
                            "give --sweep-name for a new sweep, --resume to extend it (every member it has kept, by "
                            "name), or --force to replace the members it shares with this one")
    elif folder.exists() and any(folder.iterdir()) and not force:
        raise UserError("--sweep-name", f"{folder} already exists and is not a sweep folder", "give another --sweep-name or --out")
    # with --resume, a member the interrupted sweep had not reached yet starts from scratch
    again = [resume and is_run(folder / m.name) for m in members]
    for cfg, m, r in zip(cfgs, members, again, strict=True):
        check_target(cfg, folder / m.name, r, force)
    sweep.write_record(folder, data)
    c = console()
    if not quiet:
        c.print(f"sweep {folder}: {len(members)} runs over " + ", ".join(f"{k} ∈ {{{', '.join(v)}}}" for k, v in found), markup=False)
    kinds = {(cfg.executor.kind, cfg.executor.workers, cfg.executor.address) for cfg in cfgs}
    shared = make_executor(cfgs[0].executor.kind, cfgs[0].executor.workers, cfgs[0].executor.address) if len(kinds) == 1 else None
    try:
        for i, (cfg, m, r) in enumerate(zip(cfgs, members, again, strict=True)):
            with progress_reporter(f"({i + 1}/{len(members)}) {m.name}", quiet) as progress:
                result = execute(cfg, folder / m.name, resume=r, force=force, executor=shared, progress=progress,
                                 invocation=_invocation(config, list(m.overrides)) | {"sweep": str(folder.resolve())},
                                 note=note, wait=wait)
            if not quiet:
                _done(result, r, hint=False)
    finally:
        if shared is not None:
            shared.close()
    if not quiet:
        c.print(f"next: varisk report {folder}   (aggregates the {len(members)} runs)", markup=False)
