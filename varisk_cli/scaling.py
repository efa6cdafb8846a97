"""Scaling between physical policy units and the unit box, and standardisation of costs.

Every model sees θ in the unit box u ∈ [0, 1]^D and standardised costs; this module is the one
place where either transformation is written down, so gradients and constraints stay consistent.

    u = (θ - lower) / (upper - lower),      θ = lower + u ∘ scale,      dθ/du = diag(scale).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

Array = np.ndarray
ConstraintFn = Callable[[Array], tuple[Array, Array]]


class UnitBox:
    """Affine map between the box [lower, upper] ⊂ R^D and [0, 1]^D.

    Args:
        lower: lower bounds, shape (D,), finite.
        upper: upper bounds, shape (D,), finite, upper > lower elementwise.
    """

    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None:
        lower = np.atleast_1d(np.asarray(lower, dtype=float))
        upper = np.atleast_1d(np.asarray(upper, dtype=float))
        if lower.ndim != 1 or lower.shape != upper.shape:
            raise ValueError(
                f"lower and upper must be 1-D arrays of one shape, got {lower.shape} and {upper.shape}"
            )
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ValueError("bounds must be finite; give every parameter a finite [lower, upper] range")
        if np.any(upper <= lower):
            bad = np.flatnonzero(upper <= lower).tolist()
            raise ValueError(f"upper must exceed lower in every dimension; dimensions {bad} do not")
        self.lower = lower
        self.upper = upper

    @property
    def dim(self) -> int:
        """D, the number of policy parameters."""
        return int(self.lower.shape[0])

    @property
    def scale(self) -> Array:
        """upper - lower, shape (D,): the (diagonal) Jacobian dθ/du."""
        return self.upper - self.lower

    def to_unit(self, theta: Array) -> Array:
        """u = (θ - lower) / scale; θ of shape (..., D) -> u of shape (..., D)."""
        return (np.asarray(theta, dtype=float) - self.lower) / self.scale

    def from_unit(self, u: Array) -> Array:
        """θ = lower + u ∘ scale; u of shape (..., D) -> θ of shape (..., D)."""
        return self.lower + np.asarray(u, dtype=float) * self.scale

    def constraints_in_unit(self, fn: ConstraintFn) -> ConstraintFn:
        """Wrap a physical-units constraint c(θ) ≤ 0 into unit space by the chain rule.

        Args:
            fn: θ (D,) -> (c (m,), dc/dθ (m, D)).

        Returns:
            u (D,) -> (c (m,), dc/du (m, D)) with dc/du = dc/dθ · diag(scale).
        """
        scale = self.scale

        def wrapped(u: Array) -> tuple[Array, Array]:
            c, dc = fn(self.from_unit(u))
            return np.asarray(c, dtype=float), np.asarray(dc, dtype=float) * scale

        return wrapped


class Standardizer:
    """z = (y - mean_) / sd_, fitted on the costs y of shape (N,).

    ``sd_`` is 1.0 when y has a single element or is constant (to within 1e-12 of its magnitude), so a
    degenerate data set is shifted but never divided by zero.
    """

    mean_: float
    sd_: float

    def fit(self, y: Array) -> Standardizer:
        """Fit mean and sd (ddof = 0) on y of shape (N,), N ≥ 1. Returns self."""
        y = np.asarray(y, dtype=float).ravel()
        if y.size == 0:
            raise ValueError("cannot standardise an empty array")
        self.mean_ = float(np.mean(y))
        sd = float(np.std(y))
        scale = max(abs(self.mean_), float(np.max(np.abs(y))))
        self.sd_ = sd if y.size > 1 and sd > 1e-12 * scale else 1.0
        return self

    def transform(self, y: Array) -> Array:
        """(y - mean_) / sd_, any shape."""
        return (np.asarray(y, dtype=float) - self.mean_) / self.sd_

    def inverse(self, z: Array) -> Array:
        """z · sd_ + mean_, any shape."""
        return np.asarray(z, dtype=float) * self.sd_ + self.mean_
