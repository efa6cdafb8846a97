"""Numerical helpers the GP and the VHGP share: jittered Cholesky, inverse from a factor, a bounded
local solve, and input validation.

The local solve is scipy's L-BFGS-B rather than nlopt: `varisk_cli.optim` is the project's only
nlopt user and sits above the models in the import layering, and the VHGP has N + 2D + 3 variables,
where a limited-memory quasi-Newton method is the right tool (nlopt's SLSQP keeps a dense n×n
quasi-Newton matrix and solves a dense QP per step; MMA's first steps, scaled by the box widths,
overflowed the bound on the benchmark data).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import numpy as np
from scipy.linalg import lapack
from scipy.optimize import Bounds, minimize

from varisk_cli.errors import ModelError

Array = np.ndarray

#: glibc malloc settings `keep_freed_memory` applies: arrays up to 32 MiB (N = 2000 doubles squared)
#: come from the heap, and up to 128 MiB of freed heap is kept for the next allocation.
MMAP_THRESHOLD = 32 * 1024 * 1024
TRIM_THRESHOLD = 128 * 1024 * 1024


def keep_freed_memory() -> bool:
    """Make glibc keep freed memory for reuse instead of returning it to the kernel (mallopt).

    A bound evaluation makes about fifteen N×N temporaries (2 MB each at N = 500). With glibc's
    defaults they were mapped afresh and page-faulted in on every evaluation: 4851 minor faults
    and 6.4 ms of system time per 20 ms evaluation at N = 500 (0.9 of 2.5 ms at N = 200), a third
    of a large-data fit. With these thresholds the pages stay in the process and are reused (no
    faults after the first evaluation). Applied once when the models load; left alone where the user
    set glibc's own ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_``, and a no-op off glibc.

    Returns:
        whether both settings took effect.
    """
    if not sys.platform.startswith("linux") or any(
            v in os.environ for v in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
        ok_mmap = libc.mallopt(m_mmap_threshold, MMAP_THRESHOLD) == 1
        ok_trim = libc.mallopt(m_trim_threshold, TRIM_THRESHOLD) == 1
    except (OSError, AttributeError):
        return False
    return ok_mmap and ok_trim


MALLOC_KEPT = keep_freed_memory()

#: Jitter ladder, relative to the mean diagonal: tried in order only when a plain Cholesky fails.
JITTERS = (0.0, 1e-10, 1e-8, 1e-6, 1e-4)


def _potrf(A: Array) -> Array | None:
    """Lower Cholesky factor of A with the upper triangle zeroed, or None if A is not positive definite."""
    L, info = lapack.dpotrf(A, lower=1, clean=1, overwrite_a=0)
    return L if info == 0 and bool(np.isfinite(L.diagonal()).all()) else None


def cholesky_jitter(A: Array, jitter: float | None = None) -> tuple[Array, float]:
    """Lower Cholesky factor of A (N, N) and the absolute jitter added to its diagonal.

    With ``jitter`` given, exactly that jitter is used (rebuilding a stored model); otherwise the
    ladder `JITTERS` (relative to mean(diag A)) is climbed until the factorisation succeeds.
    """
    if jitter is not None:
        ladder: tuple[float, ...] = (jitter,)
    else:
        L = _potrf(A)  # the ladder's first rung (JITTERS[0] = 0): most calls end here
        if L is not None:
            return L, 0.0
        scale = float(np.mean(np.diag(A)))
        ladder = tuple(r * scale for r in JITTERS[1:])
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
    full.flat[:: full.shape[0] + 1] *= 0.5
    return full


def tri_inverse(L: Array) -> Array:
    """L⁻¹ of a lower-triangular L (N, N), lower triangular; LAPACK trtri, about N³/3 flops."""
    inv, info = lapack.dtrtri(L, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dtrtri failed with info={info}")
    return np.asarray(inv)


#: Local solvers of the hyperparameter fits: scipy's L-BFGS-B, nlopt's MMA and SLSQP.
OPTIMIZERS = ("lbfgsb", "mma", "slsqp")
#: L-BFGS-B memory (scipy default 10).
MAXCOR = 10


class _Stop(Exception):
    """Raised inside the objective to end a local solve (failed factorisation, non-finite value)."""


def minimize_bounded(
    fun: Callable[[Array], tuple[float, Array]],
    x0: Array,
    lower: Array,
    upper: Array,
    *,
    max_evals: int,
    ftol_rel: float,
    method: str = "lbfgsb",
    maxcor: int = MAXCOR,
) -> tuple[Array, float, int]:
    """Local minimisation of fun(x) -> (f, df/dx) within [lower, upper].

    ``method`` "lbfgsb" (default) is scipy's bounded L-BFGS-B; "mma" and "slsqp" are nlopt's
    (through `varisk_cli.optim.minimize_box`, the one module that imports nlopt). L-BFGS-B is the
    default because on the VHGP bound (N + 2D + 3 variables) MMA overflowed on its first steps and
    SLSQP took ~7× longer at N = 100, and a 10-restart GP fit at N = 1000 took 163 s with MMA
    against 30 s.

    Args:
        fun: objective and gradient, x (n,) -> (float, (n,)).
        x0: start, shape (n,), clipped into the box.
        lower, upper: box, shape (n,) each.
        max_evals: evaluation cap; ftol_rel: stop when (f_k - f_k+1) / max(|f_k|, |f_k+1|, 1) ≤ ftol_rel.

    Returns:
        (best x seen (n,), its f, evaluations used). A failing evaluation (a matrix that is not
        positive definite far from the optimum, a non-finite value) ends the solve keeping the best
        point seen, as does any abnormal stop of the line search.
    """
    if method in ("mma", "slsqp"):
        from varisk_cli.optim import minimize_box

        return minimize_box(fun, x0, lower, upper, method=method, max_evals=max_evals, ftol_rel=ftol_rel)
    if method != "lbfgsb":
        raise ValueError(f"optimizer must be 'lbfgsb', 'mma' or 'slsqp', got {method!r}")
    best_x, best_f, n_evals = np.clip(x0, lower, upper), np.inf, 0

    def objective(x: Array) -> tuple[float, Array]:
        nonlocal best_x, best_f, n_evals
        n_evals += 1
        try:
            f, g = fun(x)
        except np.linalg.LinAlgError:
            raise _Stop from None
        if not (np.isfinite(f) and np.all(np.isfinite(g))):
            raise _Stop
        if f < best_f:
            best_x, best_f = x.copy(), float(f)
        return float(f), np.asarray(g, dtype=float)

    try:
        minimize(
            objective,
            best_x,
            jac=True,
            method="L-BFGS-B",
            bounds=Bounds(lower, upper),
            options={"maxfun": int(max_evals), "maxiter": int(max_evals), "ftol": ftol_rel, "gtol": 1e-8,
                     "maxcor": int(maxcor)},
        )
    except _Stop:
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


class ModelWarning(UserWarning):
    """A fit that succeeded but cannot be trusted as usual (e.g. constant costs); the text says why."""


def degenerate_costs(y: Array) -> str | None:
    """Why costs y (N,) carry no information about their spread, or None when they do: a single
    point, or all values equal to within 1e-12 of their magnitude (as `Standardizer` decides)."""
    y = np.asarray(y, dtype=float).ravel()
    if y.size == 1:
        return "it was given a single cost"
    scale = float(np.max(np.abs(y)))
    if float(np.max(y) - np.min(y)) <= 1e-12 * max(scale, 1e-300):
        return f"all {y.size} costs are equal ({float(y[0]):.6g})"
    return None


def data_seed(X: Array, y: Array) -> int:
    """A seed derived from the data (CRC-32 of their bytes): fits with ``random_state=None`` are
    then reproducible, the same data always giving the same fit."""
    import zlib

    return zlib.crc32(np.ascontiguousarray(y, dtype=float).tobytes(),
                      zlib.crc32(np.ascontiguousarray(X, dtype=float).tobytes()))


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
