"""Across seeds: runs that differ only in `seed` (and name, output, executor) form one group; per
group and κ the picks θ*, the predicted mean and sd at θ* and the evaluated mean and sd of the
end-of-run evaluation, each as mean ± sd over the seeds; learning curves as median and quartiles.
Numbers only (the figures are in `aggregate_plots`)."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import yaml

from varisk_cli.api import flatten
from varisk_cli.report.data import running_median
from varisk_cli.store.run import RunStore

#: Config keys that do not make two runs different experiments.
_IGNORED = ("name", "seed", "output", "executor")


def _experiment(store: RunStore) -> dict[str, Any]:
    cfg = yaml.safe_load(store.config_yaml) or {}
    return {k: v for k, v in cfg.items() if k not in _IGNORED}


def groups(stores: list[RunStore]) -> list[dict[str, Any]]:
    """Runs grouped by their config without name/seed/output/executor, in first-seen order:
    ``[{"label", "differs": {key: value}, "stores": [...]}]``; ``differs`` holds the config
    values that set the group apart from the others (empty for a single group)."""
    keyed: dict[str, list[RunStore]] = {}
    flat: dict[str, dict[str, Any]] = {}
    for s in stores:
        exp = _experiment(s)
        key = json.dumps(exp, sort_keys=True)
        keyed.setdefault(key, []).append(s)
        flat[key] = flatten(exp)
    keys = list(keyed)
    varying = sorted({k for a in keys for k in flat[a] if len({flat[b].get(k) for b in keys}) > 1})
    out = []
    for key in keys:
        differs = {k: json.loads(flat[key][k]) if k in flat[key] else None for k in varying}
        label = ", ".join(f"{k}={v}" for k, v in differs.items()) or str(keyed[key][0].attrs.get("algorithm"))
        out.append({"label": label, "differs": differs, "stores": keyed[key]})
    return out


def end_of_run_picks(store: RunStore) -> tuple[int | None, dict[float, dict[str, Any]]]:
    """The run's end-of-run selection (label "evaluation"; else its latest selection with κ) as
    κ → {theta (D,), pred_mean, pred_sd, eval_mean, eval_sd, n_failed, n} (eval_* NaN when that
    selection was not evaluated)."""
    sids = store.selection_ids()
    chosen = [s for s in sids if store.selection(s).get("label") == "evaluation"] or sids
    for sid in reversed(chosen):
        sel = store.selection(sid)
        kappa = np.atleast_1d(np.asarray(sel.get("kappa", []), dtype=float))
        if kappa.size and np.isfinite(kappa).all():
            break
    else:
        return None, {}
    theta = np.atleast_2d(np.asarray(sel["theta"], dtype=float))
    pm = np.atleast_1d(np.asarray(sel.get("pred_mean", np.full(len(kappa), np.nan)), dtype=float))
    ps = np.atleast_1d(np.asarray(sel.get("pred_sd", np.full(len(kappa), np.nan)), dtype=float))
    out = {float(k): {"theta": theta[i], "pred_mean": float(pm[i]), "pred_sd": float(ps[i]), "eval_mean": math.nan,
                      "eval_sd": math.nan, "n_failed": 0, "n": 0} for i, k in enumerate(kappa)}
    for eid in store.evaluation_ids():
        ev = store.evaluation(eid)
        mean = np.atleast_1d(np.asarray(ev["mean"], dtype=float))
        if int(ev.get("selection", -1)) != sid or len(mean) != len(kappa):
            continue
        sd = np.atleast_1d(np.asarray(ev["sd"], dtype=float))
        nf = np.atleast_1d(np.asarray(ev["n_failed"], dtype=int))
        n = np.atleast_2d(np.asarray(ev["costs"])).shape[1]
        for i, k in enumerate(kappa):
            out[float(k)].update(eval_mean=float(mean[i]), eval_sd=float(sd[i]), n_failed=int(nf[i]), n=int(n))
    return sid, out


def _mean_sd(values: list[float]) -> tuple[float, float, int]:
    """Mean and sample sd (ddof = 1; NaN for one value) of the finite values, and their count."""
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if not v.size:
        return math.nan, math.nan, 0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan, int(v.size)


#: Per-seed picks farther apart than this (unit-scaled θ: the policy box is [0, 1]^D) are in
#: different clusters: a mean ± sd over two basins (x = 0.25 and 0.75 on the two-minima problem)
#: describes a θ* no seed picked.
CLUSTER_GAP = 0.15


def policy_bounds(store: RunStore) -> tuple[np.ndarray, np.ndarray]:
    """The run's policy bounds (lower (D,), upper (D,)) from its stored config."""
    import yaml

    b = ((yaml.safe_load(store.config_yaml) or {}).get("policy") or {}).get("bounds") or {}
    lo = np.array([float(b[n][0]) if n in b else 0.0 for n in store.theta_names])
    hi = np.array([float(b[n][1]) if n in b else 1.0 for n in store.theta_names])
    return lo, np.where(hi > lo, hi, lo + 1.0)


def clusters(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray, gap: float = CLUSTER_GAP) -> list[list[int]]:
    """Single-linkage clusters of picks θ (S, D) in the unit-scaled box: two picks closer than
    ``gap`` (Euclidean, unit scale) share a cluster. Returns index lists, largest cluster first."""
    u = (np.asarray(theta, dtype=float) - lower) / (upper - lower)
    n = len(u)
    label = list(range(n))

    def root(i: int) -> int:
        while label[i] != i:
            label[i] = label[label[i]]
            i = label[i]
        return i

    for i in range(n):
        for j in range(i + 1, n):
            if np.linalg.norm(u[i] - u[j]) < gap:
                label[root(i)] = root(j)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return sorted(groups.values(), key=lambda g: (-len(g), g[0]))


def seed_table(stores: list[RunStore]) -> list[dict[str, Any]]:
    """Per κ present in every run's end-of-run selection: the number of seeds, θ* per parameter,
    predicted mean and sd, evaluated mean and sd — each {"mean", "sd"} over the seeds — and the
    failed evaluation rollouts summed over seeds (with the total count of rollouts); ``per_seed``
    (each seed's θ*), ``clusters`` of those picks (`clusters`: each with its mean θ* and seeds)
    and ``multimodal`` (more than one cluster: then the mean ± sd of θ* is no pick's θ*)."""
    names = stores[0].theta_names
    lower, upper = policy_bounds(stores[0])
    seeds = [int(s.attrs.get("seed", 0)) for s in stores]
    picks = [end_of_run_picks(s)[1] for s in stores]
    common = sorted(set.intersection(*(set(p) for p in picks))) if picks and all(picks) else []
    rows = []
    for k in common:
        per = [p[k] for p in picks]
        row: dict[str, Any] = {"kappa": k, "seeds": len(per), "theta": {}}
        for d, n in enumerate(names):
            m, sd, _ = _mean_sd([float(r["theta"][d]) for r in per])
            row["theta"][n] = {"mean": m, "sd": sd}
        for key in ("pred_mean", "pred_sd", "eval_mean", "eval_sd"):
            m, sd, cnt = _mean_sd([r[key] for r in per])
            row[key] = {"mean": m, "sd": sd, "seeds": cnt}
        row["failed"] = int(sum(r["n_failed"] for r in per))
        row["rollouts"] = int(sum(r["n"] for r in per))
        th = np.array([np.asarray(r["theta"], dtype=float) for r in per])
        row["per_seed"] = [{"seed": sd, "theta": dict(zip(names, map(float, t), strict=True))} for sd, t in zip(seeds, th, strict=True)]
        row["clusters"] = [{"theta": dict(zip(names, map(float, th[idx].mean(axis=0)), strict=True)),
                            "seeds": [seeds[i] for i in idx]} for idx in clusters(th, lower, upper)]
        row["multimodal"] = len(row["clusters"]) > 1
        rows.append(row)
    return rows


def run_curve(store: RunStore) -> tuple[np.ndarray, str]:
    """Per trial (N,): the model's predicted mean at its incumbent after that trial (the latest
    snapshot fitted on trials up to it, `model_data.incumbent_curve`; NaN before the first), or,
    for a run without snapshots, the running median of the costs. Returns the curve and its kind
    ("incumbent" or "median")."""
    from varisk_cli.report.model_data import incumbent_curve

    cost = np.asarray(store.trials()["cost"], dtype=float)
    inc = incumbent_curve(store)
    if inc is None:
        return running_median(cost), "median"
    out = np.full(len(cost), np.nan)
    for k, m in zip(inc["trial"], inc["mean"], strict=True):
        out[max(int(k) - 1, 0):] = m  # a snapshot at decision k was fitted on trials 0 … k-1
    return out, "incumbent"


def curve_quartiles(stores: list[RunStore]) -> dict[str, Any]:
    """`run_curve` of every run, as the median and quartiles over the runs, shape (N,) each, N the
    shortest run's trial count; ``kind`` "incumbent" when every run has model snapshots, else
    every run's running median of costs is used; also the per-run curves (R, N)."""
    per = [run_curve(s) for s in stores]
    kind = "incumbent" if all(k == "incumbent" for _, k in per) else "median"
    curves = [c if kind == "incumbent" else running_median(np.asarray(s.trials()["cost"], dtype=float))
              for (c, _), s in zip(per, stores, strict=True)]
    n = min(len(c) for c in curves)
    c = np.array([x[:n] for x in curves])
    with np.errstate(all="ignore"), __import__("warnings").catch_warnings():
        __import__("warnings").simplefilter("ignore", RuntimeWarning)
        q25, q50, q75 = (np.nanpercentile(c, q, axis=0) if c.size else np.zeros(0) for q in (25, 50, 75))
    return {"trial": np.arange(n), "q25": q25, "median": q50, "q75": q75, "curves": c, "kind": kind}


def summary(stores: list[RunStore]) -> list[dict[str, Any]]:
    """One entry per group of ≥ 2 runs (the `--json` form of the aggregate section)."""
    out = []
    for g in groups(stores):
        if len(g["stores"]) < 2:
            continue
        q = curve_quartiles(g["stores"])
        out.append({"label": g["label"], "differs": g["differs"], "runs": [str(s.dir) for s in g["stores"]],
                    "seeds": [int(s.attrs.get("seed", 0)) for s in g["stores"]], "picks": seed_table(g["stores"]),
                    "curve_kind": q["kind"], "final_curve": {"median": float(q["median"][-1]) if q["median"].size else None,
                                          "q25": float(q["q25"][-1]) if q["q25"].size else None,
                                          "q75": float(q["q75"][-1]) if q["q75"].size else None}})
    return out
