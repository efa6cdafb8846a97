"""The across-seeds section of a report (`varisk report SWEEP` or several runs): figures and tables
of `aggregate`."""

from __future__ import annotations

import html as _html
import math
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.report import aggregate
from varisk_cli.report.files import save_figure
from varisk_cli.report.html import figure, table
from varisk_cli.report.plots import _plt
from varisk_cli.store.run import RunStore

_COLOURS = ("#4477aa", "#ee6677", "#228833", "#ccbb44", "#66ccee", "#aa3377", "#bbbbbb")


def _pm(d: dict[str, float], fmt: str = ".4g") -> str:
    if not math.isfinite(d["mean"]):
        return "—"
    return f"{d['mean']:{fmt}}" + (f" ± {d['sd']:.2g}" if math.isfinite(d["sd"]) else "")


def curves_figure(groups: list[dict[str, Any]], path: Path, title: str) -> Path:
    """Median (line) and quartiles (band) over seeds of `aggregate.run_curve`, one colour per group."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    kinds = set()
    for i, g in enumerate(groups):
        q = aggregate.curve_quartiles(g["stores"])
        kinds.add(q["kind"])
        col = _COLOURS[i % len(_COLOURS)]
        ax.fill_between(q["trial"], q["q25"], q["q75"], color=col, alpha=0.2, lw=0)
        ax.plot(q["trial"], q["median"], "-", color=col, lw=1.6, label=f"{g['label']} ({len(g['stores'])} seeds)")
    ax.set_xlabel("trial")
    ax.set_ylabel("predicted mean cost at the incumbent" if kinds == {"incumbent"} else "running median of the costs")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper right", title="median, band: quartiles", title_fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def theta_cell(row: dict[str, Any], name: str) -> str:
    """θ* of one parameter over the seeds: mean ± sd when the picks form one cluster, else each
    cluster's mean and its number of seeds (``0.25 (3) | 0.75 (2)``): a mean over two basins is no
    seed's pick."""
    if not row.get("multimodal"):
        return _pm(row["theta"][name])
    return " | ".join(f"{c['theta'][name]:.3g} ({len(c['seeds'])})" for c in row["clusters"])


def strip_figure(groups: list[dict[str, Any]], tables: list[list[dict[str, Any]]], names: list[str],
                 path: Path, title: str, bounds: tuple[np.ndarray, np.ndarray] | None = None) -> Path:
    """Every seed's θ* per κ (one dot per seed, one panel per parameter, groups side by side): the
    picks themselves, so two basins show as two clumps rather than a mean between them; the x axis
    spans the policy's bounds (lower, upper) when given."""
    plt = _plt()
    d = len(names)
    fig, axes = plt.subplots(1, d, figsize=(max(4.5, 3.6 * d), 0.5 * max(len(t) for t in tables) + 2.2), dpi=110,
                             squeeze=False)
    kappas = sorted({r["kappa"] for t in tables for r in t})
    for n, name in enumerate(names):
        ax = axes[0][n]
        for gi, (g, tab) in enumerate(zip(groups, tables, strict=True)):
            col = _COLOURS[gi % len(_COLOURS)]
            off = (gi - (len(groups) - 1) / 2) * 0.18
            for r in tab:
                y = kappas.index(r["kappa"]) + off
                xs = [p["theta"][name] for p in r["per_seed"]]
                ax.plot(xs, [y] * len(xs), "o", ms=5, color=col, alpha=0.75, mec="white", mew=0.5,
                        label=g["label"] if r is tab[0] and n == 0 else None)
                for c in r["clusters"] if r["multimodal"] else []:
                    ax.plot([c["theta"][name]], [y], "|", ms=14, mew=1.5, color=col)
        if bounds is not None:
            lo, hi = float(bounds[0][n]), float(bounds[1][n])
            ax.set_xlim(lo - 0.03 * (hi - lo), hi + 0.03 * (hi - lo))
        ax.set_yticks(range(len(kappas)), [f"κ={k:g}" for k in kappas])
        ax.set_xlabel(f"θ* {name}")
        ax.grid(axis="x", alpha=0.3)
    if len(groups) > 1:
        axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def picks_figure(groups: list[dict[str, Any]], tables: list[list[dict[str, Any]]], path: Path, title: str) -> Path:
    """Per κ: predicted mean (hollow) and evaluated mean (filled), each mean ± sd over seeds."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    width = 0.3 / max(len(groups), 1)
    kappas = sorted({r["kappa"] for rows in tables for r in rows})
    for i, (g, rows) in enumerate(zip(groups, tables, strict=True)):
        col = _COLOURS[i % len(_COLOURS)]
        x = np.array([kappas.index(r["kappa"]) for r in rows], dtype=float) + (i - (len(groups) - 1) / 2) * 2 * width
        pm = np.array([r["pred_mean"]["mean"] for r in rows])
        ps = np.array([r["pred_mean"]["sd"] for r in rows])
        em = np.array([r["eval_mean"]["mean"] for r in rows])
        es = np.array([r["eval_mean"]["sd"] for r in rows])
        ax.errorbar(x - width / 2, pm, yerr=np.nan_to_num(ps), fmt="o", mfc="white", color=col, capsize=3,
                    label=f"{g['label']}: predicted")
        if np.isfinite(em).any():
            ax.errorbar(x + width / 2, em, yerr=np.nan_to_num(es), fmt="o", color=col, capsize=3, label=f"{g['label']}: evaluated")
    ax.set_xticks(range(len(kappas)), [f"κ = {k:g}" for k in kappas])
    ax.set_ylabel("mean cost at θ*")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def sections(stores: list[RunStore], out: Path) -> tuple[list[tuple[str, str]], list[dict[str, Any]]]:
    """The across-seeds section (empty when no two runs share an experiment) and its summary."""
    groups = [g for g in aggregate.groups(stores) if len(g["stores"]) >= 2]
    if not groups:
        return [], []
    tables = [aggregate.seed_table(g["stores"]) for g in groups]
    curves = curves_figure(groups, out / "seeds_learning.png", "learning curves over seeds")
    kinds = {aggregate.curve_quartiles(g["stores"])["kind"] for g in groups}
    what = ("the model's predicted mean cost at its incumbent (the trial it rates best) after each trial"
            if kinds == {"incumbent"} else
            "the running median of the trial costs (some runs of a group store no model snapshots)" if kinds == {"median"} else
            "per group, the model's predicted mean at its incumbent, or the running median of the costs where a run "
            "stores no model snapshots")
    html = figure(curves, f"Learning curves: {what}; line: median over the seeds of each group, band: quartiles.")
    names = stores[0].theta_names
    rows = []
    for g, tab in zip(groups, tables, strict=True):
        for r in tab:
            rows.append((g["label"], f"{r['kappa']:g}", r["seeds"], *[theta_cell(r, n) for n in names],
                         _pm(r["pred_mean"]), _pm(r["pred_sd"]), _pm(r["eval_mean"]), _pm(r["eval_sd"]),
                         f"{r['failed']}/{r['rollouts']}" if r["rollouts"] else "—"))
    if rows:
        picks = picks_figure(groups, tables, out / "seeds_picks.png", "end-of-run picks over seeds")
        html += figure(picks, "Per κ of the runs' end-of-run selection: the model's predicted mean cost at θ* (hollow) and "
                              "the sample mean of the new evaluation rollouts at θ* (filled); bars: ± 1 sd over the seeds.")
        strip = strip_figure(groups, tables, names, out / "seeds_theta.png", "θ* of every seed",
                             aggregate.policy_bounds(stores[0]))
        html += figure(strip, "Each seed's θ* per κ (one dot per seed); where the picks fall into clusters (farther apart "
                              f"than {aggregate.CLUSTER_GAP:g} of the box), a bar marks each cluster's mean.")
        html += table(["group", "κ", "seeds", *[f"θ* {n}" for n in names], "predicted mean", "predicted sd",
                       "evaluated mean", "evaluated sd", "failed rollouts"], rows, left=2)
        html += ("<p>Each cell: mean ± sd over the seeds (sd with ddof = 1) — except θ* where the seeds' picks fall into "
                 "clusters: then each cluster's mean θ* and (its number of seeds), since a mean between two basins is "
                 "no seed's pick. Predicted: the model of each run at its own θ*; evaluated: the sample mean and sd of "
                 "that run's evaluation rollouts at θ*.</p>")
    else:
        html += "<p>No κ is common to the end-of-run selections of all runs of a group: no per-κ table.</p>"
    members = "".join("<li>" + _html.escape(f"{g['label']}: " + ", ".join(f"{s.attrs.get('name')} (seed {s.attrs.get('seed')})"
                                                                          for s in g["stores"])) + "</li>" for g in groups)
    html += f"<p>Groups (runs whose configs differ only in seed, name, output and executor):</p><ul>{members}</ul>"
    summary = aggregate.summary(stores)
    summary_files = {"curves": str(curves)} | ({"picks": str(out / 'seeds_picks.png'), "theta": str(out / 'seeds_theta.png')}
                                               if rows else {})
    for s in summary:
        s["figure_files"] = summary_files
    return [("across seeds", html)], summary
