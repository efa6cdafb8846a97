"""Policy-selection criteria: pure functions of the predictive moments (thesis 2.3.2, 2.4, 3.3.3, 4.3).

Every criterion takes a `Moments` of M query points — the VHGP predictive (eq. 4.8)

    q(Ĵ*) = ∫ N(Ĵ* | a*, c*² + e^{g*}) N(g* | μ*, σ*²) dg*,

a homoscedastic GP being σ*² = 0, μ* = log σ_n² — and returns ``(values, grad)``: values of shape
(M,), and, whenever ``m.da is not None``, the gradient with respect to the query inputs of shape
(M, D), obtained analytically by the chain rule through (a*, c*², μ*, σ*²). Gradients of the
moments that are None while ``m.da`` is given are taken as zero (a GP has no dμ*, dσ*²).

Integrals over the log noise variance g* use n-point Gauss–Hermite quadrature (eq. 4.21, n = 45 as
in the thesis): with g_i = μ* + √2 σ* ρ_i and p_i = w_i/√π (note: the density's normaliser is
1/√π in ρ; the 1/(√(2π) σ*) printed in 4.21 belongs to the integral over g*, not over ρ),
``∫ f(g) N(g | μ*, σ*²) dg ≈ Σ_i p_i f(g_i)``. The gradient returned is the exact derivative of
that quadrature (moving nodes, dg_i = dμ* + ρ_i dσ*²/(√2 σ*)), which is what an optimiser sees and
what finite differences check; for σ*² below 1e-10 (where 1/σ* would amplify rounding) it uses the
limit ∂/∂σ*² Σ p_i f(g_i) → ½ f''(μ*) (the heat-equation identity ∂E[f]/∂σ² = ½ E[f'']).
When every σ*² is exactly 0 (a GP) a 1-node rule is used, which is the closed form.

Which variance enters EI/PI/ERI: eq. 2.18 is written with s*² of eq. 2.14, the *latent* GP
variance, while the VHGP version (4.11-4.20) uses v*² = c*² + e^{g*}, the variance of a *noisy*
observation Ĵ*. This module follows 4.20 by default (``noise=True``), so a GP's EI is 2.18 with
s*² = c*² + σ_n², the σ*² → 0 limit of the VHGP expression; ``noise=False`` gives the literal 2.18
with s*² = c*² (improvement of the latent cost, as in Alg. 1), ignoring μ*, σ*².

Exploration bonus ``xi`` is in the units of the moments (standardised cost); the thesis and
Lizotte scale it by the signal standard deviation, so callers pass ``xi = ξ·σ_f``.

Senses: EI, PI, ERI are maximised; CB, VaR, CVaR, γ's approximation, the Sharpe ratio and the
mean are minimised (`CRITERIA` records this). The exact γ (eq. 2.23) is kept only for σ*² = 0 and
is not registered (see `exponential_utility`). numpy/scipy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.polynomial.hermite import hermgauss
from scipy.special import ndtr, ndtri

from varisk_cli.models.base import Moments

Array = np.ndarray
Result = tuple[Array, Array | None]

#: Below this σ*² the gradient through σ*² uses the heat-equation limit instead of 1/σ*.
_S2_TINY = 1e-10
_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


@lru_cache(maxsize=16)
def _gauss_hermite(n_nodes: int) -> tuple[Array, Array]:
    """Nodes ρ (n,) and probability weights p = w/√π (n,), summing to 1, for ∫ e^{-ρ²} h(ρ) dρ."""
    if n_nodes < 1:
        raise ValueError(f"n_nodes must be a positive integer, got {n_nodes}")
    rho, w = hermgauss(n_nodes)
    p = w / w.sum()
    rho.setflags(write=False)
    p.setflags(write=False)
    return rho, p


@dataclass
class _Parts:
    """The moments as checked 1-D float arrays, and their gradients (zeros where None)."""

    a: Array
    c2: Array
    mu: Array
    s2: Array
    grads: tuple[Array, Array, Array, Array] | None


def _parts(m: Moments) -> _Parts:
    a = np.atleast_1d(np.asarray(m.a, dtype=float))
    if a.ndim != 1:
        raise ValueError(f"Moments.a must have shape (M,), got {a.shape}")
    out = [a]
    for name in ("c2", "mu", "s2"):
        v = np.atleast_1d(np.asarray(getattr(m, name), dtype=float))
        if v.shape != a.shape:
            raise ValueError(f"Moments.{name} has shape {v.shape}, expected {a.shape} like Moments.a")
        out.append(v)
    # Tiny negative variances come from cancellation in k** − kᵀK⁻¹k; they mean zero.
    c2 = np.maximum(out[1], 0.0)
    s2 = np.maximum(out[3], 0.0)
    grads = None
    if m.da is not None:
        da = np.asarray(m.da, dtype=float)
        if da.ndim != 2 or da.shape[0] != a.shape[0]:
            raise ValueError(f"Moments.da must have shape (M, D) with M={a.shape[0]}, got {da.shape}")
        gl = [da]
        for name in ("dc2", "dmu", "ds2"):
            g = getattr(m, name)
            if g is None:
                gl.append(np.zeros_like(da))
                continue
            g = np.asarray(g, dtype=float)
            if g.shape != da.shape:
                raise ValueError(f"Moments.{name} has shape {g.shape}, expected {da.shape} like Moments.da")
            gl.append(g)
        grads = (gl[0], gl[1], gl[2], gl[3])
    return _Parts(a, c2, out[2], s2, grads)


def _chain(p: _Parts, ca: Array, cc2: Array, cmu: Array, cs2: Array) -> Array:
    """Σ_k (∂C/∂moment_k) · ∂moment_k/∂θ, shape (M, D)."""
    assert p.grads is not None
    da, dc2, dmu, ds2 = p.grads
    return ca[:, None] * da + cc2[:, None] * dc2 + cmu[:, None] * dmu + cs2[:, None] * ds2


def _noise_nodes(p: _Parts, n_nodes: int) -> tuple[Array, Array, Array, Array]:
    """Quadrature over g*: nodes ρ (n,), weights (n,), σ* (M,), e^{g_i} (M, n)."""
    if np.all(p.s2 == 0.0):
        rho, w = np.zeros(1), np.ones(1)
    else:
        rho, w = _gauss_hermite(n_nodes)
    sigma = np.sqrt(p.s2)
    g = p.mu[:, None] + _SQRT2 * sigma[:, None] * rho[None, :]
    return rho, w, sigma, np.exp(g)


def _s2_coef(s2: Array, sigma: Array, rho: Array, weights: Array, f_g: Array, f_gg: Array) -> Array:
    """∂/∂σ*² of Σ_i weights_i f(g_i), g_i = μ* + √2 σ* ρ_i, given f'(g_i), f''(g_i) of shape (M, n).

    ``weights`` are (n,) or, for a tilted rule, (M, n).
    """
    big = s2 > _S2_TINY
    all_big = bool(np.all(big))
    if all_big or np.any(big):
        sig = sigma if all_big else np.where(big, sigma, 1.0)
        moving = np.sum(f_g * weights * rho, axis=1) / (_SQRT2 * sig)
        if all_big:
            return moving
    heat = 0.5 * np.sum(f_gg * weights, axis=1)
    return heat if not np.any(big) else np.where(big, moving, heat)


def _given_g(kind: str, d: Array, V: Array) -> tuple[Array, Array, Array, Array]:
    """Improvement functional of N(Ĵ | a, V) and its derivatives F, ∂F/∂d, ∂F/∂V, ∂²F/∂V².

    d = μ_best + ξ − a (+ the ERI shift), broadcast against V; u = d/√V.
    ``kind == "ei"``: F = √V (uΦ(u) + φ(u)) (eq. 4.19); 0 where V = 0 (thesis 2.3.2).
    ``kind == "pi"``: F = Φ(u) (eq. 3.11); the indicator d > 0 where V = 0.
    """
    pos = V > 0.0
    all_pos = bool(np.all(pos))
    Vs = V if all_pos else np.where(pos, V, 1.0)
    s = np.sqrt(Vs)
    u = d / s
    Phi = ndtr(u)
    phi = _INV_SQRT_2PI * np.exp(-0.5 * u * u)
    if kind == "ei":
        F = np.maximum(s * (u * Phi + phi), 0.0)
        Fd = Phi
        FV = phi / (2.0 * s)
        FVV = phi * (u * u - 1.0) / (4.0 * s * Vs)
    else:
        F = Phi
        Fd = phi / s
        FV = -u * phi / (2.0 * Vs)
        FVV = u * phi * (3.0 - u * u) / (4.0 * Vs * Vs)
    if not all_pos:
        flat = 0.0 if kind == "ei" else np.broadcast_to(d > 0.0, V.shape).astype(float)
        F = np.where(pos, F, flat)
        Fd, FV, FVV = (np.where(pos, t, 0.0) for t in (Fd, FV, FVV))
    return F, Fd, FV, FVV


def _improvement(kind: str, p: _Parts, d: Array, dd: tuple[Array, Array, Array, Array] | None,
                 noise: bool, n_nodes: int) -> Result:
    """∫ F(d, c*² + e^{g}) N(g | μ*, σ*²) dg by Gauss–Hermite, and its θ-gradient.

    ``dd`` are the coefficients of ∂d/∂θ on (da, dc2, dmu, ds2) (d may depend on θ through s*);
    None means d = const − a*.
    """
    M = p.a.shape[0]
    if noise:
        rho, w, sigma, ev = _noise_nodes(p, n_nodes)
    else:
        rho, w, sigma, ev = np.zeros(1), np.ones(1), np.zeros(M), np.zeros((M, 1))
    V = p.c2[:, None] + ev
    F, Fd, FV, FVV = _given_g(kind, d[:, None], V)
    values = F @ w
    if p.grads is None:
        return values, None
    Ed = Fd @ w
    EV = FV @ w
    f_g = FV * ev
    cmu = f_g @ w
    cs2 = _s2_coef(p.s2, sigma, rho, w, f_g, FVV * ev * ev + f_g) if noise else np.zeros(M)
    if dd is None:
        ca, cc2 = -Ed, EV
    else:
        ca = Ed * dd[0]
        cc2 = EV + Ed * dd[1]
        cmu = cmu + Ed * dd[2]
        cs2 = cs2 + Ed * dd[3]
    return values, _chain(p, ca, cc2, cmu, cs2)


def _spread(p: _Parts, noise: bool) -> tuple[Array, tuple[Array, Array, Array]]:
    """s* (M,) and the coefficients of ∂s*/∂θ on (dc2, dmu, ds2).

    ``noise=True``: s*² = V_q = c*² + exp(μ* + σ*²/2) (eq. 4.10); else s*² = c*² (eq. 2.14).
    """
    if noise:
        nv = np.exp(p.mu + 0.5 * p.s2)
        var = p.c2 + nv
    else:
        nv = np.zeros_like(p.c2)
        var = p.c2
    s = np.sqrt(var)
    half_inv = np.where(s > 0.0, 0.5 / np.where(s > 0.0, s, 1.0), 0.0)
    return s, (half_inv, half_inv * nv, 0.5 * half_inv * nv)


def expected_improvement(m: Moments, mu_best: float, xi: float = 0.0, *, n_nodes: int = 45,
                         noise: bool = True) -> Result:
    """Expected improvement over ``mu_best`` (eq. 2.18; under the VHGP predictive eq. 4.20-4.21).

    EI(θ*) = ∫ v*(u*Φ(u*) + φ(u*)) N(g* | μ*, σ*²) dg*,  v*² = c*² + e^{g*},
    u* = (μ_best − a* + ξ)/v*, by ``n_nodes``-point Gauss–Hermite quadrature; with σ*² = 0 this is
    the closed form 2.18 with s*² = c*² + e^{μ*}. EI ≥ 0, and 0 where v* = 0. Maximise.

    Args:
        m: predictive moments at M points (gradient returned when ``m.da`` is set).
        mu_best: min_j E[Ĵ(θ_j)] over the data (Alg. 1/2), in the moments' units.
        xi: exploration bonus ξ in the moments' units (pass ξ·σ_f, Lizotte's scaling).
        n_nodes: Gauss–Hermite nodes (45 as in the thesis).
        noise: False for the latent-variance EI (s*² = c*², eq. 2.14), see the module docstring.

    Returns:
        values (M,), gradient (M, D) or None.
    """
    p = _parts(m)
    d = float(mu_best) - p.a + float(xi)
    return _improvement("ei", p, d, None, noise, n_nodes)


def probability_of_improvement(m: Moments, mu_best: float, xi: float = 0.0, *, n_nodes: int = 45,
                               noise: bool = True) -> Result:
    """Probability of improvement P(Ĵ* ≤ μ_best + ξ) (eq. 3.11; VHGP: Gauss–Hermite over g*).

    PI(θ*) = ∫ Φ((μ_best − a* + ξ)/v*) N(g* | μ*, σ*²) dg*,  v*² = c*² + e^{g*}; for σ*² = 0 the
    closed form Φ((μ_best − a* + ξ)/s*). Where v* = 0 it is the indicator a* < μ_best + ξ. Maximise.

    Args: as `expected_improvement`. Returns: values (M,) in [0, 1], gradient (M, D) or None.
    """
    p = _parts(m)
    d = float(mu_best) - p.a + float(xi)
    return _improvement("pi", p, d, None, noise, n_nodes)


def expected_risk_improvement(m: Moments, kappa: float, mu_best: float, s_best: float, xi: float = 0.0,
                              *, n_nodes: int = 45, noise: bool = True) -> Result:
    """Expected risk improvement (eq. 4.35-4.39) over the incumbent of E + κ s.

    ERI(θ*) = ∫ v*(u*Φ(u*) + φ(u*)) N(g* | μ*, σ*²) dg*,
    u* = (μ_best − a* + κ(s_best − s*) + ξ)/v*,  s* = √V_q[Ĵ*] (eq. 4.10), v*² = c*² + e^{g*}.
    s* is a deterministic function of θ (its gradient is included). ERI(κ = 0) equals
    `expected_improvement` bit for bit. Maximise.

    Args:
        kappa: risk factor κ (κ > 0 risk-averse, as in CB).
        mu_best, s_best: E and s of the data point minimising E + κ s (eq. 4.36-4.38; see `incumbent`).
        xi, n_nodes, noise: as `expected_improvement` (``noise=False`` also makes s*² = c*²).

    Returns:
        values (M,), gradient (M, D) or None.
    """
    p = _parts(m)
    kappa = float(kappa)
    s, ds = _spread(p, noise)
    d = float(mu_best) - p.a + float(xi) + kappa * (float(s_best) - s)
    dd = None
    if p.grads is not None:
        dd = (-np.ones_like(p.a), -kappa * ds[0], -kappa * ds[1], -kappa * ds[2])
    return _improvement("ei", p, d, dd, noise, n_nodes)


#: What the spread of a risk criterion prices: "total" is the thesis' V_q = c*² + E[e^{g*}] (eq.
#: 4.10), the latent-mean uncertainty included; "noise" is the spread of the cost's outcomes only,
#: E[e^{g*}] (with g*'s uncertainty σ*² kept), so a risk-seeking κ < 0 prices gambles the data show,
#: not the model's ignorance of the mean (c*² is largest far from the data, issue 13); "supported"
#: is the outcomes' spread with the log noise variance g* pinned at a one-sided bound against the
#: criterion's side, exp(μ* ∓ z σ*) with z = `SUPPORT_Z`: a risk-seeker (κ < 0, α < ½) counts only
#: the spread the data support — far from the data σ*² is large and the bound small, which is the
#: extrapolation penalty — and a risk-averse criterion guards against the spread that may be there.
SPREADS = ("total", "noise", "supported")

#: One-sided bound of g* used by ``spread="supported"``: z = 1, the 84 % / 16 % quantile of g*.
SUPPORT_Z = 1.0
#: σ* below which the ``supported`` bound treats σ* as this constant (its σ*²-gradient is then 0).
_SIGMA_FLOOR = 1e-5


def _check_spread(spread: str) -> None:
    if spread not in SPREADS:
        raise ValueError(f"spread must be one of {SPREADS}, got {spread!r}")


def _outcome_parts(p: _Parts, spread: str, averse: bool = True) -> _Parts:
    """The moments whose mixture a risk criterion uses: all of them ("total"), with the latent
    variance c*² set to 0 ("noise"), or with c*² = 0 and g* fixed at μ* ± z σ* ("supported": + for
    a risk-averse criterion, − for a risk-seeking one; σ*² = 0 then, see `SPREADS`)."""
    _check_spread(spread)
    if spread == "total":
        return p
    zero_c2 = np.zeros_like(p.c2)
    if spread == "noise":
        grads = None
        if p.grads is not None:
            grads = (p.grads[0], np.zeros_like(p.grads[1]), p.grads[2], p.grads[3])
        return _Parts(p.a, zero_c2, p.mu, p.s2, grads)
    zs = SUPPORT_Z if averse else -SUPPORT_Z
    sigma = np.sqrt(p.s2)
    floored = sigma < _SIGMA_FLOOR
    mu = p.mu + zs * np.where(floored, _SIGMA_FLOOR, sigma)
    grads = None
    if p.grads is not None:
        # d(zσ)/dσ*² = z/(2σ) where σ is not floored, 0 where it is.
        coef = np.where(floored, 0.0, zs * 0.5 / np.where(floored, 1.0, sigma))
        zeros = np.zeros_like(p.grads[1])
        grads = (p.grads[0], zeros, p.grads[2] + coef[:, None] * p.grads[3], zeros)
    return _Parts(p.a, zero_c2, mu, np.zeros_like(p.s2), grads)


def confidence_bound(m: Moments, kappa: float, *, spread: str = "total") -> Result:
    """Confidence bound CB(θ*, κ) = E_q[Ĵ*] + κ s* (eq. 4.31, 4.41). Minimise.

    κ > 0 is risk-averse (penalises spread), κ < 0 risk-seeking, κ = 0 the mean. ``spread``
    "total" (the thesis): s*² = V_q[Ĵ*] = c*² + exp(μ* + σ*²/2) (eq. 4.10); "noise": s*² =
    exp(μ* + σ*²/2), the expected noise variance alone; "supported": s*² = exp(μ* + sgn(κ) z σ*)
    (see `SPREADS`).

    Returns:
        values (M,), gradient (M, D) or None.
    """
    p = _parts(m)
    kappa = float(kappa)
    q = _outcome_parts(p, spread, averse=kappa >= 0.0)
    s, ds = _spread(q, True)
    if spread != "total":
        ds = (np.zeros_like(ds[0]), ds[1], ds[2])
    values = p.a + kappa * s
    if q.grads is None:
        return values, None
    one = np.ones_like(p.a)
    return values, _chain(q, one, kappa * ds[0], kappa * ds[1], kappa * ds[2])


def _mixture_quantile(a: Array, V: Array, w: Array, alpha: float) -> Array:
    """q (M,) with Σ_i w_i Φ((q − a)/√V_i) = α: safeguarded Newton inside the bracket of the
    component quantiles a + √V_i Φ⁻¹(α) (the mixture's α-quantile lies between their extremes)."""
    zq = float(ndtri(alpha))
    comp = a[:, None] + np.sqrt(V) * zq
    lo, hi = comp.min(axis=1), comp.max(axis=1)
    q = 0.5 * (lo + hi)
    sqV = np.sqrt(V)
    for _ in range(100):
        u = (q[:, None] - a[:, None]) / sqV
        F = ndtr(u) @ w - alpha
        dens = (_INV_SQRT_2PI * np.exp(-0.5 * u * u) / sqV) @ w
        lo = np.where(F < 0.0, q, lo)
        hi = np.where(F < 0.0, hi, q)
        with np.errstate(divide="ignore", invalid="ignore"):
            qn = q - F / dens
        bad = ~np.isfinite(qn) | (qn < lo) | (qn > hi)
        qn = np.where(bad, 0.5 * (lo + hi), qn)
        done = np.abs(qn - q) <= 1e-14 * (1.0 + np.abs(q)) + 1e-300
        q = qn
        if np.all(done) or np.all(hi - lo <= 1e-14 * (1.0 + np.abs(q))):
            break
    return q


def _check_alpha(alpha: float) -> float:
    alpha = float(alpha)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie strictly between 0 and 1, got {alpha}")
    return alpha


def value_at_risk(m: Moments, alpha: float = 0.9, *, spread: str = "total", n_nodes: int = 45) -> Result:
    """Value at risk VaR_α: the α-quantile of the predictive cost distribution. Minimise.

    q solves P(Ĵ* ≤ q) = Σ_i p_i Φ((q − a*)/√v_i) = α, v_i = c*² + exp(μ* + √2 σ* ρ_i) (the
    Gauss–Hermite mixture of eq. 4.8, 4.21; ``spread="noise"`` drops c*²; ``"supported"`` also
    pins g* at μ* + z σ* for α ≥ ½, μ* − z σ* below, see `SPREADS`).
    α > ½ prices the bad tail (risk-averse: α = 0.9 is the cost exceeded one time in ten), α < ½
    the good one (risk-seeking). Gradient by implicit differentiation of that equation:
    dq = da − (∂P/∂c*² dc*² + ∂P/∂μ* dμ* + ∂P/∂σ*² dσ*²)/q'(q), q' the mixture density.

    Returns:
        values (M,), gradient (M, D) or None.
    """
    alpha = _check_alpha(alpha)
    p = _outcome_parts(_parts(m), spread, averse=alpha >= 0.5)
    rho, w, sigma, ev = _noise_nodes(p, n_nodes)
    V = p.c2[:, None] + ev
    q = _mixture_quantile(p.a, V, w, alpha)
    if p.grads is None:
        return q, None
    _, Fd, FV, FVV = _given_g("pi", (q - p.a)[:, None], V)
    dens = Fd @ w
    f_g = FV * ev
    cc2 = FV @ w
    cmu = f_g @ w
    cs2 = _s2_coef(p.s2, sigma, rho, w, f_g, FVV * ev * ev + f_g)
    return q, _chain(p, np.ones_like(q), -cc2 / dens, -cmu / dens, -cs2 / dens)


def conditional_value_at_risk(m: Moments, alpha: float = 0.9, *, spread: str = "total",
                              n_nodes: int = 45) -> Result:
    """Conditional value at risk CVaR_α = E[Ĵ* | Ĵ* ≥ VaR_α]: the mean cost of the worst 1 − α
    of outcomes under the predictive (eq. 4.8). Minimise; risk-averse for every α (α → 0 gives the
    mean).

    By Rockafellar–Uryasev, CVaR_α = q + E[(Ĵ* − q)⁺]/(1 − α) at q = VaR_α; per mixture component
    E[(Ĵ − q)⁺] = √v (wΦ(w) + φ(w)), w = (a* − q)/√v (the EI functional of eq. 2.18 with the
    sign flipped), integrated over g* by Gauss–Hermite. Since q minimises that expression, the
    gradient holds q fixed (envelope theorem). ``spread`` as `value_at_risk`.

    Returns:
        values (M,), gradient (M, D) or None.
    """
    alpha = _check_alpha(alpha)
    p = _outcome_parts(_parts(m), spread, averse=True)
    q, _ = value_at_risk(Moments(p.a, p.c2, p.mu, p.s2), alpha, n_nodes=n_nodes)
    dd = None
    if p.grads is not None:
        one, zero = np.ones_like(p.a), np.zeros_like(p.a)
        dd = (one, zero, zero, zero)
    tail, grad = _improvement("ei", p, p.a - q, dd, True, n_nodes)
    values = q + tail / (1.0 - alpha)
    return values, None if grad is None else grad / (1.0 - alpha)


def exponential_utility(m: Moments, kappa: float, *, n_nodes: int = 45) -> Result:
    """Risk-sensitive objective γ(θ*, κ) = −2κ⁻¹ log E_q[exp(−κ Ĵ*/2)] (eq. 2.23, 4.32). Minimise.

    Given g*, Ĵ* is Gaussian, so E[e^{−κĴ/2} | g] = exp(−κa*/2 + κ²(c*² + e^{g})/8) and

        γ = a* − κ c*²/4 − (2/κ) log ∫ exp(κ² e^{g}/8) N(g | μ*, σ*²) dg,

    the last integral by ``n_nodes``-point Gauss–Hermite quadrature in log space (logsumexp, and
    log1p/expm1 for small exponents so that γ → a* smoothly as κ → 0); γ(θ, 0) = a* exactly.
    Thesis sign: κ < 0 risk-averse, κ > 0 risk-seeking.

    Defined only where σ*² = 0 (a homoscedastic GP), where it is exact; raises ValueError for
    σ*² > 0: there the integral diverges for every κ ≠ 0 (exp(κ²e^{g}/8) outgrows the Gaussian tail
    of g), so any quadrature returns whatever its outermost node says (−73.8 where Monte Carlo with
    10⁶ draws gives −0.10, issue 13). It is therefore not a registered criterion: use
    `exponential_utility_approx` (eq. 2.27), `confidence_bound`, `value_at_risk` or
    `conditional_value_at_risk`.

    Returns:
        values (M,), gradient (M, D) or None.
    """
    p = _parts(m)
    kappa = float(kappa)
    if kappa == 0.0:
        grad = None if p.grads is None else p.grads[0].copy()
        return p.a.copy(), grad
    if np.any(p.s2 > 0.0):
        raise ValueError(
            "the exponential utility γ is not defined under a heteroscedastic predictive (σ*² > 0): "
            "E[exp(κ²e^g/8)] diverges for every κ ≠ 0; use gamma_approx (eq. 2.27), cb, var or cvar")
    rho, w, sigma, ev = _noise_nodes(p, n_nodes)
    x = (kappa * kappa / 8.0) * ev
    with np.errstate(divide="ignore"):
        z = np.log(w)[None, :] + x
    zmax = np.max(z, axis=1, keepdims=True)
    e = np.exp(z - zmax)
    total = e.sum(axis=1)
    log_mgf = zmax[:, 0] + np.log(total)
    small = np.max(x, axis=1) < 0.5
    if np.any(small):
        # log E[e^x] = log1p(E[e^x − 1]) keeps the O(κ²) value to full relative precision.
        xs = np.where(small[:, None], x, 0.0)
        log_mgf = np.where(small, np.log1p(np.expm1(xs) @ w), log_mgf)
    values = p.a - 0.25 * kappa * p.c2 - (2.0 / kappa) * log_mgf
    if p.grads is None:
        return values, None
    tilted = e / total[:, None]  # weights p_i e^{x_i} / Σ_j p_j e^{x_j}
    cmu = np.sum(tilted * x, axis=1)
    cs2 = _s2_coef(p.s2, sigma, rho, tilted, x, x * x + x)
    return values, _chain(p, np.ones_like(p.a), np.full_like(p.a, -0.25 * kappa),
                          (-2.0 / kappa) * cmu, (-2.0 / kappa) * cs2)


def exponential_utility_approx(m: Moments, kappa: float) -> Result:
    """Second-order approximation γ(θ*, κ) ≈ E_q[Ĵ*] − κ V_q[Ĵ*]/4 (eq. 2.27, 4.33). Minimise.

    Thesis sign: κ < 0 risk-averse. Returns: values (M,), gradient (M, D) or None.
    """
    p = _parts(m)
    kappa = float(kappa)
    nv = np.exp(p.mu + 0.5 * p.s2)
    values = p.a - 0.25 * kappa * (p.c2 + nv)
    if p.grads is None:
        return values, None
    k = np.full_like(p.a, -0.25 * kappa)
    return values, _chain(p, np.ones_like(p.a), k, k * nv, 0.5 * k * nv)


def sharpe_ratio(m: Moments) -> Result:
    """Sharpe ratio of the cost, SR = E_q[Ĵ*]/√V_q[Ĵ*] (thesis 4.3.2). Minimise.

    The financial Sharpe ratio E[R]/s of a return R is maximised; a cost is a negative return, so
    E[Ĵ]/s is minimised. It is only a sensible risk criterion where E[Ĵ*] < 0 (costs below the
    reference, e.g. below the data mean of standardised costs): there it prefers small spread;
    where E[Ĵ*] > 0 minimising it prefers *large* spread. Shift the costs accordingly.

    Returns: values (M,), gradient (M, D) or None.
    """
    p = _parts(m)
    s, ds = _spread(p, True)
    values = p.a / s
    if p.grads is None:
        return values, None
    k = -p.a / (s * s)
    return values, _chain(p, 1.0 / s, k * ds[0], k * ds[1], k * ds[2])


def mean(m: Moments) -> Result:
    """Predictive mean E_q[Ĵ*] = a* (eq. 4.9): the risk-neutral greedy criterion. Minimise.

    Returns: values (M,), gradient (M, D) or None.
    """
    p = _parts(m)
    return p.a.copy(), None if p.grads is None else p.grads[0].copy()


def incumbent(m: Moments, kappa: float = 0.0) -> tuple[int, float, float]:
    """The best evaluated point for EI/ERI: i = argmin_j E[Ĵ_j] + κ s_j (eq. 4.36-4.38).

    Args:
        m: predictive moments at the N data points.
        kappa: risk factor; 0 gives μ_best = min_j E[Ĵ_j] of Alg. 1/2.

    Returns:
        (i, μ_best = E[Ĵ_i], s_best = s_i) with s = √V_q (eq. 4.10).
    """
    p = _parts(m)
    if p.a.size == 0:
        raise ValueError("incumbent needs at least one data point")
    s, _ = _spread(p, True)
    i = int(np.argmin(p.a + float(kappa) * s))
    return i, float(p.a[i]), float(s[i])


@dataclass(frozen=True)
class CriterionInfo:
    """A registered criterion.

    Attributes:
        name: registry key (used in configs and ``varisk reselect --criterion``).
        func: ``func(m, *args, **options) -> (values (M,), grad (M, D) | None)``.
        sense: "min" or "max" — which way the criterion is optimised.
        args: positional arguments after the moments, in order (e.g. ``("kappa",)``).
        options: keyword arguments with defaults.
        description: one line for help and error messages.
    """

    name: str
    func: Callable[..., Any]
    sense: Literal["min", "max"]
    args: tuple[str, ...]
    options: tuple[str, ...]
    description: str


CRITERIA: dict[str, CriterionInfo] = {
    c.name: c
    for c in (
        CriterionInfo("ei", expected_improvement, "max", ("mu_best",), ("xi", "n_nodes", "noise"),
                      "expected improvement over the best mean, eq. 2.18/4.20"),
        CriterionInfo("pi", probability_of_improvement, "max", ("mu_best",), ("xi", "n_nodes", "noise"),
                      "probability of improvement over the best mean, eq. 3.11"),
        CriterionInfo("cb", confidence_bound, "min", ("kappa",), ("spread",),
                      "confidence bound E + κ·s (κ > 0 risk-averse), eq. 4.41"),
        CriterionInfo("var", value_at_risk, "min", (), ("alpha", "spread", "n_nodes"),
                      "value at risk: the α-quantile of the predictive cost (α > 0.5 risk-averse)"),
        CriterionInfo("cvar", conditional_value_at_risk, "min", (), ("alpha", "spread", "n_nodes"),
                      "conditional value at risk: mean cost of the worst 1 − α of outcomes"),
        CriterionInfo("eri", expected_risk_improvement, "max", ("kappa", "mu_best", "s_best"),
                      ("xi", "n_nodes", "noise"),
                      "expected risk improvement over the best E + κ·s, eq. 4.39"),
        CriterionInfo("gamma_approx", exponential_utility_approx, "min", ("kappa",), (),
                      "approximate exponential utility E − κ·V/4 (κ < 0 risk-averse), eq. 2.27"),
        CriterionInfo("sharpe", sharpe_ratio, "min", (), (),
                      "Sharpe ratio of the cost E/s, thesis 4.3.2"),
        CriterionInfo("mean", mean, "min", (), (), "predictive mean E, eq. 4.9"),
    )
}
