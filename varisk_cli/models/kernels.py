"""Anisotropic squared-exponential kernel (eq. 2.11) and its analytic gradients.

    k(θ, θ') = σ² exp(-½ Σ_d (θ_d - θ'_d)² / ℓ_d²)                                  (2.11)

Hyperparameters are handled in log space, (log σ, log ℓ_1..D), as the models optimise them:

    ∂K/∂log σ   = 2 K,
    ∂K/∂log ℓ_d = K ∘ (θ_id - θ_jd)² / ℓ_d²,
    ∂k(θ*, θ_i)/∂θ* = k(θ*, θ_i) (θ_i - θ*) / ℓ²     (eqs. 4.29-4.30, M = diag(ℓ^{-2})).

Model gradients only ever need these contracted with a weight matrix, so the fast functions return
contractions (`se_trace_grad`, `se_input_grad`); `se_hyper_jacobian` and `se_input_jacobian` build
the full tensors and serve as their slow references in tests.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

Array = np.ndarray


def se_scaled_sqdist(X1: Array, X2: Array | None, log_ls: Array) -> Array:
    """Σ_d (x1_d - x2_d)² / ℓ_d², X1 (N, D), X2 (M, D) or None (= X1) -> (N, M).

    scipy's cdist sums the squared differences directly: exactly symmetric with an exactly zero
    diagonal (and zeros for duplicated θ) when X2 is None, which keeps K(X, X) well defined for the
    Cholesky, and several times faster than a rank-D matrix product here.
    """
    ls = np.exp(np.asarray(log_ls, dtype=float))
    A = X1 / ls
    return cdist(A, A if X2 is None else X2 / ls, "sqeuclidean")


def se(X1: Array, X2: Array | None, log_sf: float, log_ls: Array) -> Array:
    """k(X1, X2) (eq. 2.11), X1 (N, D), X2 (M, D) or None (= X1) -> (N, M)."""
    K = se_scaled_sqdist(X1, X2, log_ls)
    K *= -0.5
    K += 2.0 * log_sf
    return np.exp(K, out=K)


def se_trace_grad(X: Array, K: Array, G: Array, log_ls: Array) -> tuple[float, Array]:
    """Gradient of tr(G K(X, X)) w.r.t. (log σ, log ℓ) for symmetric G.

    Args:
        X: inputs, shape (N, D).
        K: k(X, X), shape (N, N).
        G: symmetric weight matrix, shape (N, N) (e.g. ½(ααᵀ - K⁻¹) for eq. 2.16).
        log_ls: log length-scales, shape (D,).

    Returns:
        (Σ G ∘ 2K, [Σ_ij G_ij K_ij (x_id - x_jd)² / ℓ_d²]_d of shape (D,)); the second uses
        Σ_ij M_ij (x_id - x_jd)² = 2 Σ_i x_id² (M1)_i - 2 x_dᵀ M x_d with M = G ∘ K, so it costs O(N²D).
    """
    M = G * K
    ls2 = np.exp(2.0 * np.asarray(log_ls, dtype=float))
    row = M.sum(axis=1)
    MX = M @ X
    d_ls = (2.0 * (X * X).T @ row - 2.0 * np.einsum("id,id->d", X, MX)) / ls2
    return 2.0 * float(np.sum(M)), d_ls


def se_input_grad(Xs: Array, X: Array, Ks: Array, W: Array, log_ls: Array) -> Array:
    """Σ_i W_mi ∂k(x*_m, x_i)/∂x*_m = Σ_i W_mi K_mi (x_i - x*_m) / ℓ² (eqs. 4.29-4.30).

    Args:
        Xs: query points x*, shape (M, D).
        X: data inputs, shape (N, D).
        Ks: k(Xs, X), shape (M, N).
        W: weights, shape (N,) (same for every query) or (M, N).
        log_ls: log length-scales, shape (D,).

    Returns:
        shape (M, D).
    """
    WK = Ks * W
    ls2 = np.exp(2.0 * np.asarray(log_ls, dtype=float))
    return (WK @ X - WK.sum(axis=1)[:, None] * Xs) / ls2


def se_hyper_jacobian(X: Array, log_sf: float, log_ls: Array) -> Array:
    """Full ∂K/∂(log σ, log ℓ_1..D), shape (1 + D, N, N) (slow reference for `se_trace_grad`)."""
    K = se(X, None, log_sf, log_ls)
    ls = np.exp(np.asarray(log_ls, dtype=float))
    diffs = (X[:, None, :] - X[None, :, :]) / ls
    return np.concatenate([2.0 * K[None], K[None] * np.moveaxis(diffs**2, -1, 0)], axis=0)


def se_input_jacobian(Xs: Array, X: Array, log_sf: float, log_ls: Array) -> Array:
    """Full ∂k(x*_m, x_i)/∂x*_m, shape (M, N, D) (slow reference for `se_input_grad`)."""
    Ks = se(Xs, X, log_sf, log_ls)
    ls2 = np.exp(2.0 * np.asarray(log_ls, dtype=float))
    return Ks[:, :, None] * (X[None, :, :] - Xs[:, None, :]) / ls2
