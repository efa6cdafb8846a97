"""The policy-parameterization contract.

A policy parameterization owns the *parameter space* of a learning problem: names, box bounds in
physical units, and optional smooth nonlinear inequality constraints ``c(θ) <= 0`` (thesis 3.6-3.9,
ordering constraints such as λ_left >= λ_right in 4.4.3). Tasks turn θ into controls through the
methods a concrete parameterization adds (e.g. ``BangBang.torque(theta, t)``).

Pure numpy: no mujoco, h5py, typer, rich or pydantic here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import InfeasibleTheta

Array = np.ndarray


class Policy:
    """Base class of all parameterizations.

    Args:
        bounds: ordered mapping ``name -> (lower, upper)`` in physical units, lower < upper.
        settings: kind-specific settings (documented by each subclass).

    Attributes:
        names: parameter names, length D.
        lower, upper: arrays of shape (D,).
    """

    kind: ClassVar[str] = ""
    #: Parameter names a parameterization requires (empty: any names, any D).
    required_names: ClassVar[tuple[str, ...]] = ()
    #: Default bounds when neither the config nor the task gives any.
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = {}
    #: Kind-specific settings: ``key -> (default, description)`` (validated by the config layer).
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {}
    #: Physical unit of each parameter (for axis labels); a name not listed has none.
    units: ClassVar[dict[str, str]] = {}

    def __init__(self, bounds: Mapping[str, Sequence[float]], **settings: Any) -> None:
        self.names: tuple[str, ...] = tuple(bounds)
        self.lower = np.array([float(bounds[n][0]) for n in self.names])
        self.upper = np.array([float(bounds[n][1]) for n in self.names])
        self.settings = dict(settings)

    @property
    def dim(self) -> int:
        return len(self.names)

    def label(self, name: str) -> str:
        """``name (unit)`` for an axis, or the bare name when the parameter has no unit."""
        unit = self.units.get(name)
        return f"{name} ({unit})" if unit else name

    @property
    def n_constraints(self) -> int:
        """Number m of nonlinear inequality constraints."""
        return 0

    def constraints(self, theta: Array) -> tuple[Array, Array]:
        """Nonlinear constraints ``c(θ) <= 0`` and their Jacobian.

        Args:
            theta: shape (D,), physical units.

        Returns:
            c: shape (m,); dc: shape (m, D), ``dc[i, j] = ∂c_i/∂θ_j``.
        """
        return np.zeros(0), np.zeros((0, self.dim))

    def violation(self, theta: Array, tol: float = 1e-9) -> str:
        """Empty string when θ is feasible, else a sentence naming the violated bound or constraint."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.dim,):
            return f"θ has shape {theta.shape}, expected ({self.dim},) for parameters {list(self.names)}"
        if not np.all(np.isfinite(theta)):
            return "θ contains NaN or inf"
        span = self.upper - self.lower
        for i, n in enumerate(self.names):
            if theta[i] < self.lower[i] - tol * span[i] or theta[i] > self.upper[i] + tol * span[i]:
                return f"{n}={theta[i]:.6g} is outside its bounds [{self.lower[i]:.6g}, {self.upper[i]:.6g}]"
        c, _ = self.constraints(theta)
        for i, ci in enumerate(c):
            if ci > tol:
                return f"constraint {self.constraint_names()[i]} is violated by {ci:.3g}"
        return ""

    def constraint_names(self) -> list[str]:
        """Human-readable names of the m constraints (for error messages)."""
        return [f"c{i}" for i in range(self.n_constraints)]

    def check(self, theta: Array) -> Array:
        """Return θ as a float array, or raise `InfeasibleTheta` before any simulation happens."""
        why = self.violation(theta)
        if why:
            raise InfeasibleTheta("theta", why, "choose θ inside the bounds and constraints of the policy")
        return np.asarray(theta, dtype=float)

    def as_dict(self, theta: Array) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, np.asarray(theta, dtype=float), strict=True)}

    def sample(self, rng: np.random.Generator, n: int, max_tries: int = 10000) -> Array:
        """Uniform samples within bounds and constraints (rejection sampling), shape (n, D)."""
        out = np.empty((n, self.dim))
        k = 0
        tries = 0
        while k < n:
            batch = rng.uniform(self.lower, self.upper, size=(max(n - k, 8), self.dim))
            for row in batch:
                tries += 1
                if self.n_constraints == 0 or not self.violation(row):
                    out[k] = row
                    k += 1
                    if k == n:
                        break
            if tries > max_tries * n:
                raise InfeasibleTheta(
                    "policy.bounds", "almost no point inside the bounds satisfies the constraints",
                    "widen the bounds or relax the constraint settings",
                )
        return out
