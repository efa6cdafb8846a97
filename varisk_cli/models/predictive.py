"""The predictive cost distribution as a distribution: density, CDF and quantiles (eq. 4.8).

Given g*, the cost is Gaussian, so the VHGP predictive is the Gaussian scale mixture

    q(Ĵ*) = ∫ N(Ĵ* | a*, c*² + e^{g}) N(g | μ*, σ*²) dg ≈ Σ_i p_i N(Ĵ* | a*, v_i),
    v_i = c*² + exp(μ* + √2 σ* ρ_i),                                              (4.8, 4.21)

with the Gauss–Hermite nodes ρ_i and probability weights p_i of `varisk_cli.criteria` (45 nodes as
in the thesis). A homoscedastic GP is the one-node case σ*² = 0. These functions serve held-out
checks of a model (log density, coverage) and the quantile criteria (VaR, CVaR). numpy/scipy only.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial.hermite import hermgauss
from scipy.special import logsumexp, ndtr

from varisk_cli.models.base import Moments

Array = np.ndarray


def mixture(m: Moments, n_nodes: int = 45) -> tuple[Array, Array, Array]:
    """(a (M,), mixture weights p (n,), component variances v (M, n)) of eq. 4.8 by Gauss–Hermite."""
    a = np.atleast_1d(np.asarray(m.a, dtype=float))
    c2 = np.maximum(np.atleast_1d(np.asarray(m.c2, dtype=float)), 0.0)
    mu = np.atleast_1d(np.asarray(m.mu, dtype=float))
    s2 = np.maximum(np.atleast_1d(np.asarray(m.s2, dtype=float)), 0.0)
    if np.all(s2 == 0.0):
        rho, p = np.zeros(1), np.ones(1)
    else:
        rho, w = hermgauss(n_nodes)
        p = w / w.sum()
    g = mu[:, None] + math.sqrt(2.0) * np.sqrt(s2)[:, None] * rho[None, :]
    return a, p, c2[:, None] + np.exp(g)


def log_density(m: Moments, y: Array, n_nodes: int = 45) -> Array:
    """log q(y_j) of the predictive at each of M points for the observed costs y (M,)."""
    a, p, v = mixture(m, n_nodes)
    y = np.asarray(y, dtype=float).reshape(a.shape)
    v = np.maximum(v, 1e-300)
    comp = -0.5 * (np.log(2.0 * math.pi * v) + (y - a)[:, None] ** 2 / v)
    return np.asarray(logsumexp(comp + np.log(p)[None, :], axis=1))


def cdf(m: Moments, y: Array, n_nodes: int = 45) -> Array:
    """P(Ĵ* ≤ y_j) under the predictive at each of M points, y (M,)."""
    a, p, v = mixture(m, n_nodes)
    y = np.asarray(y, dtype=float).reshape(a.shape)
    return np.asarray(ndtr((y - a)[:, None] / np.sqrt(np.maximum(v, 1e-300))) @ p)
