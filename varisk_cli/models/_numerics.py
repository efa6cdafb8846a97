"""Numerical helpers the GP and the VHGP share: jittered Cholesky, inverse from a factor, a bounded
local solve with nlopt, and input validation."""

from __future__ import annotations

from collections.abc import Callable

import nlopt
import numpy as np
from scipy.linalg import lapack

from varisk_cli.errors import ModelError

Array = np.ndarray

#: Jitter ladder, relative to the mean diagonal: tried in order only when a plain Cholesky fails.
JITTERS = (0.0, 1e-10, 1e-8, 1e-6, 1e-4)


def _potrf(A: Array) -> Array | None:
    """Lower Cholesky factor of A with the upper triangle zeroed, or None if A is not positive definite."""
    L, info = lapack.dpotrf(A, lower=1, clean=1, overwrite_a=0)
    return L if info == 0 and np.all(np.isfinite(np.diag(L))) else None


def cholesky_jitter(A: Array, jitter: float | None = None) -> tuple[Array, float]:
    """Lower Cholesky factor of A (N, N) and the absolute jitter added to its diagonal.

    With ``jitter`` given, exactly that jitter is used (rebuilding a stored model); otherwise the
    ladder `JITTERS` (relative to mean(diag A)) is climbed until the factorisation succeeds.
    """
    ladder = (jitter,) if jitter is not None else tuple(r * float(np.mean(np.diag(A))) for r in JITTERS)
    for j in ladder:
        L = _potrf(A if j == 0.0 else A + j * np.eye(A.shape[0]))
        if L is not None:
            return L, j
    raise np.linalg.LinAlgError("matrix is not positive definite even with the largest jitter")


def cho_inverse(L: Array) -> Array:
    """A⁻¹ from the lower Cholesky factor L of A (upper triangle zero, as `cholesky_jitter` returns
    it), shape (N, N); LAPACK potri, about 2N³/3 flops."""
    inv, info = lapack.dpotri(L, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dpotri failed with info={info}")
    # potri fills the lower triangle and leaves L's zero upper triangle, so inv + invᵀ double-counts
    # only the diagonal.
    full = inv + inv.T
    full[np.diag_indices_from(full)] *= 0.5
    return full


def minimize_bounded(
    fun: Callable[[Array], tuple[float, Array]],
    x0: Array,
    lower: Array,
    upper: Array,
    *,
    algorithm: str,
    max_evals: int,
    ftol_rel: float,
) -> tuple[Array, float, int]:
    """Local minimisation of fun(x) -> (f, df/dx) within [lower, upper] with nlopt.

    Args:
        fun: objective and gradient, x (n,) -> (float, (n,)).
        x0: start, shape (n,), clipped into the box.
        algorithm: "mma", "slsqp" or "lbfgs".
        max_evals: evaluation cap; ftol_rel: relative objective tolerance.

    Returns:
        (best x seen (n,), its f, evaluations used). nlopt round-off stops, nlopt's generic
        failures and a failing evaluation (a matrix that is not positive definite far from the
        optimum) all end the solve keeping the best point seen.
    """
    codes = {"mma": nlopt.LD_MMA, "slsqp": nlopt.LD_SLSQP, "lbfgs": nlopt.LD_LBFGS}
    if algorithm not in codes:
        raise ValueError(f"unknown local algorithm {algorithm!r}; choose one of {sorted(codes)}")
    n = x0.size
    best_x, best_f, n_evals = np.clip(x0, lower, upper), np.inf, 0

    def objective(x: Array, grad: Array) -> float:
        nonlocal best_x, best_f, n_evals
        n_evals += 1
        try:
            f, g = fun(x)
        except np.linalg.LinAlgError:
            raise nlopt.ForcedStop from None
        if not (np.isfinite(f) and np.all(np.isfinite(g))):
            raise nlopt.ForcedStop
        if f < best_f:
            best_x, best_f = x.copy(), float(f)
        if grad.size:
            grad[:] = g
        return float(f)

    opt = nlopt.opt(codes[algorithm], n)
    opt.set_lower_bounds(lower)
    opt.set_upper_bounds(upper)
    opt.set_min_objective(objective)
    opt.set_maxeval(int(max_evals))
    opt.set_ftol_rel(ftol_rel)
    if algorithm == "lbfgs":
        opt.set_vector_storage(min(n, 20))
    try:
        opt.optimize(np.clip(x0, lower, upper))
    except (nlopt.RoundoffLimited, nlopt.ForcedStop, nlopt.runtime_error, RuntimeError):
        pass
    return best_x, best_f, n_evals


def validate_xy(X: Array, y: Array) -> tuple[Array, Array]:
    """Check X (N, D) and y (N,): same N ≥ 1, all finite. Raises ModelError naming the fix."""
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float).ravel()
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2:
        raise ModelError(f"X must have shape (N, D), got {X.shape}")
    if X.shape[0] != y.shape[0]:
        raise ModelError(f"X has {X.shape[0]} rows but y has {y.shape[0]} values; give one cost per θ")
    if y.shape[0] < 1:
        raise ModelError("cannot fit a model to no data; evaluate at least one policy first")
    if not np.all(np.isfinite(X)):
        raise ModelError("X contains NaN or inf; every θ must be finite (unit-scaled, in [0, 1]^D)")
    if not np.all(np.isfinite(y)):
        bad = np.flatnonzero(~np.isfinite(y)).tolist()
        raise ModelError(
            f"y contains NaN or inf at rows {bad}; drop failed rollouts or give them a finite penalty cost"
        )
    return X, y


def as_query(X: Array, dim: int) -> Array:
    """Query points as (M, D); a single point (D,) becomes (1, D)."""
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        X = X[None, :] if dim > 1 or X.size == 1 else X[:, None]
    if X.ndim != 2 or X.shape[1] != dim:
        raise ModelError(f"query points must have shape (M, {dim}), got {np.shape(X)}")
    return X


def make_rng(random_state: int | np.random.Generator | None) -> np.random.Generator:
    """A Generator from a seed, a Generator (used as is) or None (fresh entropy)."""
    if isinstance(random_state, np.random.Generator):
        return random_state
    return np.random.default_rng(random_state)
