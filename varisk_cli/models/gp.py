"""Homoscedastic GP cost model with MAP hyperparameters (section 2.3.1, eqs. 2.11-2.16).

Model, in standardised cost units z = (y - mean) / sd and unit-scaled θ:

    z = m 1 + J(Θ) + ε,   J ~ GP(0, k_f) with k_f the SE kernel (2.11),   ε ~ N(0, σ_n² I)   (2.12)

Hyperparameters ψ = (log σ_f, log ℓ_1..D, log σ_n) maximise, by bounded L-BFGS-B with this analytic
gradient, the log posterior

    log p(z | Θ, ψ, m̂) + Σ_k log N(log ψ_k | m_k, s_k²)           (2.15 with the priors of eq. 4.40)

where the constant mean is profiled out analytically: with K = K_f + σ_n² I,

    m̂(ψ) = 1ᵀK⁻¹z / 1ᵀK⁻¹1,   α = K⁻¹(z - m̂ 1),
    log p = -½ (z - m̂1)ᵀ α - ½ log|K| - (N/2) log 2π.

Because m̂ maximises log p for each ψ, d log p/dψ equals the partial derivative at fixed m = m̂
(envelope theorem), so eq. 2.16 stays exact:  ∂ log p/∂ψ_i = ½ tr((ααᵀ - K⁻¹) ∂K/∂ψ_i).

Prediction (eqs. 2.13-2.14): a* = m̂ + k*ᵀα, c*² = σ_f² - k*ᵀK⁻¹k*; the noise log variance is
μ* = log σ_n², σ*² = 0, so the GP is the homoscedastic special case of `Moments`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.linalg import cho_solve, solve_triangular

from varisk_cli.errors import ModelError
from varisk_cli.models._numerics import (
    OPTIMIZERS,
    ModelWarning,
    as_query,
    cho_inverse,
    cholesky_jitter,
    degenerate_costs,
    make_rng,
    minimize_bounded,
    validate_xy,
)
from varisk_cli.models.base import Moments
from varisk_cli.models.kernels import se, se_input_grad, se_trace_grad
from varisk_cli.models.priors import LogNormalPrior, log_prior, prior_from_array, prior_to_array
from varisk_cli.scaling import Standardizer

Array = np.ndarray
Prior = LogNormalPrior | tuple[float, float] | None

#: Box for ψ in standardised units: (log σ_f, log ℓ, log σ_n).
LOG_SF_BOUNDS = (math.log(1e-2), math.log(1e2))
LOG_LS_BOUNDS = (math.log(1e-3), math.log(1e3))
LOG_SN_BOUNDS = (math.log(1e-4), math.log(1e1))


def gp_log_posterior(
    params: Array,
    X: Array,
    z: Array,
    priors: tuple[LogNormalPrior | None, LogNormalPrior | None, LogNormalPrior | None],
    jitter: float | None = None,
) -> tuple[float, Array, dict[str, Any]]:
    """Log posterior of ψ with the mean profiled out, and its exact gradient (eqs. 2.15-2.16, 4.40).

    Args:
        params: ψ = (log σ_f, log ℓ_1..D, log σ_n), shape (D + 2,).
        X: unit-scaled inputs, shape (N, D).
        z: standardised costs, shape (N,).
        priors: priors on (log σ_f, log ℓ, log σ_n); None is flat.
        jitter: fixed diagonal jitter, or None to add one only if the Cholesky fails.

    Returns:
        (log posterior, gradient (D + 2,), factors {"L", "alpha", "mean", "jitter", "Kf"}).
    """
    D = X.shape[1]
    log_sf, log_ls, log_sn = float(params[0]), params[1 : D + 1], float(params[D + 1])
    N = X.shape[0]
    Kf = se(X, None, log_sf, log_ls)
    sn2 = math.exp(2.0 * log_sn)
    L, jit = cholesky_jitter(Kf + sn2 * np.eye(N), jitter)
    Kinv = cho_inverse(L)
    ones_Kinv = Kinv.sum(axis=0)
    mean = float(ones_Kinv @ z / ones_Kinv.sum())
    r = z - mean
    alpha = Kinv @ r
    value = -0.5 * float(r @ alpha) - float(np.sum(np.log(np.diag(L)))) - 0.5 * N * math.log(2.0 * math.pi)
    W = np.outer(alpha, alpha) - Kinv
    g_sf, g_ls = se_trace_grad(X, Kf, 0.5 * W, log_ls)
    g_sn = sn2 * float(np.trace(W))
    grad = np.concatenate([[g_sf], g_ls, [g_sn]])
    for prior, sl in zip(priors, (slice(0, 1), slice(1, D + 1), slice(D + 1, D + 2)), strict=True):
        pv, pg = log_prior(prior, params[sl])
        value += pv
        grad[sl] += pg
    return value, grad, {"L": L, "alpha": alpha, "mean": mean, "jitter": jit, "Kf": Kf}


class GP:
    """Homoscedastic GP regression of cost on unit-scaled θ, MAP hyperparameters (eqs. 2.11-2.16).

    Args:
        restarts: random restarts of the local solve (each from a random ψ), default 30.
        log_ls_prior: (mean, sd) of log ℓ_d in unit-scaled θ (eq. 4.40), None for flat.
        log_sf_prior: (mean, sd) of log σ_f in standardised cost units, None for flat.
        log_sn_prior: (mean, sd) of log σ_n in standardised cost units, None for flat.
        random_state: seed or Generator for the restarts (never global state).
        max_evals: evaluation cap of each local solve (see `_numerics.minimize_bounded`).
        ftol_rel: relative tolerance on the objective of each local solve.
        optimizer: local solver: "lbfgsb" (scipy, default), or nlopt's "mma" / "slsqp" (thesis 3.3.3
            used MMA; slower here, see `_numerics.minimize_bounded`).

    Fitted attributes: X_ (N, D), y_ (N,), lengthscales_ (D,), signal_sd_ and noise_sd_ (cost
    units), mean_ (cost units), log_posterior_ (MAP log posterior as a density of y in cost units),
    jitter_, n_restarts_run_.
    """

    kind = "gp"

    def __init__(
        self,
        *,
        restarts: int = 30,
        log_ls_prior: Prior = (0.0, 3.0),
        log_sf_prior: Prior = (0.0, 3.0),
        log_sn_prior: Prior = (-2.0, 3.0),
        random_state: int | np.random.Generator | None = None,
        max_evals: int = 200,
        ftol_rel: float = 1e-6,
        optimizer: str = "lbfgsb",
    ) -> None:
        self.restarts = restarts
        self.log_ls_prior = log_ls_prior
        self.log_sf_prior = log_sf_prior
        self.log_sn_prior = log_sn_prior
        self.random_state = random_state
        self.max_evals = max_evals
        self.ftol_rel = ftol_rel
        self.optimizer = optimizer
        if optimizer not in OPTIMIZERS:
            raise ModelError(f"optimizer must be one of {OPTIMIZERS}, got {optimizer!r}")

    def _priors(self) -> tuple[LogNormalPrior | None, LogNormalPrior | None, LogNormalPrior | None]:
        return (
            LogNormalPrior.coerce(self.log_sf_prior),
            LogNormalPrior.coerce(self.log_ls_prior),
            LogNormalPrior.coerce(self.log_sn_prior),
        )

    @staticmethod
    def _bounds(D: int) -> tuple[Array, Array]:
        lo = np.array([LOG_SF_BOUNDS[0], *([LOG_LS_BOUNDS[0]] * D), LOG_SN_BOUNDS[0]])
        hi = np.array([LOG_SF_BOUNDS[1], *([LOG_LS_BOUNDS[1]] * D), LOG_SN_BOUNDS[1]])
        return lo, hi

    @staticmethod
    def _random_start(rng: np.random.Generator, D: int) -> Array:
        """ψ with σ_f ∈ [0.3, 3], ℓ_d ∈ [0.05, 2], σ_n ∈ [0.01, 1] log-uniformly (standardised units)."""
        return np.concatenate(
            [
                rng.uniform(math.log(0.3), math.log(3.0), 1),
                rng.uniform(math.log(0.05), math.log(2.0), D),
                rng.uniform(math.log(0.01), math.log(1.0), 1),
            ]
        )

    def fit(self, X: Array, y: Array, *, warm_start: Mapping[str, Any] | None = None) -> GP:
        """Fit ψ by MAP on X (N, D) in [0, 1]^D and costs y (N,). Returns self.

        Local solves start from ``warm_start`` (a previous `state()`, if given) and from
        ``restarts`` random ψ; with neither, from σ_f = 1, ℓ = 0.3, σ_n = 0.1. The best wins.
        """
        X, y = validate_xy(X, y)
        D = X.shape[1]
        std = Standardizer().fit(y)
        z = std.transform(y)
        rng = make_rng(self.random_state)
        priors = self._priors()
        lo, hi = self._bounds(D)
        starts = []
        if warm_start is not None:
            starts.append(self._warm_params(warm_start, D, std.sd_))
        starts += [self._random_start(rng, D) for _ in range(int(self.restarts))]
        default = np.array([0.0, *([math.log(0.3)] * D), math.log(0.1)])
        reason = degenerate_costs(y)
        if reason is not None:
            warnings.warn(ModelWarning(
                f"GP: {reason}, so the cost's spread cannot be learnt; the model keeps its default "
                "hyperparameters (signal sd 1, noise sd 0.1, in cost units when the costs are constant) "
                "and its sd is a guess. Evaluate more, and more different, policies before trusting it"),
                stacklevel=2)
            starts = []
        elif not starts:
            starts.append(default)

        def negative(p: Array) -> tuple[float, Array]:
            v, g, _ = gp_log_posterior(p, X, z, priors)
            return -v, -g

        best_p, best_f = default if not starts else starts[0], np.inf
        for p0 in starts:
            p, f, _ = minimize_bounded(
                negative,
                p0,
                lo,
                hi,
                max_evals=self.max_evals,
                ftol_rel=self.ftol_rel,
                method=self.optimizer,
            )
            if f < best_f:
                best_p, best_f = p, f
        try:
            value, _, fac = gp_log_posterior(np.clip(best_p, lo, hi), X, z, priors)
        except np.linalg.LinAlgError as err:
            raise ModelError(f"GP fit failed: {err}; check X and y for degenerate data") from err
        self._set_fitted(X, y, std, np.clip(best_p, lo, hi), fac, value, len(starts))
        return self

    @staticmethod
    def _warm_params(state: Mapping[str, Any], D: int, sd: float) -> Array:
        """ψ of a previous fit, re-expressed in the new standardisation (σ's are kept in cost units)."""
        log_ls = np.atleast_1d(np.asarray(state["log_lengthscales"], dtype=float))
        if log_ls.shape != (D,):
            raise ModelError(f"warm start has {log_ls.size} length-scales but the data have D={D}")
        return np.concatenate(
            [
                [math.log(float(state["signal_sd"]) / sd)],
                log_ls,
                [math.log(float(state["noise_sd"]) / sd)],
            ]
        )

    def _set_fitted(
        self,
        X: Array,
        y: Array,
        std: Standardizer,
        params: Array,
        fac: dict[str, Any],
        value: float,
        n_restarts: int,
    ) -> None:
        D = X.shape[1]
        self.X_, self.y_, self.std_ = X, y, std
        self.params_ = params
        self.log_sf_, self.log_ls_, self.log_sn_ = float(params[0]), params[1 : D + 1], float(params[D + 1])
        self.L_, self.alpha_, self.mean_s_, self.jitter_ = fac["L"], fac["alpha"], fac["mean"], fac["jitter"]
        self.lengthscales_ = np.exp(self.log_ls_)
        self.signal_sd_ = math.exp(self.log_sf_) * std.sd_
        self.noise_sd_ = math.exp(self.log_sn_) * std.sd_
        self.mean_ = std.inverse(self.mean_s_).item()
        # A density of y in cost units: the standardisation z = (y - m)/sd has Jacobian sd^{-N}.
        self.log_posterior_ = float(value) - X.shape[0] * math.log(std.sd_)
        self.n_restarts_run_ = int(n_restarts)

    def moments(self, X: Array, grad: bool = False) -> Moments:
        """Predictive moments at X (M, D) in cost units (eqs. 2.13-2.14).

        a = sd·(m̂ + k*ᵀα) + mean, c2 = sd²·(σ_f² - k*ᵀK⁻¹k*), mu = log σ_n² + 2 log sd, s2 = 0;
        with ``grad``: da = sd·Σ_i α_i ∂k_i/∂x*, dc2 = -2 sd²·Σ_i (K⁻¹k*)_i ∂k_i/∂x*, dmu = ds2 = 0,
        each (M, D), w.r.t. unit-scaled x*.
        """
        X = as_query(X, self.X_.shape[1])
        M = X.shape[0]
        sd = self.std_.sd_
        Ks = se(X, self.X_, self.log_sf_, self.log_ls_)
        V = solve_triangular(self.L_, Ks.T, lower=True, check_finite=False)
        a = (self.mean_s_ + Ks @ self.alpha_) * sd + self.std_.mean_
        c2 = np.maximum(math.exp(2.0 * self.log_sf_) - np.sum(V * V, axis=0), 0.0) * sd**2
        mu = np.full(M, 2.0 * self.log_sn_ + 2.0 * math.log(sd))
        s2 = np.zeros(M)
        if not grad:
            return Moments(a, c2, mu, s2)
        beta = cho_solve((self.L_, True), Ks.T, check_finite=False).T
        da = se_input_grad(X, self.X_, Ks, self.alpha_, self.log_ls_) * sd
        dc2 = -2.0 * se_input_grad(X, self.X_, Ks, beta, self.log_ls_) * sd**2
        zeros = np.zeros_like(da)
        return Moments(a, c2, mu, s2, da, dc2, zeros, zeros.copy())

    def predict(self, X: Array) -> tuple[Array, Array]:
        """(mean (M,), variance (M,)) of the cost at X (M, D): a*, c*² + σ_n² (eqs. 2.13-2.14, 4.10)."""
        m = self.moments(X)
        return m.mean, m.var

    def state(self) -> dict[str, Any]:
        """Flat dict (arrays, floats, ints, strings) that rebuilds this fit without refitting."""
        return {
            "kind": self.kind,
            "X": self.X_.copy(),
            "y": self.y_.copy(),
            "y_mean": self.std_.mean_,
            "y_sd": self.std_.sd_,
            "log_sf": self.log_sf_,
            "log_lengthscales": self.log_ls_.copy(),
            "log_sn": self.log_sn_,
            "signal_sd": self.signal_sd_,
            "noise_sd": self.noise_sd_,
            "mean_std": self.mean_s_,
            "jitter": self.jitter_,
            "log_posterior": self.log_posterior_,
            "n_restarts_run": self.n_restarts_run_,
            "log_ls_prior": prior_to_array(self.log_ls_prior),
            "log_sf_prior": prior_to_array(self.log_sf_prior),
            "log_sn_prior": prior_to_array(self.log_sn_prior),
            "restarts": int(self.restarts),
            "max_evals": int(self.max_evals),
            "ftol_rel": float(self.ftol_rel),
            "optimizer": str(self.optimizer),
        }

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> GP:
        """Rebuild a fitted GP from `state()` without refitting (same factors, same moments)."""
        if str(state.get("kind")) != cls.kind:
            raise ModelError(f"state is of kind {state.get('kind')!r}, not {cls.kind!r}")
        model = cls(
            log_ls_prior=prior_from_array(state["log_ls_prior"]),
            log_sf_prior=prior_from_array(state["log_sf_prior"]),
            log_sn_prior=prior_from_array(state["log_sn_prior"]),
            restarts=int(state["restarts"]),
            max_evals=int(state["max_evals"]),
            ftol_rel=float(state["ftol_rel"]),
            optimizer=str(state.get("optimizer", "lbfgsb")),
        )
        X = np.asarray(state["X"], dtype=float)
        y = np.asarray(state["y"], dtype=float)
        std = Standardizer()
        std.mean_, std.sd_ = float(state["y_mean"]), float(state["y_sd"])
        params = np.concatenate(
            [[float(state["log_sf"])], np.atleast_1d(state["log_lengthscales"]), [float(state["log_sn"])]]
        )
        _, _, fac = gp_log_posterior(
            params, X, std.transform(y), model._priors(), jitter=float(state["jitter"])
        )
        fac["mean"] = float(state["mean_std"])
        value = float(state["log_posterior"]) + X.shape[0] * math.log(std.sd_)
        model._set_fitted(X, y, std, params, fac, value, int(state["n_restarts_run"]))
        return model
