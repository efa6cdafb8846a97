"""Report sections beyond the learning curve: selections, evaluations, comparisons of runs."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.report import plots
from varisk_cli.report.html import figure, table
from varisk_cli.store.run import RunStore


def selection_rows(store: RunStore) -> list[dict[str, Any]]:
    """One row per (selection, κ): id, label, criterion, κ, θ*, predicted mean and sd."""
    rows = []
    for sid in store.selection_ids():
        sel = store.selection(sid)
        theta = np.atleast_2d(np.asarray(sel.get("theta", np.zeros((0, len(store.theta_names))))))
        kappa = np.atleast_1d(np.asarray(sel.get("kappa", np.full(len(theta), np.nan)), dtype=float))
        crit = sel.get("criterion", "")
        crits = json.loads(crit) if isinstance(crit, str) and crit.startswith("[") else [crit] * len(theta)
        for i in range(len(theta)):
            rows.append({"selection": sid, "label": str(sel.get("label", "")), "criterion": str(crits[i]),
                         "kappa": float(kappa[i]), "theta": dict(zip(store.theta_names, map(float, theta[i]), strict=True)),
                         "pred_mean": float(np.atleast_1d(sel.get("pred_mean", [np.nan]))[i]),
                         "pred_sd": float(np.atleast_1d(sel.get("pred_sd", [np.nan]))[i])})
    return rows


def evaluation_rows(store: RunStore) -> list[dict[str, Any]]:
    rows = []
    for eid in store.evaluation_ids():
        ev = store.evaluation(eid)
        rows.append({"evaluation": eid, **{k: v for k, v in ev.items() if not isinstance(v, np.ndarray)},
                     **{k: np.asarray(v).tolist() for k, v in ev.items() if isinstance(v, np.ndarray)}})
    return rows


def sections(store: RunStore, out: Path, name: str) -> tuple[list[tuple[str, str]], list[tuple[Path, str]], dict[str, Any]]:
    secs: list[tuple[str, str]] = []
    figs: list[tuple[Path, str]] = []
    summary: dict[str, Any] = {}
    sel = selection_rows(store)
    if sel:
        summary["selections"] = sel
        secs.append((f"{name}: selected policies", table(
            ["selection", "label", "criterion", "κ", "θ*", "predicted mean", "predicted sd"],
            [(r["selection"], r["label"], r["criterion"], r["kappa"], ", ".join(f"{k}={v:.4g}" for k, v in r["theta"].items()),
              r["pred_mean"], r["pred_sd"]) for r in sel], left=3)))
    ev = evaluation_rows(store)
    if ev:
        summary["evaluations"] = ev
    return secs, figs, summary


def comparison(stores: list[RunStore], out: Path) -> tuple[list[tuple[str, str]], dict[str, Any]]:
    """Runs side by side: one table, best-so-far curves on one figure."""
    from varisk_cli.report.data import best_so_far, trial_summary

    plt = plots._plt()
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    rows = []
    for store in stores:
        s = trial_summary(store)
        cost = np.asarray(store.trials()["cost"], dtype=float)
        ax.plot(best_so_far(cost), label=str(s["name"]))
        rows.append((s["name"], s["task"], s["algorithm"], s["n_trials"], s["failed"],
                     None if s["best"] is None else s["best"]["cost"]))
    ax.set_xlabel("trial")
    ax.set_ylabel("best cost so far")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "comparison_best_so_far.png"
    fig.savefig(path)
    plt.close(fig)
    html = table(["run", "task", "algorithm", "trials", "failed", "best cost"], rows, left=3) + figure(path, "Best cost so far, all runs.")
    return [("comparison", html)], {"comparison": [list(r) for r in rows], "comparison_figure": str(path)}
