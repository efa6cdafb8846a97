"""Fit a model on a history, optimise a criterion under the policy's constraints.

The public layer below both the model-based algorithms (`varisk_cli.algorithms`) and offline
selection (`varisk_cli.selection`, the report): projection onto the feasible set, the unit box,
model fitting with warm starts, criterion arguments, and multi-start optimisation of a selection
criterion over the unit box under the policy's constraints. It imports no algorithm (`History` is
only a type here).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import optimize as sopt

from varisk_cli import criteria
from varisk_cli.errors import ModelError, UserError, did_you_mean
from varisk_cli.models.base import Moments
from varisk_cli.policies.base import Policy
from varisk_cli.scaling import UnitBox

if TYPE_CHECKING:
    from varisk_cli.algorithms.base import History

Array = np.ndarray

__all__ = [
    "LOCAL_STARTS",
    "RAW_SAMPLES",
    "Objective",
    "build_model",
    "check_criterion",
    "criterion_objective",
    "criterion_params",
    "criterion_values",
    "extrapolation",
    "fit_model",
    "optimize_criterion",
    "predictive",
    "project_feasible",
    "snap_to_bounds",
    "state_matches",
    "to_feasible_theta",
    "unit_box",
    "unit_constraints",
    "usable_data",
]


def project_feasible(policy: Policy, theta: Array) -> Array:
    """The feasible θ closest to ``theta`` in unit-scaled distance.

    Solves min_θ Σ_d ((θ_d − θ0_d)/(u_d − l_d))² s.t. l <= θ <= u, c(θ) <= 0 with SLSQP
    (box-only policies: a clip). Returns ``theta`` itself when it is already feasible.

    Args:
        theta: shape (D,), physical units.

    Returns:
        shape (D,), feasible (raises ``RuntimeError`` if SLSQP finds no feasible point).
    """
    theta0 = np.clip(np.asarray(theta, dtype=float), policy.lower, policy.upper)
    if policy.n_constraints == 0 or not policy.violation(theta0):
        return theta0
    span = policy.upper - policy.lower

    def obj(t: Array) -> tuple[float, Array]:
        r = (t - theta0) / span
        return float(r @ r), 2.0 * r / span

    cons = {"type": "ineq", "fun": lambda t: -policy.constraints(t)[0],
            "jac": lambda t: -policy.constraints(t)[1]}
    best = None
    for start in (theta0, 0.5 * (policy.lower + policy.upper)):
        res = sopt.minimize(obj, start, jac=True, method="SLSQP", constraints=[cons],
                            bounds=list(zip(policy.lower, policy.upper, strict=True)),
                            options={"maxiter": 200, "ftol": 1e-12})
        cand = np.clip(res.x, policy.lower, policy.upper)
        if not policy.violation(cand, tol=1e-9) and (best is None or obj(cand)[0] < obj(best)[0]):
            best = cand
    if best is None:
        raise RuntimeError(f"could not project {theta0} onto the feasible set of the policy")
    return best



def unit_box(policy: Policy) -> UnitBox:
    """The policy's box as a `UnitBox`: every model and criterion works in u ∈ [0, 1]^D."""
    return UnitBox(policy.lower, policy.upper)


def usable_data(history: History, cost: Array | None = None) -> tuple[Array, Array, Array]:
    """The rows a model can learn from: finite cost (`History.usable`), θ in physical units.

    Failed trials carry a finite penalty cost built in by the task, so they are data like any
    other; rows with a NaN cost (a user task that raised) are left out.

    Args:
        cost: shape (N,), costs to use instead of ``history.cost`` (e.g. reweighted, eq. 5.17).

    Returns:
        theta (n, D), y (n,), indices of those rows in the history (n,).
    """
    y_all = history.cost if cost is None else np.asarray(cost, dtype=float)
    rows = np.flatnonzero(np.isfinite(y_all))
    return history.theta[rows], y_all[rows], rows


def fit_model(X_unit: Array, y: Array, settings: Mapping[str, Any], *, rng: np.random.Generator,
              warm_start: Mapping[str, Any] | None = None) -> Any:
    """Fit the cost model ``settings`` describes on X_unit (n, D) and costs y (n,).

    ``settings`` is the algorithm's ``model`` block: ``kind`` (``vhgp`` | ``gp``) and the model's
    own keyword settings (``restarts``, ``log_ls_prior``, ...; YAML lists for ``*_prior`` become
    tuples); ``random_state`` is ``rng``. A warm start from a previous fit (``state()``) of the
    same kind and dimension is used (Alg. 2 step a); one that does not fit these data is dropped
    and the model is fitted from its restarts.

    Raises:
        UserError: an unknown kind or a setting the model does not take.
    """
    kind = str(settings.get("kind", "vhgp"))
    model = build_model(settings, rng)
    if warm_start is not None and str(warm_start.get("kind", kind)) == kind:
        try:
            return model.fit(X_unit, y, warm_start=warm_start)
        except (ModelError, KeyError, ValueError):
            model = build_model(settings, rng)
    return model.fit(X_unit, y)


def build_model(settings: Mapping[str, Any], rng: np.random.Generator | None = None) -> Any:
    """The unfitted model of an algorithm's ``model`` block (see `fit_model`).

    Algorithms call it at construction too, so a bad ``model`` block is reported when the config
    is validated, not in the middle of a run.

    Raises:
        UserError: an unknown kind or a setting the model does not take.
    """
    from varisk_cli.models import make_model, model_kinds, model_settings

    opts = {k: tuple(v) if k.endswith("_prior") and isinstance(v, list) else v
            for k, v in settings.items() if k != "kind"}
    kind = str(settings.get("kind", "vhgp"))
    if kind not in model_kinds():
        raise UserError("algorithm.model.kind", f"unknown model kind {kind!r}{did_you_mean(kind, model_kinds())}",
                        f"known kinds: {', '.join(model_kinds())}")
    known = model_settings(kind)
    for key in opts:
        if key not in known:
            raise UserError(f"algorithm.model.{key}", f"the {kind} model has no setting {key!r}{did_you_mean(key, known)}",
                            f"its settings: kind, {', '.join(known)}")
    try:
        return make_model(kind, **opts, random_state=rng)
    except (ModelError, TypeError, ValueError) as err:
        raise UserError("algorithm.model", f"cannot build the {kind!r} model: {err}",
                        "use kind gp or vhgp with that model's settings (restarts, log_ls_prior, optimizer, ...)",
                        dict(settings)) from err


def state_matches(state: Mapping[str, Any], X_unit: Array, y: Array) -> bool:
    """True when a stored model state was fitted on exactly these data (so it can be rebuilt)."""
    if "X" not in state or "y" not in state:
        return False
    Xs, ys = np.asarray(state["X"], dtype=float), np.asarray(state["y"], dtype=float)
    return bool(Xs.shape == X_unit.shape and ys.shape == y.shape and np.allclose(Xs, X_unit, atol=1e-12)
                and np.allclose(ys, y, rtol=1e-12, atol=1e-12))


def predictive(model: Any, X_unit: Array) -> tuple[Array, Array]:
    """Predictive mean E_q[Ĵ] (eq. 4.9) and sd √V_q[Ĵ] (eq. 4.10) at X_unit (M, D), each (M,)."""
    m: Moments = model.moments(np.atleast_2d(X_unit))
    return m.mean, np.sqrt(np.maximum(m.var, 0.0))


def check_criterion(name: str, field: str = "criterion") -> criteria.CriterionInfo:
    """The registered criterion ``name``, or a `UserError` listing the known ones."""
    if name == "gamma":
        raise UserError(field, "the exact exponential utility γ (eq. 2.23) is not defined under the VHGP "
                        "predictive: E[exp(κ²e^g/8)] diverges for every κ ≠ 0, so no number it gave was "
                        "meaningful", "use gamma_approx (eq. 2.27, the thesis' approximation), cb, var or cvar",
                        name)
    if name not in criteria.CRITERIA:
        raise UserError(field, f"unknown criterion {name!r}",
                        f"choose one of {sorted(criteria.CRITERIA)}", name)
    return criteria.CRITERIA[name]


def criterion_params(name: str, model: Any, X_data_unit: Array, *, kappa: float = 0.0,
                     xi: float = 0.0, alpha: float | None = None, spread: str | None = None) -> dict[str, Any]:
    """Arguments of criterion ``name`` computed from the model and its data points.

    μ_best, s_best: E_q and √V_q of the data point minimising E_q + κ√V_q (Alg. 2, eq. 4.36-4.38;
    κ = 0 gives μ_best = min_j E_q[Ĵ(θ_j)] for EI/PI); ``xi`` is ξ·σ_f (Lizotte's scaling, 2.3.2),
    with σ_f the model's signal sd in cost units. ``alpha`` (VaR/CVaR level) and ``spread``
    ("total" | "noise", `criteria.SPREADS`) are passed to the criteria that take them; None keeps
    the criterion's default.

    Raises:
        UserError: ``alpha`` outside (0, 1) or an unknown ``spread``.
    """
    info = check_criterion(name)
    params: dict[str, Any] = {}
    if alpha is not None and "alpha" in info.options:
        if not 0.0 < float(alpha) < 1.0:
            raise UserError("alpha", "the VaR/CVaR level must lie strictly between 0 and 1",
                            "e.g. alpha 0.9 (the worst 10 % of outcomes)", alpha)
        params["alpha"] = float(alpha)
    if spread is not None and "spread" in info.options:
        if spread not in criteria.SPREADS:
            raise UserError("spread", f"unknown spread {spread!r}",
                            f"choose one of {list(criteria.SPREADS)} (total: the thesis' V_q; noise: outcomes only)",
                            spread)
        params["spread"] = str(spread)
    needs = set(info.args) | ({"xi"} & set(info.options))
    if {"mu_best", "s_best"} & needs:
        m = model.moments(X_data_unit)
        k = kappa if "kappa" in info.args else 0.0
        _, mu_best, s_best = criteria.incumbent(m, k)
        params["mu_best"] = mu_best
        if "s_best" in needs:
            params["s_best"] = s_best
    if "kappa" in needs:
        params["kappa"] = float(kappa)
    if "xi" in needs:
        params["xi"] = float(xi) * float(model.signal_sd_)
    return params


Objective = Callable[[Array], tuple[float, Array]]

#: Quasi-random points a criterion search values in one vectorised call before its local runs.
RAW_SAMPLES = 512
#: Local SLSQP runs of a criterion search, from the best of those points (`optimize_criterion`).
LOCAL_STARTS = 4


def criterion_objective(name: str, model: Any, params: Mapping[str, Any]) -> Objective:
    """u (D,) -> (criterion value, gradient (D,)) in unit space, in the criterion's own sense."""
    info = check_criterion(name)
    args = [params[a] for a in info.args]
    opts = {k: params[k] for k in info.options if k in params}

    def fun(u: Array) -> tuple[float, Array]:
        m = model.moments(np.atleast_2d(u), grad=True)
        v, g = info.func(m, *args, **opts)
        return float(v[0]), np.zeros(u.shape[-1]) if g is None else np.asarray(g[0], dtype=float)

    return fun


def criterion_values(name: str, model: Any, params: Mapping[str, Any], X_unit: Array) -> Array:
    """Criterion ``name`` at X_unit (M, D), shape (M,), in the criterion's own sense."""
    info = check_criterion(name)
    m = model.moments(np.atleast_2d(X_unit))
    v, _ = info.func(m, *[params[a] for a in info.args],
                     **{k: params[k] for k in info.options if k in params})
    return np.asarray(v, dtype=float)


def unit_constraints(policy: Policy, center: Array | None = None, radius: float | None = None
                     ) -> tuple[Callable[[Array], tuple[Array, Array]] | None, int]:
    """The policy's c(θ) <= 0 in unit space, plus the ball ‖u − center‖² − radius² <= 0 if given.

    Returns:
        (u (D,) -> (c (m,), dc/du (m, D)), m), or (None, 0) when there is nothing to impose.
    """
    box = unit_box(policy)
    cfun = box.constraints_in_unit(policy.constraints) if policy.n_constraints else None
    if center is None or radius is None:
        return cfun, policy.n_constraints
    c0, r2 = np.asarray(center, dtype=float), float(radius) ** 2

    def combined(u: Array) -> tuple[Array, Array]:
        d = u - c0
        ball_c, ball_dc = np.array([d @ d - r2]), 2.0 * d[None, :]
        if cfun is None:
            return ball_c, ball_dc
        c, dc = cfun(u)
        return np.concatenate([c, ball_c]), np.vstack([dc, ball_dc])

    return combined, policy.n_constraints + 1


def optimize_criterion(name: str, model: Any, params: Mapping[str, Any], policy: Policy, *,
                       starts: int, rng: np.random.Generator, candidates: Array | None = None,
                       center: Array | None = None, radius: float | None = None,
                       raw_samples: int = RAW_SAMPLES) -> tuple[Array, float]:
    """Screened constrained optimisation of a criterion over the unit box (Alg. 1/2 step b).

    Searches u ∈ [0, 1]^D (or, for Alg. 4, the ball ‖u − center‖ <= radius within the box) under
    the policy's constraints mapped to unit space: the criterion is valued in one vectorised call
    on ``raw_samples`` quasi-random points (uniform in the ball for Alg. 4), the ``candidates``
    (e.g. the data points) and points near the best of them, and SLSQP runs from the ``starts``
    best (`varisk_cli.optim.optimize_screened`); the result is never worse than the best candidate.

    Args:
        candidates: unit-space points (K, D), feasible, valued with the pool.
        starts: local SLSQP runs. raw_samples: size of the quasi-random pool.

    Returns:
        (u* (D,) feasible, criterion value at u* in the criterion's own sense).
    """
    from varisk_cli.optim import NoFeasiblePoint, optimize_screened

    info = check_criterion(name)
    maximize = info.sense == "max"
    dim = policy.dim
    lower, upper = np.zeros(dim), np.ones(dim)
    sampler = None
    if center is not None and radius is not None:
        c0, rad = np.asarray(center, dtype=float), float(radius)
        lower, upper = np.clip(c0 - rad, 0.0, 1.0), np.clip(c0 + rad, 0.0, 1.0)

        def sampler(gen: np.random.Generator, n: int) -> Array:
            # uniform in the ball; clipping to the box (which holds the centre) keeps a point in it
            d = gen.standard_normal((n, dim))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            return np.clip(c0 + rad * d * gen.uniform(size=(n, 1)) ** (1.0 / dim), lower, upper)

    cfun, m = unit_constraints(policy, center, radius)
    fun = criterion_objective(name, model, params)
    best_u, best_v = None, None
    if candidates is not None and len(candidates):
        vals = criterion_values(name, model, params, candidates)
        j = int(np.nanargmax(vals) if maximize else np.nanargmin(vals))
        best_u, best_v = np.asarray(candidates[j], dtype=float), float(vals[j])
    try:
        res = optimize_screened(fun, lambda X: criterion_values(name, model, params, X), lower, upper,
                                rng=rng, constraints=cfun, n_constraints=m, raw_samples=int(raw_samples),
                                starts=int(starts), x0=candidates, sampler=sampler, maximize=maximize)
    except NoFeasiblePoint:
        res = None
    if res is not None and res.feasible and np.all(np.isfinite(res.x)):
        better = best_v is None or (res.f > best_v if maximize else res.f < best_v)
        if better:
            best_u, best_v = np.asarray(res.x, dtype=float), float(res.f)
    if best_u is None or best_v is None:
        raise RuntimeError(f"the optimisation of {name} found no feasible point")
    return np.clip(best_u, 0.0, 1.0), best_v


def to_feasible_theta(policy: Policy, u: Array) -> Array:
    """θ = from_unit(u), projected onto the feasible set when round-off left it just outside."""
    theta = np.clip(unit_box(policy).from_unit(u), policy.lower, policy.upper)
    if policy.violation(theta):
        theta = project_feasible(policy, theta)
    return theta


def snap_to_bounds(policy: Policy, theta: Array, rel: float = 1e-9) -> Array:
    """θ (D,) with values within ``rel`` of a box side's span from a bound set to that bound: a
    criterion optimum at a corner comes back from the unit box as 5.2e-18, not 0. Kept out of the
    proposals (their θ are stored and replayed as they were); selections use it."""
    theta = np.asarray(theta, dtype=float).copy()
    tol = rel * (policy.upper - policy.lower)
    theta = np.where(np.abs(theta - policy.lower) <= tol, policy.lower, theta)
    return np.where(np.abs(theta - policy.upper) <= tol, policy.upper, theta)


#: A pick is flagged as extrapolated when it lies farther than `EXTRAPOLATION_LENGTHSCALES`
#: length-scales (ℓ_f, unit-scaled) from every trial the model saw, or when the model's uncertainty
#: about the mean there (the latent c*²) is both a real part of the prediction — its share of the
#: predicted variance V_q, ``latent_share`` — and not pinned down by the data — its share of the
#: latent variance far from all data, ``prior_share``: latent share > `LATENT_SHARE` with prior
#: share > `PRIOR_SHARE`, or prior share > `PRIOR_SHARE_HIGH` with latent share > `LATENT_SHARE_LOW`.
#: Measured cases:
#:
#: * flagged: a CB pick with κ < 0 in an untried corner of the pendulum (23 trials: 0.96 ℓ from
#:   the nearest trial, latent share 0.98); the uBot 4.4.3 run's κ = −2 pick at the box corner
#:   λ = [15, 15, 1] (0.78 ℓ away, prior share 0.67, latent share 0.17: its spread is mostly the
#:   modelled noise, but the data leave two thirds of the prior uncertainty about its mean);
#: * not flagged: a well-tried quiet minimum, where the small cost noise makes even a well-known
#:   mean's c*² most of V_q (the quickstart's κ = 1.5 pick at x = 0.22: latent share 0.75, prior
#:   share 0.05); a trial of a model whose signal variance is small beside the noise, where c*²
#:   stays near its prior but is 2 % of V_q (prior share 0.83).
EXTRAPOLATION_LENGTHSCALES = 1.0
LATENT_SHARE = 0.5
PRIOR_SHARE = 0.25
PRIOR_SHARE_HIGH = 0.5
LATENT_SHARE_LOW = 0.1


def extrapolation(model: Any, X_fit: Array, x_unit: Array) -> list[dict[str, Any]]:
    """Whether the model extrapolates at each x_unit (M, D) given its data X_fit (N, D), unit space.

    Per point: ``distance`` (‖(x* − x_i)/ℓ_f‖ to the nearest data point), ``latent_share``
    (c*²/V_q, eq. 4.10), ``prior_share`` (c*² over the latent variance far from all data),
    ``flag`` and ``why`` (text; the rule above `EXTRAPOLATION_LENGTHSCALES`).
    """
    x = np.atleast_2d(np.asarray(x_unit, dtype=float))
    X = np.atleast_2d(np.asarray(X_fit, dtype=float))
    if x.shape[0] == 0:
        return []
    dim = x.shape[1]
    ls = np.asarray(getattr(model, "lengthscales_", np.ones(dim)), dtype=float).reshape(-1)
    d = (np.sqrt((((x[:, None, :] - X[None, :, :]) / ls) ** 2).sum(axis=2)).min(axis=1) if X.shape[0]
         else np.full(len(x), np.inf))
    prior_c2 = float(model.moments(np.full((1, dim), 1e3)).c2[0])
    m = model.moments(x)
    c2 = np.maximum(np.asarray(m.c2, dtype=float), 0.0)
    latent = c2 / np.maximum(np.asarray(m.var, dtype=float), 1e-300)
    share = c2 / prior_c2 if prior_c2 > 0 else np.zeros(len(x))
    out = []
    for i in range(len(x)):
        why = []
        if d[i] > EXTRAPOLATION_LENGTHSCALES:
            why.append(f"{d[i]:.2g} length-scales from the nearest trial")
        if (latent[i] > LATENT_SHARE and share[i] > PRIOR_SHARE) or (share[i] > PRIOR_SHARE_HIGH
                                                                    and latent[i] > LATENT_SHARE_LOW):
            why.append(f"the data leave {100 * share[i]:.0f} % of the model's prior uncertainty about the mean there "
                       f"(c*², {100 * latent[i]:.0f} % of its predicted variance)")
        out.append({"distance": float(d[i]), "latent_share": float(latent[i]), "prior_share": float(share[i]),
                    "flag": bool(why), "why": "; ".join(why)})
    return out
