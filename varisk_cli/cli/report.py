"""`varisk report RUN [RUN ...]`: terminal summary, PNG figures and one offline HTML page."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

import typer

from varisk_cli.cli.common import console, escape, guarded, print_json


def _progress_lines(quiet: bool) -> Callable[[str], None]:
    """A line on standard error as each step of the report starts (it takes seconds), with the time so far."""
    start = time.perf_counter()

    def step(text: str) -> None:
        if not quiet:
            sys.stderr.write(f"report: {text} ({time.perf_counter() - start:.1f} s)\n")
            sys.stderr.flush()

    return step


@guarded
def command(
    runs: Annotated[list[Path], typer.Argument(help="One or more run folders, or a sweep folder (varisk run -m).")],
    out: Annotated[Path | None, typer.Option("--out", help="Output folder (default: RUN/report, SWEEP/report, or for several runs report-<run>-<run>... next to the first run, e.g. results/report-a-b).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress lines (on standard error; --json prints none either).")] = False,
) -> None:
    """Summarise RUNS in the terminal and write figures + index.html; runs that differ only in seed
    are also aggregated (per-κ picks and evaluations as mean ± sd over seeds)."""
    from varisk_cli import sweep
    from varisk_cli.report.build import build_report
    from varisk_cli.store.run import RunStore, check_output_path, is_run

    paths: list[Path] = []
    missing: list[Path] = []
    for r in runs:
        if sweep.is_sweep(r) and not is_run(r):
            members = sweep.member_dirs(r)
            paths += [m for m in members if is_run(m)]
            missing += [m for m in members if not is_run(m)]
        else:
            paths.append(r)
    if not paths:
        from varisk_cli.errors import UserError

        raise UserError("RUN", f"the sweep {runs[0]} has no finished member yet", f"run it first: {' '.join(sweep.read_record(runs[0])['command'])}")
    if out is not None:
        check_output_path(out / "index.html", "--out")
    stores = [RunStore.open(r) for r in paths]
    single_sweep = len(runs) == 1 and sweep.is_sweep(runs[0])
    target = out or (runs[0] / "report" if single_sweep else stores[0].dir / "report" if len(stores) == 1
                     else _comparison_folder([s.dir for s in stores]))
    result = build_report(stores, target, _progress_lines(quiet or as_json))
    if missing:
        result["missing_members"] = [str(m) for m in missing]
    if as_json:
        print_json(result)
        return
    from rich.table import Table

    c = console()
    by_dir = {str(st.dir): st for st in stores}
    for s in result["runs"]:
        if "name" not in s:
            continue
        if not s["n_trials"] and s["run"] in by_dir:  # no table of empty phases: what gives it a trial
            c.print(f"{s['name']} ({s['task']}, {s['algorithm']}) has no trials yet: {by_dir[s['run']].no_trials_yet()}",
                    markup=False, soft_wrap=True)
            continue
        t = Table(title=f"{s['name']} ({s['task']}, {s['algorithm']}, {s['n_trials']} trials, {s['failed']} failed)")
        for col in ("phase", "criterion", "trials", "failed", "mean cost", "min cost"):
            t.add_column(col)
        for p in s["phases"]:
            t.add_row(str(p["phase"]), p["criterion"], str(p["trials"]), str(p["failed"]),
                      "—" if p["mean_cost"] is None else f"{p['mean_cost']:.4g}", "—" if p["min_cost"] is None else f"{p['min_cost']:.4g}")
        c.print(t, markup=False)
        if s.get("resume"):
            c.print(f"interrupted (no process is writing it): continue with {s['resume']}", markup=False)
        if s.get("pending"):
            from varisk_cli.report.build import pending_text

            c.print(f"status {s['status']}: pending trials {pending_text(s['pending'])}", markup=False)
        if s["best"]:
            theta = ", ".join(f"{k}={v:.4g}" for k, v in s["best"]["theta"].items())
            c.print(f"best trial {s['best']['trial']}: cost {s['best']['cost']:.4g} at {theta}")
        chk = s.get("model_check") or {}
        if chk.get("mean_warning"):
            c.print(f"[bold yellow]model check:[/] {chk['mean_warning']}.")
        if chk.get("warning"):
            c.print(f"[bold yellow]model check:[/] {chk['warning']}.")
        elif "coverage_2sd" in chk:
            c.print(f"model check ({chk['n']} held-out points): {chk['coverage_2sd']:.0%} within ± 2 sd, "
                    f"NLPD {chk['nlpd']:.3g} nats/point")
        # a pick flagged on the run's model (the report's check) or by its own model when it was made
        flagged = {(e["selection"], e["kappa"]): e["why"] for e in (s.get("model") or {}).get("extrapolation", []) if e["flag"]}
        for r in s.get("selections", []):
            theta = ", ".join(f"{k}={v:.4g}" for k, v in r["theta"].items())
            c.print(f"selection {r['selection']} ({r['label']}: {r['text']}): {theta} "
                    f"→ predicted {r['pred_mean']:.4g} ± {r['pred_sd']:.3g}", markup=False)
            why = r["extrapolates"] or flagged.get((r["selection"], r["kappa"]), "")
            if why:
                c.print(f"[bold yellow]  ! extrapolated:[/] {escape(why)}; the predicted mean and sd there are the "
                        f"model's guess, not evidence — evaluate it (varisk evaluate {s['run']} --selection "
                        f"{r['selection']} --repeats 10)")
    for g in next((s.get("across_seeds", []) for s in result["runs"] if "across_seeds" in s), []):
        t = Table(title=f"across seeds: {g['label']} ({len(g['seeds'])} seeds: {', '.join(map(str, g['seeds']))})")
        for col in ("κ", *[f"θ* {n}" for n in stores[0].theta_names], "predicted mean", "evaluated mean", "evaluated sd", "failed"):
            t.add_column(col)
        from varisk_cli.report.aggregate_plots import theta_cell

        for r in g["picks"]:
            t.add_row(f"{r['kappa']:g}", *[theta_cell(r, n) for n in r["theta"]], _pm(r["pred_mean"]), _pm(r["eval_mean"]),
                      _pm(r["eval_sd"]), f"{r['failed']}/{r['rollouts']}")
        c.print(t)
        for r in g["picks"]:  # every seed's pick where they split: the mean ± sd would be no seed's θ*
            if r["multimodal"]:
                each = "; ".join(f"seed {p['seed']}: " + ", ".join(f"{k}={v:.3g}" for k, v in p["theta"].items())
                                 for p in r["per_seed"])
                c.print(f"κ={r['kappa']:g}: the seeds' θ* fall into {len(r['clusters'])} clusters (θ* cells: each "
                        f"cluster's mean and its number of seeds) — {each}", markup=False)
        fb = g["final_curve"]
        if fb["median"] is not None and math.isfinite(fb["median"]):
            what = "predicted mean at the incumbent" if g["curve_kind"] == "incumbent" else "running median of the costs"
            c.print(f"{what} at the last trial: median over seeds {fb['median']:.4g} "
                    f"(quartiles {fb['q25']:.4g} … {fb['q75']:.4g})", markup=False)
    for m in result.get("missing_members", []):
        c.print(f"not run yet (left out): {m}", markup=False)
    c.print(f"report: {result['html']}", markup=False)


def _comparison_folder(dirs: list[Path]) -> Path:
    """Where a report of several runs goes by default: next to the first run (under results/,
    not the working directory), named after the runs: ``results/report-a-b``."""
    names = [d.name or d.resolve().name for d in dirs]
    name = "report-" + "-".join(names)
    if len(name) > 100:
        name = f"report-{names[0]}-and-{len(names) - 1}-more"
    return (dirs[0] if dirs[0].name else dirs[0].resolve()).parent / name


def _pm(d: dict[str, float]) -> str:
    if not math.isfinite(d["mean"]):
        return "—"
    return f"{d['mean']:.4g}" + (f" ± {d['sd']:.2g}" if math.isfinite(d["sd"]) else "")
