"""Offline policy selection from stored data: no rollouts (thesis 4.3.2, 6.4, Alg. 4, eq. 5.17).

``reselect`` answers "which policy would I pick at risk factor κ, under criterion C, with these
cost weights, globally or near θ?" from a run's history:

1. costs: the stored totals, or — with ``weights`` — J_i = Σ_k w_k terms_ik recomputed from the
   stored term integrals (eq. 5.17); rows without a finite cost are left out, failed trials with
   their finite penalty cost are data;
2. model: the stored snapshot rebuilt without refitting when it was fitted on exactly these data,
   otherwise a refit (warm-started from the snapshot when there is one). With ``weights`` the
   snapshot is never used (its costs are the old ones) and the model is refitted cold: a refit
   warm-started from its hyperparameters was 10-20 × faster at 500 trials but its bound 105 nats
   worse (issue 25, README's performance table);
3. per κ: θ* = argopt_θ C(θ, κ) over the unit box under the policy's constraints (Alg. 2 step b),
   or, with ``local``, Alg. 4: a model fitted on the data within unit-scaled distance ``radius``
   of ``center`` (cKDTree ε-ball) and θ* searched within that ball.

Pure numpy/scipy: no h5py, typer, rich or pydantic.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from varisk_cli.algorithms.base import History
from varisk_cli.errors import ModelError, UserError
from varisk_cli.modelling import (
    LOCAL_STARTS,
    check_criterion,
    criterion_params,
    criterion_values,
    extrapolation,
    fit_model,
    optimize_criterion,
    predictive,
    snap_to_bounds,
    state_matches,
    to_feasible_theta,
    unit_box,
    usable_data,
)
from varisk_cli.models.check import mean_share
from varisk_cli.policies.base import Policy

Array = np.ndarray

#: Fewest usable trials a global model is fitted on.
MIN_DATA = 2
#: Default Alg. 4 neighbour threshold: ε = 3.5 σ with σ = 0.075 (unit-scaled, 5.3).
DEFAULT_RADIUS = 3.5 * 0.075


@dataclass
class Selection:
    """One selected policy.

    Attributes:
        label: short name, e.g. ``"cb κ=2"``. criterion: registry name. kappa: κ (NaN if unused).
        theta: θ* (D,), physical units, feasible. pred_mean, pred_sd: E_q and √V_q at θ* (cost units).
        local: chosen by Alg. 4. center: (D,) physical centre of the neighbourhood, or None.
        radius: unit-scaled neighbour radius, or None. n_data: trials the model was fitted on.
        weights: the cost weights used (empty: the run's stored totals).
        mean_share: the fitted model's mean share of the costs' spread (`varisk_cli.models.check`):
            below `FLAT_MEAN` the model calls the costs' differences noise and the pick follows the
            predicted spread alone.
        value: the criterion at θ* (e.g. the CVaR_α or CB value, cost units; NaN where unknown).
        extrapolates: why the model extrapolates at θ* (`modelling.extrapolation`), "" where it does not.
    """

    label: str
    criterion: str
    kappa: float
    theta: Array
    pred_mean: float
    pred_sd: float
    local: bool
    center: Array | None
    radius: float | None
    n_data: int
    weights: dict[str, float] = field(default_factory=dict)
    mean_share: float = math.nan
    value: float = math.nan
    extrapolates: str = ""


def reweighted_cost(history: History, weights: Mapping[str, float]) -> Array:
    """J_i = Σ_k w_k terms_ik (eq. 5.17), shape (N,); terms not named in ``weights`` weigh 0."""
    names = list(history.term_names)
    w = np.zeros(len(names))
    for k, v in weights.items():
        if k not in names:
            raise UserError("--weight", f"the run has no cost term {k!r}", f"known terms: {', '.join(names)}", k)
        w[names.index(k)] = float(v)
    with np.errstate(invalid="ignore"):
        return np.asarray(history.terms, dtype=float) @ w


def refit_or_rebuild(history: History, policy: Policy, model_settings: Mapping[str, Any],
                     snapshot: Mapping[str, Any] | None = None, *, rng: np.random.Generator,
                     cost: Array | None = None) -> Any:
    """The cost model for these data: the snapshot rebuilt if it was fitted on them, else a fit.

    Args:
        history: the run's trials; ``cost`` (N,) replaces ``history.cost`` when given.
        model_settings: the algorithm's ``model`` block (``kind``, ``restarts``, ...).
        snapshot: a stored model ``state()``; rebuilt without refitting when its X, y equal the
            usable data, else used as the warm start of the refit.

    Raises:
        UserError: fewer than `MIN_DATA` trials with a finite cost.
    """
    from varisk_cli.models import model_from_state

    theta, y, _ = usable_data(history, cost)
    if y.size < MIN_DATA:
        raise UserError("run", f"only {y.size} trial(s) have a finite cost; a model needs at least {MIN_DATA}",
                        "run more trials (or check why the trials failed) before selecting offline")
    X = unit_box(policy).to_unit(theta)
    same_kind = snapshot is not None and str(snapshot.get("kind", "")) == str(model_settings.get("kind", "vhgp"))
    if snapshot is not None and same_kind and state_matches(snapshot, X, y):
        try:
            return model_from_state(dict(snapshot))
        except (ModelError, KeyError, ValueError):
            pass
    return fit_model(X, y, model_settings, rng=rng, warm_start=snapshot if same_kind else None)


def _default_center(history: History, cost: Array) -> Array:
    """The centre from the history alone: RSSGD's policy before its last update (``info["center"]``
    of the last trial; `offline.reselect_run` passes the updated, final policy instead when the run
    stored one), else the trial with the lowest finite cost."""
    for info in reversed(history.info):
        if "center" in info:
            return np.asarray(info["center"], dtype=float)
    ok = np.flatnonzero(np.isfinite(cost))
    return np.asarray(history.theta[ok[np.argmin(cost[ok])]], dtype=float)


def reselect(history: History, policy: Policy, *, model_settings: Mapping[str, Any],
             snapshot: Mapping[str, Any] | None, criterion: str = "cb", kappas: list[float],
             weights: Mapping[str, float] | None = None, local: bool = False, center: Array | None = None,
             radius: float | None = None, starts: int = LOCAL_STARTS, rng: np.random.Generator,
             min_neighbors: int = 5, alpha: float | None = None, spread: str | None = None,
             widen: bool = False) -> list[Selection]:
    """Select θ* for every κ from the stored data (see the module docstring).

    Args:
        history: the run's trials (physical θ (N, D), costs (N,), terms (N, K)).
        policy: the parameter space (bounds, constraints).
        model_settings: the algorithm's ``model`` block. snapshot: the stored model state, or None.
        criterion: a `varisk_cli.criteria.CRITERIA` name (``cb``, ``cvar``, ``var``, ``pi``, ``mean``, ...).
        kappas: risk factors; criteria without κ give one selection whatever ``kappas`` holds.
        weights: full ``term -> weight`` map; given, costs are recomputed (eq. 5.17) and the model
            is refitted.
        local: Alg. 4 around ``center`` (physical units; default: RSSGD's current policy, else
            the lowest-cost trial) within unit-scaled ``radius`` (default 3.5·0.075).
        starts: optimiser starts per κ. rng: the only randomness (model restarts, starts).
        min_neighbors: fewest trials within the radius that Alg. 4 fits a model on.
        widen: where fewer than ``min_neighbors`` trials lie within ``radius``, use the distance of
            the ``min_neighbors``-th nearest one instead (the `Selection` records the radius used).
        alpha: VaR/CVaR level (criteria ``var``, ``cvar``); spread: ``total`` | ``noise`` | ``supported``
            (`criteria.SPREADS`) for ``cb``, ``var``, ``cvar``; None keeps the criterion's default.

    Returns:
        one `Selection` per κ (in order), or one when the criterion takes no κ.

    Raises:
        UserError: unknown criterion, κ missing for a κ criterion, too few usable data, too few
            data near the centre, or a criterion the model cannot evaluate on these data.
    """
    info = check_criterion(criterion, "--criterion")
    uses_kappa = "kappa" in info.args
    if uses_kappa and not kappas:
        raise UserError("--kappa", f"criterion {criterion!r} needs a risk factor κ", "give --kappa K")
    ks = [float(k) for k in kappas] if uses_kappa else [math.nan]
    cost = None if weights is None else reweighted_cost(history, weights)
    y_all = history.cost if cost is None else cost
    box = unit_box(policy)
    r_fit, *r_opts = rng.spawn(len(ks) + 1)
    ctr_u = None
    rad = None
    ctr = None
    if local:
        if int(np.isfinite(y_all).sum()) < MIN_DATA:
            raise UserError("run", "too few trials with a finite cost for a local model",
                            "run more trials before selecting offline")
        ctr = np.asarray(center, dtype=float) if center is not None else _default_center(history, y_all)
        if ctr.shape != (policy.dim,):
            raise UserError("--center", f"needs {policy.dim} values, one per policy parameter",
                            f"give --center with values for {list(policy.names)}", ctr.tolist())
        rad = DEFAULT_RADIUS if radius is None else float(radius)
        if not rad > 0:
            raise UserError("--radius", "must be positive (unit-scaled distance)", "e.g. --radius 0.25", rad)
        ctr_u = box.to_unit(ctr)
        theta, y, rows = usable_data(history, cost)
        tree = cKDTree(box.to_unit(theta))
        near = np.sort(np.asarray(tree.query_ball_point(ctr_u, r=rad), dtype=int))
        if near.size < min_neighbors and widen and len(theta) >= min_neighbors:
            dist, _ = tree.query(ctr_u, k=min_neighbors)
            rad = float(np.max(dist)) * (1.0 + 1e-9)  # the min_neighbors-th nearest trial, inside
            near = np.sort(np.asarray(tree.query_ball_point(ctr_u, r=rad), dtype=int))
        if near.size < min_neighbors:
            raise UserError("--radius", f"only {near.size} trial(s) lie within unit distance {rad:g} of the "
                            f"centre; Alg. 4 needs at least {min_neighbors}",
                            "raise --radius or move --center closer to the data")
        mask = np.full(len(history), np.nan)
        mask[rows[near]] = y[near]
        model = refit_or_rebuild(history, policy, model_settings, None, rng=r_fit, cost=mask)
        X = box.to_unit(history.theta[rows[near]])
    else:
        model = refit_or_rebuild(history, policy, model_settings, None if weights is not None else snapshot,
                                 rng=r_fit, cost=cost)
        theta, _, _ = usable_data(history, cost)
        X = box.to_unit(theta)
    share = mean_share(model)
    out = []
    for k, r_opt in zip(ks, r_opts, strict=True):
        params = criterion_params(criterion, model, X, kappa=0.0 if math.isnan(k) else k, alpha=alpha,
                                  spread=spread)
        vals = criterion_values(criterion, model, params, X)
        if not np.all(np.isfinite(vals)):
            raise UserError("--criterion", f"{criterion!r} is not finite on this run's model"
                            + ("" if math.isnan(k) else f" at κ={k:g}"),
                            "choose another criterion (cb works with every model) or a smaller |κ|")
        u, _ = optimize_criterion(criterion, model, params, policy, starts=starts, rng=r_opt, candidates=X,
                                  center=ctr_u, radius=rad)
        th = snap_to_bounds(policy, to_feasible_theta(policy, u))
        if policy.violation(th):  # snapping a constrained policy onto a side may break a constraint
            th = to_feasible_theta(policy, u)
        mean, sd = predictive(model, box.to_unit(th)[None])
        value = float(criterion_values(criterion, model, params, box.to_unit(th)[None])[0])
        ext = extrapolation(model, X, box.to_unit(th)[None])[0]
        label = criterion if math.isnan(k) else f"{criterion} κ={k:g}"
        if "alpha" in params:
            label += f" α={params['alpha']:g}"
        if params.get("spread", "total") != "total":
            label += f" spread={params['spread']}"
        out.append(Selection(label + (" local" if local else ""), criterion, k, th, float(mean[0]),
                             float(sd[0]), local, None if ctr is None else ctr.copy(), rad, int(X.shape[0]),
                             dict(weights or {}), share, value, ext["why"]))
    return out


def _json_list(raw: Any, n: int, fill: Any) -> list[Any]:
    import json

    try:
        out = list(json.loads(raw)) if isinstance(raw, str) and raw.startswith("[") else [raw] * n
    except ValueError:
        out = [raw] * n
    return (out + [fill] * n)[:n]


def describe(record: Mapping[str, Any], names: list[str], *, run_trials: int, usable_now: int,
             run_weights: Mapping[str, float]) -> list[dict[str, Any]]:
    """What a stored selection is, row by row (one row per κ), so that no two picks read alike.

    Args:
        record: a stored selection (`RunStore.selection`). names: the run's θ names (D,).
        run_trials: trials the run holds now; usable_now: those with a finite cost (older records,
            which lack ``n_trials``, are compared on the model's data instead).
        run_weights: the run's cost weights.

    Returns:
        per row: ``kappa``, ``criterion``, ``theta`` {name: value}, ``pred_mean``, ``pred_sd``,
        ``value`` (criterion at θ*), ``what`` (criterion with its parameters: ``cb κ=1.5``,
        ``cvar α=0.9 = 0.31``, ``spread=supported``, ``local``), ``fitted_on`` (trials the model was
        fitted on), ``trials_then`` (the run's trials when selected, None if not recorded),
        ``weights`` (the terms whose weight differs from the run's), ``stale`` (the run has more
        trials now), ``extrapolates`` (why, or ""), and ``text``: all of it in one line.
    """
    import json

    theta = np.atleast_2d(np.asarray(record.get("theta", np.zeros((0, len(names)))), dtype=float))
    n = len(theta)
    kappa = np.atleast_1d(np.asarray(record.get("kappa", np.full(n, np.nan)), dtype=float))
    crits = [str(c) for c in _json_list(record.get("criterion", ""), n, "")]
    labels = [str(c) for c in _json_list(record.get("row_labels", ""), n, "")] if "row_labels" in record else [""] * n
    values = np.atleast_1d(np.asarray(record.get("value", np.full(n, np.nan)), dtype=float))
    values = np.resize(values, n) if values.size else np.full(n, np.nan)
    ext = [str(e) for e in _json_list(record.get("extrapolates", ""), n, "")] if "extrapolates" in record else [""] * n
    opts = json.loads(record.get("criterion_options") or "{}") if isinstance(record.get("criterion_options"), str) else {}
    raw_w = record.get("weights")
    used = json.loads(raw_w) if isinstance(raw_w, str) and raw_w else dict(run_weights)
    changed = {k: float(v) for k, v in used.items() if not math.isclose(float(v), float(run_weights.get(k, 0.0)))}
    local = bool(record.get("local", False))
    fitted_on = int(record.get("n_data", 0) or 0)
    then = int(record["n_trials"]) if "n_trials" in record else None
    stale = then < run_trials if then is not None else (not local and 0 < fitted_on < usable_now)
    pm = np.resize(np.atleast_1d(np.asarray(record.get("pred_mean", [np.nan]), dtype=float)), n)
    ps = np.resize(np.atleast_1d(np.asarray(record.get("pred_sd", [np.nan]), dtype=float)), n)
    rows = []
    for i in range(n):
        what = labels[i]
        if not what:  # records from before per-row labels: rebuilt from what was stored
            what = crits[i] if math.isnan(kappa[i]) else f"{crits[i]} κ={kappa[i]:g}"
            if "alpha" in opts:
                what += f" α={opts['alpha']:g}"
            if opts.get("spread", "total") != "total":
                what += f" spread={opts['spread']}"
            what += " local" if local else ""
        if crits[i] in ("var", "cvar") and "α=" not in what:
            what += " α=0.9"  # the criteria's default level
        if math.isfinite(values[i]) and crits[i] in ("var", "cvar"):
            what += f" = {values[i]:.4g}"
        parts = [what]
        if fitted_on:
            parts.append(f"fitted on {fitted_on} trials")
        elif then is not None:
            parts.append(f"after {then} trials")
        if changed:
            parts.append("weights " + ", ".join(f"{k}={v:g}" for k, v in changed.items()))
        if stale:
            parts.append(f"stale: the run has {run_trials} trials now")
        rows.append({"kappa": float(kappa[i]), "criterion": crits[i], "theta": dict(zip(names, map(float, theta[i]), strict=True)),
                     "pred_mean": float(pm[i]), "pred_sd": float(ps[i]), "value": float(values[i]), "what": what,
                     "fitted_on": fitted_on, "trials_then": then, "weights": changed, "stale": bool(stale),
                     "extrapolates": ext[i], "text": ", ".join(parts)})
    return rows
