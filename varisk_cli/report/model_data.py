"""What the model figures of a report show, computed from a run's stored data (no drawing).

The model of a run is its latest stored snapshot, rebuilt without refitting (`model_from_state`):
exactly the model the algorithm last used. A run without snapshots (random search, a grid study)
gets a model fitted on its trials with a finite cost, with the run's model settings
(`offline.model_settings`) and a generator seeded by the run's seed, so a report is reproducible.
Every number here is a function of that model and the stored trials, selections and evaluations.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from varisk_cli import criteria, modelling
from varisk_cli.errors import ModelError
from varisk_cli.modelling import (  # noqa: F401  (used as model_data.X by extras and tests)
    EXTRAPOLATION_LENGTHSCALES,
    LATENT_SHARE,
    LATENT_SHARE_LOW,
    PRIOR_SHARE,
    PRIOR_SHARE_HIGH,
)
from varisk_cli.policies.base import Policy
from varisk_cli.scaling import UnitBox
from varisk_cli.store.run import RunStore

Array = np.ndarray

#: Most trials a report refits a model on (the VHGP fit is O(N³) per evaluation). Larger runs
#: without a stored snapshot (a grid study) are reported by their sample statistics instead.
MAX_REFIT = 400
#: Fewest trials with a finite cost a model is fitted on (as in offline selection).
MIN_DATA = 2
#: Risk factors of the criterion curves: ±2 as in the thesis' CB selections (Figs. 4.3d, 4.5).
CURVE_KAPPAS = (-2.0, 2.0)


@dataclass
class RunModel:
    """A run's cost model and the trials drawn with it.

    Attributes:
        model: a fitted GP or VHGP (unit-space inputs, cost-unit outputs).
        kind: "gp" or "vhgp". source: "snapshot" or "refit".
        snapshot_trial: the decision the snapshot was stored at (None for a refit).
        n_fit: number of points the model was fitted on.
        names: parameter names, length D. policy: the run's parameterization. box: its unit box.
        theta: all trials' θ, shape (N, D), physical units. cost, failed: shape (N,).
        in_model: shape (N,), True for the trials the model was fitted on.
        X_fit: the model's data points, unit space, shape (n_fit, D).
    """

    model: Any
    kind: str
    source: str
    snapshot_trial: int | None
    n_fit: int
    names: list[str]
    policy: Policy
    box: UnitBox
    theta: Array
    cost: Array
    failed: Array
    in_model: Array
    X_fit: Array

    @property
    def dim(self) -> int:
        return len(self.names)

    def describe(self) -> str:
        """One line for captions: which model, fitted on what."""
        if self.source == "snapshot":
            return (f"{self.kind.upper()} snapshot stored at decision {self.snapshot_trial}, fitted on "
                    f"{self.n_fit} of the run's {len(self.cost)} trials (not refitted)")
        return f"{self.kind.upper()} fitted for this report on the run's {self.n_fit} trials with a finite cost"


def _rows_in(X_all: Array, cost: Array, X_fit: Array, y_fit: Array) -> Array:
    """Which trials (rows of X_all (N, D), cost (N,)) are among the model's data (X_fit, y_fit)."""
    if len(X_fit) == 0 or len(X_all) == 0:
        return np.zeros(len(X_all), dtype=bool)
    same_x = np.all(np.isclose(X_all[:, None, :], X_fit[None, :, :], rtol=0.0, atol=1e-12), axis=2)
    same_y = np.isclose(cost[:, None], y_fit[None, :], rtol=1e-12, atol=1e-12)
    return np.asarray(np.any(same_x & same_y, axis=1))


def run_model(store: RunStore, *, max_refit: int = MAX_REFIT) -> tuple[RunModel | None, str]:
    """The run's model (see the module docstring), or (None, why there is none)."""
    from varisk_cli.factory import make_policy
    from varisk_cli.modelling import fit_model
    from varisk_cli.models import model_from_state
    from varisk_cli.offline import model_settings, stored_config

    cfg = stored_config(store)
    policy = make_policy(cfg.to_dict()["policy"])
    box = UnitBox(policy.lower, policy.upper)
    t = store.trials()
    theta = np.asarray(t["theta"], dtype=float).reshape(-1, box.dim)
    cost = np.asarray(t["cost"], dtype=float)
    failed = np.asarray(t["failed"], dtype=bool)
    X_all = box.to_unit(theta)
    common: dict[str, Any] = {"names": store.theta_names, "policy": policy, "box": box, "theta": theta, "cost": cost,
                              "failed": failed}
    snap = store.latest_snapshot()
    note = ""
    if snap is not None:
        k, state = snap
        try:
            model = model_from_state(state)
        except (ModelError, KeyError, ValueError) as exc:
            note = f"the stored snapshot at decision {k} could not be rebuilt ({type(exc).__name__}: {exc}); "
        else:
            X_fit = np.asarray(state["X"], dtype=float).reshape(-1, box.dim)
            y_fit = np.asarray(state["y"], dtype=float)
            return RunModel(model, str(state["kind"]), "snapshot", k, len(y_fit), in_model=_rows_in(X_all, cost, X_fit, y_fit),
                            X_fit=X_fit, **common), ""
    ok = np.isfinite(cost)
    if ok.sum() < MIN_DATA:
        return None, note + f"only {int(ok.sum())} trial(s) have a finite cost; a model needs at least {MIN_DATA}"
    if ok.sum() > max_refit:
        return None, note + (f"the run has {int(ok.sum())} trials and no stored model; the report refits at most "
                             f"{max_refit} (see the sample statistics instead)")
    settings = model_settings(cfg)
    try:
        model = fit_model(X_all[ok], cost[ok], settings, rng=np.random.default_rng(cfg.seed))
    except ModelError as exc:
        return None, note + f"the {settings.get('kind', 'vhgp')} model could not be fitted ({exc})"
    return RunModel(model, str(settings.get("kind", "vhgp")), "refit", None, int(ok.sum()), in_model=ok,
                    X_fit=X_all[ok], **common), note.rstrip("; ")


def incumbent_curve(store: RunStore, max_snapshots: int = 200) -> dict[str, Array] | None:
    """The model's own estimate of the best policy so far, per stored snapshot (a decision's
    model, and the end-of-run fit): the predicted mean E_q[Ĵ] (eq. 4.9) at the incumbent, the
    data point minimising it (μ_best of Alg. 1/2, eq. 4.36 with κ = 0), and the latent sd c* there
    — unlike the lowest single rollout, not pulled down by one lucky noisy draw.

    Returns:
        trial (K,): trials the snapshot was fitted on (its decision index), mean (K,),
        latent_sd (K,); None when the run stored no snapshot that can be rebuilt. At most
        ``max_snapshots`` snapshots, evenly spread, are rebuilt.
    """
    from varisk_cli.models import model_from_state

    keys = store.model_trials()
    if len(keys) > max_snapshots:
        keys = [keys[int(i)] for i in np.unique(np.linspace(0, len(keys) - 1, max_snapshots).round())]
    out: list[tuple[int, float, float]] = []
    for k in keys:
        try:
            state = store.model_snapshot(k)
            model = model_from_state(state)
            X = np.asarray(state["X"], dtype=float)
            m = model.moments(X.reshape(len(np.atleast_1d(state["y"])), -1))
        except (ModelError, KeyError, ValueError):
            continue
        i, mu, _ = criteria.incumbent(m, 0.0)
        out.append((int(k), mu, float(np.sqrt(max(float(m.c2[i]), 0.0)))))
    if not out:
        return None
    a = np.array(out, dtype=float)
    return {"trial": a[:, 0].astype(int), "mean": a[:, 1], "latent_sd": a[:, 2]}


def predictive(rm: RunModel, theta: Array) -> dict[str, Array]:
    """Predictive moments at θ (M, D), physical units.

    Returns:
        mean E_q[Ĵ] (eq. 4.9), sd √V_q[Ĵ] (eq. 4.10), latent_sd c* and noise_sd √E[e^g*], each (M,).
    """
    m = rm.model.moments(rm.box.to_unit(np.atleast_2d(theta)))
    return {"mean": np.asarray(m.mean), "sd": np.sqrt(np.maximum(m.var, 0.0)),
            "latent_sd": np.sqrt(np.maximum(m.c2, 0.0)), "noise_sd": np.sqrt(m.noise_var)}


def lengthscales(rm: RunModel) -> dict[str, Any]:
    """Length-scales in unit-scaled θ and relative sensitivities 1/ℓ_d normalised to max 1 (3.5).

    Returns:
        ``f``: ℓ_f (D,); ``sens_f``: (1/ℓ_f)/max(1/ℓ_f) (D,); for a VHGP also ``g``, ``sens_g``
        (the length-scales of the log noise variance); ``physical_f``/``physical_g``: ℓ·(upper − lower).
    """
    out: dict[str, Any] = {}
    for key, attr in (("f", "lengthscales_"), ("g", "lengthscales_g_")):
        ls = getattr(rm.model, attr, None)
        if ls is None:
            continue
        ls = np.asarray(ls, dtype=float)
        inv = 1.0 / ls
        out[key] = ls
        out[f"sens_{key}"] = inv / inv.max()
        out[f"physical_{key}"] = ls * rm.box.scale
    return out


def sd_label(kind: str) -> str:
    """What a model's predicted sd is, honestly: a VHGP's √V_q (eq. 4.10) includes a modelled,
    θ-dependent cost noise; a plain GP's √(c*² + σ_n²) has one constant noise for every θ."""
    if kind == "vhgp":
        return "predicted sd √V_q (eq. 4.10: latent + modelled cost noise r(θ))"
    return "predicted sd √(c*² + σ_n²) (plain GP: one constant noise, cost spread not modelled)"


def extrapolation(rm: RunModel, points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """`modelling.extrapolation` of the run model at each selected θ* (rows of `selection_points`)."""
    if not points:
        return []
    theta = np.array([[p["theta"][n] for n in rm.names] for p in points], dtype=float)
    return modelling.extrapolation(rm.model, rm.X_fit, rm.box.to_unit(theta))


def slice_dims(rm: RunModel) -> tuple[int, int]:
    """The two most sensitive dimensions (shortest ℓ_f), in index order; (0, 1) for D = 2."""
    if rm.dim <= 2:
        return 0, 1
    i, j = np.argsort(np.asarray(rm.model.lengthscales_, dtype=float))[:2]
    return int(min(i, j)), int(max(i, j))


def anchor(rm: RunModel) -> Array:
    """The model's incumbent among its data (lowest E_q, eq. 4.36 with κ = 0), θ (D,), physical units."""
    i, _, _ = criteria.incumbent(rm.model.moments(rm.X_fit), 0.0)
    return np.asarray(rm.box.from_unit(rm.X_fit[i]), dtype=float)


def grid_1d(rm: RunModel, n: int = 400) -> dict[str, Array]:
    """θ on n points spanning the box (D = 1) and the predictive moments there, each (n,)."""
    x = np.linspace(rm.box.lower[0], rm.box.upper[0], n)
    return {"x": x, **predictive(rm, x[:, None])}


def grid_2d(rm: RunModel, n: int = 60) -> dict[str, Any]:
    """Predictive mean and sd on an n × n grid over two dimensions (D ≥ 2).

    For D > 2 the grid spans the two most sensitive dimensions (`slice_dims`) and fixes the others
    at `anchor`. Grid nodes that violate the policy's constraints are NaN.

    Returns:
        dims (i, j), xs (n,), ys (n,), mean and sd (n, n) indexed [y, x], fixed θ (D,) or None.
    """
    i, j = slice_dims(rm)
    xs = np.linspace(rm.box.lower[i], rm.box.upper[i], n)
    ys = np.linspace(rm.box.lower[j], rm.box.upper[j], n)
    fixed = anchor(rm) if rm.dim > 2 else None
    base = fixed if fixed is not None else np.zeros(rm.dim)
    gx, gy = np.meshgrid(xs, ys)
    theta = np.tile(base, (gx.size, 1))
    theta[:, i], theta[:, j] = gx.ravel(), gy.ravel()
    p = predictive(rm, theta)
    mean, sd = p["mean"].reshape(n, n), p["sd"].reshape(n, n)
    if rm.policy.n_constraints:
        bad = np.array([bool(rm.policy.violation(th)) for th in theta]).reshape(n, n)
        mean, sd = np.where(bad, np.nan, mean), np.where(bad, np.nan, sd)
    return {"dims": (i, j), "xs": xs, "ys": ys, "mean": mean, "sd": sd, "fixed": fixed}


def run_kappas(store: RunStore) -> tuple[float, ...]:
    """The risk factors a run selects for (its config's ``evaluation.kappas`` other than 0, at
    most four, sorted); empty when it names none."""
    import yaml

    cfg = yaml.safe_load(store.config_yaml) or {}
    ks = sorted({float(k) for k in (cfg.get("evaluation") or {}).get("kappas", []) if float(k) != 0.0})
    if len(ks) > 4:
        ks = [ks[0], ks[len(ks) // 3], ks[2 * len(ks) // 3], ks[-1]]
    return tuple(ks)


def criterion_curves(rm: RunModel, x: Array, kappas: tuple[float, ...] = CURVE_KAPPAS) -> dict[str, Array]:
    """EI (ξ = 0, eq. 4.20), ERI(κ) (eq. 4.39) and CB(κ) (eq. 4.41) at θ = x (M,), D = 1.

    μ_best and s_best are those of the model's data point minimising E_q + κ s (eq. 4.36-4.38).

    Returns:
        ``"EI"`` and ``"ERI κ=k"`` (maximised), ``"CB κ=k"`` for κ in ``kappas`` and κ = 0
        (minimised), each of shape (M,).
    """
    m = rm.model.moments(rm.box.to_unit(x[:, None]))
    m_data = rm.model.moments(rm.X_fit)
    _, mu0, _ = criteria.incumbent(m_data, 0.0)
    out = {"EI": criteria.expected_improvement(m, mu0)[0]}
    for k in kappas:
        _, mu_b, s_b = criteria.incumbent(m_data, k)
        out[f"ERI κ={k:g}"] = criteria.expected_risk_improvement(m, k, mu_b, s_b)[0]
    for k in (kappas[0], 0.0, *kappas[1:]):
        out[f"CB κ={k:g}"] = criteria.confidence_bound(m, k)[0]
    return out


def selection_points(store: RunStore, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of `extras.selection_rows` that belong on the run's model plot: picks under the
    run's own cost weights (a reweighted selection models other costs)."""
    keep = []
    for sid in store.selection_ids():
        w = store.selection(sid).get("weights")
        if isinstance(w, str) and w and json.loads(w) != store.weights:
            continue
        keep.append(sid)
    return [r for r in rows if r["selection"] in keep]


def kappa_sweeps(rows: list[dict[str, Any]], names: list[str]) -> list[dict[str, Any]]:
    """Selections (rows of `extras.selection_rows`) with at least two finite κ: κ (K,) sorted,
    θ* (K, D), predicted mean and sd (K,)."""
    out = []
    for sid in sorted({r["selection"] for r in rows}):
        rs = sorted((r for r in rows if r["selection"] == sid and math.isfinite(r["kappa"])), key=lambda r: r["kappa"])
        if len(rs) < 2:
            continue
        out.append({"selection": sid, "label": rs[0]["label"], "criterion": rs[0]["criterion"],
                    "kappa": np.array([r["kappa"] for r in rs]),
                    "theta": np.array([[r["theta"][n] for n in names] for r in rs]),
                    "pred_mean": np.array([r["pred_mean"] for r in rs]), "pred_sd": np.array([r["pred_sd"] for r in rs])})
    return out


def evaluation_data(store: RunStore, eid: int) -> dict[str, Any]:
    """One stored evaluation: labels (P,), costs and failed (P, R), sample mean/sd and failure
    counts (P,), the tests, and — when it evaluated a stored selection row for row — that
    selection's predicted mean and sd (P,) (else None); ``weights``, the cost weights its costs
    are under (the run's for evaluations stored before evaluations recorded them)."""
    ev = store.evaluation(eid)
    labels = list(json.loads(ev["labels"]))
    costs = np.atleast_2d(np.asarray(ev["costs"], dtype=float))
    sid = int(ev.get("selection", -1))
    pred_mean = pred_sd = None
    if sid >= 0 and sid in store.selection_ids():
        sel = store.selection(sid)
        pm = np.atleast_1d(np.asarray(sel.get("pred_mean", []), dtype=float))
        if len(pm) == len(labels):
            pred_mean, pred_sd = pm, np.atleast_1d(np.asarray(sel["pred_sd"], dtype=float))
    return {"evaluation": eid, "selection": sid, "labels": labels, "costs": costs,
            "failed": np.atleast_2d(np.asarray(ev["failed"], dtype=bool)),
            "mean": np.atleast_1d(np.asarray(ev["mean"], dtype=float)), "sd": np.atleast_1d(np.asarray(ev["sd"], dtype=float)),
            "n_failed": np.atleast_1d(np.asarray(ev["n_failed"], dtype=int)),
            "tests": list(json.loads(ev.get("tests", "[]") or "[]")), "pred_mean": pred_mean, "pred_sd": pred_sd,
            "weights": json.loads(ev["weights"]) if "weights" in ev else store.weights}


def significance_marks(ev: dict[str, Any], alpha: float = 0.05) -> list[str]:
    """Fig. 5.4's marks per evaluated policy, each against the policy before it (P,): "★" for a
    significantly lower mean (Welch, p < alpha), "▲" for a significantly lower variance (F-test,
    p < alpha), from the stored tests; "" for the first policy and where neither holds."""
    tests = {(t["a"], t["b"]): t for t in ev["tests"]}
    labels, mean, sd = ev["labels"], ev["mean"], ev["sd"]
    marks = [""]
    for n in range(1, len(labels)):
        t = tests.get((labels[n - 1], labels[n])) or tests.get((labels[n], labels[n - 1]))
        mark = ""
        if t is not None:
            if t["welch_p"] < alpha and mean[n] < mean[n - 1]:
                mark += "★"
            if t["f_p"] < alpha and sd[n] < sd[n - 1]:
                mark += "▲"
        marks.append(mark)
    return marks
