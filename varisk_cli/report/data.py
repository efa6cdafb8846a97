"""What a report shows, computed from a run (plain dicts and arrays, no drawing)."""

from __future__ import annotations

from typing import Any

import numpy as np

from varisk_cli.store.run import RunStore


def trial_summary(store: RunStore) -> dict[str, Any]:
    """Counts, best trial, per-phase statistics."""
    import yaml

    t = store.trials()
    cost = np.asarray(t["cost"], dtype=float)
    phases_cfg = (yaml.safe_load(store.config_yaml) or {}).get("algorithm", {}).get("phases", [])
    configured = {i: str(ph.get("criterion")) for i, ph in enumerate(phases_cfg)}
    ok = np.isfinite(cost)
    best = int(np.argmin(np.where(ok, cost, np.inf))) if ok.any() else None
    phases = []
    for p in sorted(set(np.asarray(t["phase"]).tolist())):
        m = np.asarray(t["phase"]) == p
        c = cost[m & ok]
        # the configured criterion: a phase's first trial may be an ε-random draw
        crit = configured.get(int(p), str(t["criterion"][m][0]))
        phases.append({"phase": int(p), "criterion": crit, "trials": int(m.sum()),
                       "failed": int(np.asarray(t["failed"])[m].sum()),
                       "mean_cost": float(c.mean()) if c.size else None, "min_cost": float(c.min()) if c.size else None})
    a = store.attrs
    from varisk_cli.asktell import pending_summary

    return {
        "pending": pending_summary(store) if a.get("task") == "external" else None,
        "name": a.get("name"), "run": str(store.dir), "task": a.get("task"), "algorithm": a.get("algorithm"),
        "status": store.status(), "n_trials": len(cost), "failed": int(np.sum(t["failed"])),
        "diverged": int(np.sum(t["diverged"])), "theta_names": store.theta_names, "weights": store.weights,
        "best": None if best is None else {"trial": best, "cost": float(cost[best]),
                                           "theta": dict(zip(store.theta_names, map(float, t["theta"][best]), strict=True))},
        "phases": phases,
        **({"resume": store.resume_command()} if store.status() == "interrupted" else {}),
    }


def selection_rows(store: RunStore) -> list[dict[str, Any]]:
    """One row per (stored selection, κ): ``selection`` id, ``label``, ``local``, ``weights_used``
    (the full weights its costs were under), and `selection.describe`'s facts (what it is, trials
    fitted on, weights that differ from the run's, stale, extrapolation, ``text``)."""
    import json

    from varisk_cli.selection import describe

    t = store.trials()
    usable = int(np.isfinite(np.asarray(t["cost"], dtype=float)).sum())
    rows = []
    for sid in store.selection_ids():
        sel = store.selection(sid)
        w = sel.get("weights")
        used = json.loads(w) if isinstance(w, str) and w else dict(store.weights)
        for r in describe(sel, store.theta_names, run_trials=store.n_trials, usable_now=usable, run_weights=store.weights):
            rows.append({"selection": sid, "label": str(sel.get("label", "")), "local": bool(sel.get("local", False)),
                         "weights_used": used, **r})
    return rows


def running_median(cost: np.ndarray, window: int | None = None, points: int = 1000) -> np.ndarray:
    """Median of the finite costs among the last ``window`` trials (default max(5, N // 10)),
    shape (N,): what the search is sampling now, robust to single noisy draws (NaN while none).
    For N > ``points`` it is computed at ``points`` evenly spaced trials and interpolated between
    them (a display curve: 40,000 windows of 4,000 would take ~20 s)."""
    n = len(cost)
    w = window or max(5, n // 10)
    at = np.arange(n) if n <= points else np.unique(np.linspace(0, n - 1, points).round().astype(int))
    val = np.full(len(at), np.nan)
    for j, i in enumerate(at):
        c = cost[max(0, i - w + 1): i + 1]
        c = c[np.isfinite(c)]
        if c.size:
            val[j] = float(np.median(c))
    if n <= points:
        return val
    ok = np.isfinite(val)
    out = np.interp(np.arange(n), at[ok], val[ok]) if ok.any() else np.full(n, np.nan)
    if ok.any():
        out[: at[ok][0]] = np.nan
    return out


def grid_statistics(store: RunStore) -> dict[str, Any] | None:
    """Sample mean and sd of the cost per distinct θ of a grid run (thesis Fig. 4.4a), else None."""
    t = store.trials()
    crit = np.asarray(t["criterion"])
    m = crit == "grid"
    if m.sum() < 2:
        return None
    theta = np.asarray(t["theta"], dtype=float)[m]
    cost = np.asarray(t["cost"], dtype=float)[m]
    uniq, inv = np.unique(theta, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = np.bincount(inv, minlength=len(uniq))
    ok = np.isfinite(cost)
    s1 = np.bincount(inv[ok], weights=cost[ok], minlength=len(uniq))
    s2 = np.bincount(inv[ok], weights=cost[ok] ** 2, minlength=len(uniq))
    k = np.bincount(inv[ok], minlength=len(uniq))
    mean = np.where(k > 0, s1 / np.maximum(k, 1), np.nan)
    var = np.where(k > 1, (s2 - k * mean**2) / np.maximum(k - 1, 1), np.nan)
    return {"theta": uniq, "n": n, "mean": mean, "sd": np.sqrt(np.maximum(var, 0.0)), "names": store.theta_names}
