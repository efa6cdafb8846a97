"""`varisk ls`, `varisk show RUN`, `varisk tasks`: look at what exists."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Annotated, Any

import typer

from varisk_cli.cli.common import console, guarded, print_json


def _summary(store: Any) -> dict[str, Any]:
    import numpy as np

    t = store.trials()
    cost = np.asarray(t["cost"], dtype=float)
    finite = cost[np.isfinite(cost)]
    best = int(np.nanargmin(cost)) if finite.size else None
    a = store.attrs
    status = store.status()
    resume = {"resume": store.resume_command()} if status == "interrupted" else {}
    from varisk_cli.asktell import pending_summary

    return {
        "run": str(store.dir), "name": a.get("name"), "task": a.get("task"), "algorithm": a.get("algorithm"),
        "status": status, "pending": pending_summary(store) if a.get("task") == "external" else None,
        "created": a.get("created"), "seed": int(a.get("seed", 0)),
        "n_trials": store.n_trials, "failed": int(np.sum(t["failed"])), "diverged": int(np.sum(t["diverged"])),
        # a failed episode has a cost (the robot fell); a failed call has none (the function raised)
        "failed_episodes": int(np.sum(np.asarray(t["failed"], dtype=bool) & np.isfinite(cost))),
        "errors": int(np.sum(np.asarray(t["failed"], dtype=bool) & ~np.isfinite(cost))),
        "best_trial": best, "best_cost": float(cost[best]) if best is not None else None,
        "best_theta": dict(zip(store.theta_names, map(float, t["theta"][best]), strict=True)) if best is not None else None,
        "selections": store.selection_ids(), "evaluations": store.evaluation_ids(), **resume,
    }


@guarded
def ls(
    folder: Annotated[Path, typer.Argument(help="Folder holding run folders.")] = Path("results"),
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """List the runs under FOLDER (default results/), the members of sweep folders (varisk run -m)
    among them; FOLDER may be a sweep folder itself."""
    from varisk_cli import sweep
    from varisk_cli.errors import UserError
    from varisk_cli.store.run import RunStore, is_run

    if not folder.is_dir():
        raise UserError("FOLDER", f"{folder} is not a folder", "give the folder that holds your runs (default results/)")
    rows, broken, pending = [], [], []
    places = [folder] if sweep.is_sweep(folder) and not is_run(folder) else sorted(x for x in folder.iterdir() if x.is_dir())
    for p in places:
        if sweep.is_sweep(p) and not is_run(p):
            try:
                members = sweep.member_dirs(p)
            except UserError as exc:
                broken.append({"run": str(p), "error": exc.message})
                continue
            found = [m for m in members if is_run(m)]
            pending += [str(m) for m in members if not is_run(m)]
        else:
            found = [p] if is_run(p) else []
        for m in found:
            try:
                rows.append(_summary(RunStore.open(m)) | ({"sweep": str(p)} if m != p else {}))
            except UserError as exc:
                broken.append({"run": str(m), "error": exc.message})
    if as_json:
        print_json({"runs": rows, "unreadable": broken, "not_run_yet": pending})
        return
    from rich.table import Table

    table = Table(title=f"runs in {folder}")
    from varisk_cli.asktell import format_age

    for col in ("name", "task", "algorithm", "trials", "failed episodes", "errors", "best cost", "status", "pending", "created"):
        table.add_column(col)
    for r in rows:
        best = "—" if r["best_cost"] is None else f"{r['best_cost']:.4g}"
        waits: dict[str, Any] | None = r["pending"]  # type: ignore[assignment]
        pend = "—" if waits is None else f"{waits['pending']}" + (f" (oldest {format_age(waits['age_s'])})" if waits["pending"] else "")
        name = f"{Path(r['sweep']).name}/{Path(r['run']).name}" if "sweep" in r else str(r["name"])
        table.add_row(name, str(r["task"]), str(r["algorithm"]), str(r["n_trials"]), str(r["failed_episodes"]),
                      str(r["errors"]), best, str(r["status"]), pend, str(r["created"]))
    c = console()
    c.print(table, markup=False)
    c.print("failed episodes: the episode ran and failed (e.g. the robot fell; the cost is stored); errors: no cost "
            "(a user function raised or returned NaN, a command failed or gave no answer; `varisk show RUN --trial N` "
            "shows the error text)", markup=False)
    for r in rows:
        if r["status"] == "interrupted":
            c.print(f"interrupted: {r['run']} (no process is writing it); continue with: {r['resume']}", markup=False)
    for b in broken:
        c.print(f"unreadable: {b['run']}: {b['error']}", markup=False)
    if pending:
        c.print(f"sweep members not run yet: {', '.join(pending)}", markup=False)


@guarded
def show(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    trial: Annotated[int | None, typer.Option("--trial", help="Show one trial and its stored time series.")] = None,
    config: Annotated[bool, typer.Option("--config", help="Print the stored (resolved) config YAML.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Summarise RUN: config, provenance, trials, selections."""
    import numpy as np
    from rich.markup import escape

    from varisk_cli.store.run import RunStore

    store = RunStore.open(run)
    if config:
        typer.echo(store.config_yaml, nl=False)
        return
    if trial is not None:
        series = store.rollout(trial)
        t = store.trials()
        row = {k: (v[trial].tolist() if isinstance(v[trial], np.ndarray) else
                   v[trial].item() if isinstance(v[trial], np.generic) else v[trial]) for k, v in t.items()}
        row["theta"] = dict(zip(store.theta_names, row["theta"], strict=True))
        row["terms"] = dict(zip(store.term_names, row["terms"], strict=True))
        row["failed"], row["diverged"] = bool(row["failed"]), bool(row["diverged"])
        for key in ("info", "rollout_info"):
            row[key] = json.loads(row[key]) if row[key] else {}
        row["series"] = {k: {"shape": list(v.shape), "min": float(np.min(v)) if v.size else None,
                             "max": float(np.max(v)) if v.size else None} for k, v in series.items()}
        if as_json:
            print_json(row)
        else:
            c = console()
            for k, v in row.items():
                c.print(f"[bold]{k}[/]: {escape(json.dumps(v, default=str, ensure_ascii=False))}")
        return
    summary = _summary(store)
    summary["provenance"] = store.provenance()
    summary["weights"] = store.weights
    # each `--resume` that added trials: budget before and after, trials, selections then, time, command
    summary["extensions"] = json.loads(str(store.attrs.get("extensions", "[]")))
    if as_json:
        print_json(summary)
        return
    c = console()
    for k, v in summary.items():
        if k == "pending" and v is None:  # only external runs have trials pending outside varisk
            continue
        c.print(f"[bold]{k}[/]: {escape(str(v) if not isinstance(v, dict) else json.dumps(v, default=str, ensure_ascii=False))}")


@guarded
def tasks(as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False) -> None:
    """List the registered tasks with their policy kinds, cost terms and parameters."""
    from varisk_cli.tasks.registry import get_task_class, task_names

    rows: list[dict[str, Any]] = []
    for name in task_names():
        cls = get_task_class(name)
        params = {f: {"default": repr(fl.default if fl.default is not dataclasses.MISSING else fl.default_factory()),  # type: ignore[operator]
                      "doc": fl.metadata.get("doc", "")} for f, fl in cls.param_fields().items()}
        rows.append({"name": name, "summary": cls.summary, "policies": list(cls.policy_kinds),
                     "terms": dict(cls.cost_terms), "weights": dict(cls.default_weights), "params": params})
    if as_json:
        print_json(rows)
        return
    from rich.table import Table

    table = Table(title="tasks (parameters: task.params, with defaults; `varisk tasks --json` has their descriptions)")
    for col in ("name", "policies", "cost terms", "parameters", "summary"):
        table.add_column(col, overflow="fold")
    for r in rows:
        shown = ", ".join(f"{k}={v['default']}" for k, v in r["params"].items()) or "—"
        table.add_row(r["name"], ", ".join(r["policies"]), ", ".join(r["terms"]) or "(from params.terms)", shown, r["summary"])
    console().print(table, markup=False)


@guarded
def algorithms(as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False) -> None:
    """List the algorithms, their settings and the criteria their phases may use (with defaults)."""
    from rich.markup import escape

    from varisk_cli.algorithms.registry import algorithm_names, get_algorithm_class

    rows: list[dict[str, Any]] = []
    for name in algorithm_names():
        cls = get_algorithm_class(name)
        rows.append({"name": name, "doc": (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else "",
                     "settings": {k: {"default": d, "doc": doc} for k, (d, doc) in cls.settings_doc.items()},
                     "phases": {c: {k: {"default": d, "doc": doc} for k, (d, doc) in s.items()} for c, s in cls.phase_doc.items()}})
    if as_json:
        print_json(rows)
        return
    c = console()
    for r in rows:
        c.print(f"[bold]{r['name']}[/]: {escape(r['doc'])}")
        for k, v in r["settings"].items():
            c.print(f"    {k} = {v['default']!r}: {v['doc']}", markup=False)
        for crit, settings in r["phases"].items():
            keys = ", ".join(f"{k}={v['default']!r}" for k, v in settings.items()) or "no settings"
            c.print(f"    phase criterion {crit}: {keys}", markup=False)
