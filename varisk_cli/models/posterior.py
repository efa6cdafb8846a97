r"""Joint posterior samples of the latent cost f and log noise variance g at M points (issue 28).

For variable-risk Thompson sampling (`varisk_cli.algorithms.exploration`) a proposal needs one
*function* drawn from the model's posterior on a candidate set, not M independent marginals.
Under the VHGP's variational posterior (section 4.2.1) f and g are independent Gaussians: with
standardised costs, A = K_f + R and P = (K_g + Λ⁻¹)⁻¹,

    f(X*) ~ N(a*, C_f),   C_f = K_f(X*, X*) − K_f(X*, X) A⁻¹ K_f(X, X*)             (eq. 4.9 jointly),
    g(X*) ~ N(μ*, Σ_g),   Σ_g = K_g(X*, X*) − K_g(X*, X) P K_g(X, X*)              (σ*² of 4.10 jointly),

whose diagonals are the marginal c*² and σ*² of `VHGP.moments`. A homoscedastic GP has C_f from
eqs. 2.13-2.14 with A = K + σ_n² I and g ≡ log σ_n² (Σ_g = 0). Everything is returned in cost
units (f in cost, g a log variance of cost, as `Moments.mu`).

Pure numpy/scipy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.linalg import solve_triangular

from varisk_cli.models.kernels import se

Array = np.ndarray

#: Jitter added to a posterior covariance, relative to its mean diagonal, before its Cholesky.
JITTER = 1e-8


def _chol(C: Array) -> Array:
    """Lower Cholesky factor of a PSD covariance (M, M), jittered; eigen-clipped if that fails."""
    C = 0.5 * (C + C.T)
    scale = max(float(np.mean(np.diag(C))), 1e-300)
    try:
        return np.linalg.cholesky(C + JITTER * scale * np.eye(len(C)))
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(C)
        return V * np.sqrt(np.maximum(w, 0.0))[None, :]


def joint_covariances(model: Any, X: Array) -> tuple[Array, Array, Array, Array]:
    """Posterior means and covariances of f and g at X (M, D), cost units (module docstring).

    Returns:
        (a (M,), C_f (M, M), mu (M,), Sigma_g (M, M)).
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    m = model.moments(X)
    sd = float(model.std_.sd_)
    if hasattr(model, "LA_"):  # VHGP
        L, log_sf, log_ls = model.LA_, float(model.log_sf_), model.log_ls_f_
    else:  # GP
        L, log_sf, log_ls = model.L_, float(model.log_sf_), model.log_ls_
    V = solve_triangular(L, se(model.X_, X, log_sf, log_ls), lower=True, check_finite=False)
    Cf = (se(X, None, log_sf, log_ls) - V.T @ V) * sd**2
    M = X.shape[0]
    if hasattr(model, "LB_"):
        Kgs = se(X, model.X_, float(model.log_sg_), model.log_ls_g_)
        U = solve_triangular(model.LB_, model.sqrt_lam_[:, None] * Kgs.T, lower=True, check_finite=False)
        Sg = se(X, None, float(model.log_sg_), model.log_ls_g_) - U.T @ U
    else:
        Sg = np.zeros((M, M))
    return np.asarray(m.a, dtype=float), Cf, np.asarray(m.mu, dtype=float), Sg


def joint_sample(model: Any, X: Array, rng: np.random.Generator, size: int = 1) -> tuple[Array, Array]:
    """``size`` joint draws of (f, g) at X (M, D) from a fitted GP/VHGP's posterior.

    Returns:
        f (size, M) in cost units and g (size, M), log noise variances in cost units
        (e^{g/2} is the noise sd). The draws use 2·M·size standard normals of ``rng``, f's first.
    """
    a, Cf, mu, Sg = joint_covariances(model, X)
    M = a.shape[0]
    zf = rng.standard_normal((size, M))
    zg = rng.standard_normal((size, M))
    f = a[None, :] + zf @ _chol(Cf).T
    g = mu[None, :] if not np.any(Sg) else mu[None, :] + zg @ _chol(Sg).T
    return f, np.broadcast_to(g, (size, M)).copy()


def noise_sd(g: Array) -> Array:
    """e^{g/2}: the noise sd of a log noise variance g (any shape)."""
    return np.exp(0.5 * np.minimum(np.asarray(g, dtype=float), 2.0 * math.log(1e150)))
