"""Assemble a report for one or more runs: figures on disk, an HTML page, a JSON-able summary."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.report import plots
from varisk_cli.report.data import grid_statistics, trial_summary
from varisk_cli.report.files import write_text
from varisk_cli.report.html import figure, page, table
from varisk_cli.store.run import RunStore

Progress = Callable[[str], None]


def _silent(step: str) -> None:
    pass


def run_sections(store: RunStore, out: Path, tag: str | None = None,
                 progress: Progress = _silent) -> tuple[list[tuple[str, str]], dict[str, Any]]:
    """HTML sections and the summary of one run; figures go to ``out``, prefixed by ``tag`` (default:
    the run name; `build_report` makes tags unique when runs share a name). ``progress(step)`` is
    called as each step starts (the CLI prints a line: a report takes seconds)."""
    progress("trials and learning curve")
    summary = trial_summary(store)
    name = tag or str(summary["name"])
    t = store.trials()
    figures: list[tuple[Path, str]] = []
    cost = np.asarray(t["cost"], dtype=float)
    from varisk_cli.report.model_data import incumbent_curve

    inc = incumbent_curve(store)
    lc = plots.learning_curve(cost, np.asarray(t["failed"]), np.asarray(t["phase"]), out / f"{name}_learning.png",
                              f"{name}: cost per trial", inc)
    figures.append((lc, "Cost of each trial (one noisy rollout; × failed) and the running median of the costs"
                        + ("; black: the model's predicted mean cost at its incumbent (the trial it rates best) after "
                           "each decision, band ± 2 c* (uncertainty of that mean) — the estimate of the best policy's "
                           "expected cost, not the luckiest draw" if inc is not None else
                           " (the run stored no model snapshots, so there is no model estimate of the best policy)")
                        + ". Dashed lines separate the phases."))
    if inc is not None:
        summary["incumbent"] = {"trial": inc["trial"].tolist(), "pred_mean": inc["mean"].tolist(),
                                "latent_sd": inc["latent_sd"].tolist()}
    stats = grid_statistics(store)
    if stats is not None and stats["theta"].shape[1] <= 2:
        from varisk_cli.factory import make_policy
        from varisk_cli.offline import stored_config

        policy = make_policy(stored_config(store).to_dict()["policy"])
        stats["labels"] = [policy.label(n) for n in stats["names"]]
        g = plots.grid_figure(stats, out / f"{name}_grid.png", f"{name}: sample mean and sd per grid point")
        lo_n, hi_n = int(stats["n"].min()), int(stats["n"].max())
        figures.append((g, f"Sample mean and sd of the cost at each of {len(stats['theta'])} grid points "
                           f"({lo_n if lo_n == hi_n else f'{lo_n} to {hi_n}'} rollouts each)."))
        summary["grid"] = {"points": len(stats["theta"]), "best_mean_theta": stats["theta"][int(np.nanargmin(stats["mean"]))].tolist(),
                           "best_mean": float(np.nanmin(stats["mean"]))}
    from varisk_cli.report import extras

    extra_sections, extra_figs, extra_summary = extras.sections(store, out, name, progress)
    figures += extra_figs
    summary.update(extra_summary)
    summary["figures"] = [str(p) for p, _ in figures] + list(summary.get("figure_files", {}).values())

    overview = table(["field", "value"], [
        ("task", summary["task"]), ("algorithm", summary["algorithm"]), ("status", summary["status"]),
        *([("continue with", summary["resume"])] if summary.get("resume") else []),
        ("trials", summary["n_trials"]), ("failed", summary["failed"]), ("diverged", summary["diverged"]),
        *([("pending trials", pending_text(summary["pending"]))] if summary.get("pending") else []),
        ("weights", ", ".join(f"{k}={v:g}" for k, v in summary["weights"].items())),
        ("best trial", None if summary["best"] is None else summary["best"]["trial"]),
        ("best cost", None if summary["best"] is None else summary["best"]["cost"]),
        ("best θ", None if summary["best"] is None else ", ".join(f"{k}={v:.4g}" for k, v in summary["best"]["theta"].items())),
    ])
    phases = table(["phase", "criterion", "trials", "failed", "mean cost", "min cost"],
                   [(p["phase"], p["criterion"], p["trials"], p["failed"], p["mean_cost"], p["min_cost"]) for p in summary["phases"]], left=2)
    figs = "".join(figure(p, cap) for p, cap in figures)
    sections = [(f"{name}: overview", overview + phases), (f"{name}: figures", figs), *extra_sections]
    return sections, summary


def pending_text(p: dict[str, Any]) -> str:
    """'2 (oldest asked 3.1 h ago)': an external run's trials asked and not yet told."""
    from varisk_cli.asktell import format_age

    return f"{p['pending']}" + (f" (oldest asked {format_age(p['age_s'])} ago, {p['oldest']})" if p["pending"] else "")


def build_report(stores: list[RunStore], out: Path, progress: Progress = _silent) -> dict[str, Any]:
    """Write figures and ``index.html`` into ``out``; return the summary (what ``--json`` prints).

    ``progress(step)`` is called as each step starts, e.g. ``"run 1/2 quickstart: cost model"``."""
    out.mkdir(parents=True, exist_ok=True)
    sections: list[tuple[str, str]] = []
    summaries = []
    names = [str(s.attrs.get("name")) for s in stores]
    for i, store in enumerate(stores):
        tag = f"{names[i]}-{i}" if names.count(names[i]) > 1 else names[i]
        prefix = f"run {i + 1}/{len(stores)} {tag}: " if len(stores) > 1 else ""

        def step(text: str, prefix: str = prefix) -> None:
            progress(prefix + text)

        s, summary = run_sections(store, out, tag, step)
        sections += s
        summaries.append(summary)
    if len(stores) > 1:
        from varisk_cli.report import aggregate_plots, extras

        progress("comparison and seed aggregates")
        cmp_sections, cmp_summary = extras.comparison(stores, out)
        seed_sections, seed_summary = aggregate_plots.sections(stores, out)
        sections = seed_sections + cmp_sections + sections
        if seed_summary:
            cmp_summary["across_seeds"] = seed_summary
        summaries.append(cmp_summary)
    named = [str(s["name"]) for s in summaries if "name" in s]
    title = "varisk report: " + (", ".join(named) if len(named) <= 4 else f"{len(named)} runs ({named[0]} … {named[-1]})")
    meta = " | ".join(f"{s['name']}: {s['run']}" for s in summaries if "run" in s)
    html_path = out / "index.html"
    progress("index.html")
    write_text(html_path, page(title, sections, meta))
    return {"html": str(html_path), "runs": summaries}
