"""The synthetic 1-D cost distributions of the thesis, with known mean and noise sd.

The thesis shows these only as figures, so the functions below are ours, built to have the
properties the figures illustrate:

* ``synthetic_two_minima`` (Fig. 4.3): two global minima of equal expected cost at x = 0.25 and
  x = 0.75, the first with low and the second with high cost variance. BO with a homoscedastic GP
  cannot tell them apart; VBO + CB(κ = ±1.5) picks the low/high-variance one.
* ``synthetic_local`` (Fig. 5.1): the expected cost has a broad minimum at x ≈ 0.45 with low
  variance and a narrower, slightly lower one at x ≈ 0.70 whose variance is about twice as large,
  so risk-neutral and risk-averse local search end in different places.

Each rollout draws ε ~ N(0, 1) and returns the single term ``cost = f(x) + r(x)·ε``; the draw is
stored as the rollout's time series (``noise``) so the cost can be recomputed.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from varisk_cli.tasks.base import Array, Rollout, Task, TaskParams
from varisk_cli.tasks.registry import register_task


@dataclass(frozen=True)
class SyntheticParams(TaskParams):
    noise_scale: float = field(default=1.0, metadata={"doc": "Multiplies the noise sd r(x) (1.0: as designed)."})


class _Synthetic1D(Task):
    cost_terms: ClassVar[dict[str, str]] = {"cost": "f(x) + r(x)·ε, ε ~ N(0, 1)"}
    default_weights: ClassVar[dict[str, float]] = {"cost": 1.0}
    policy_kinds: ClassVar[tuple[str, ...]] = ("scalar",)
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = {"x": (0.0, 1.0)}
    Params = SyntheticParams

    @staticmethod
    @abstractmethod
    def mean_fn(x: Array) -> Array:
        """True expected cost f(x), shape (M,) -> (M,)."""

    @staticmethod
    @abstractmethod
    def sd_fn(x: Array) -> Array:
        """True cost-noise sd r(x) before ``noise_scale``, shape (M,) -> (M,)."""

    def rollout(self, theta: Array, rng: np.random.Generator) -> Rollout:
        x = float(np.asarray(theta, dtype=float)[0])
        eps = float(rng.standard_normal())
        m = float(self.mean_fn(np.array([x]))[0])
        s = float(self.sd_fn(np.array([x]))[0]) * self.params.noise_scale
        return Rollout(terms={"cost": m + s * eps}, series={"noise": np.array([eps])},
                       info={"true_mean": m, "true_sd": s})

    def truth(self, theta: Array) -> tuple[Array, Array]:
        x = np.asarray(theta, dtype=float)[:, 0]
        return self.mean_fn(x), self.sd_fn(x) * self.params.noise_scale


def _bump(x: Array, c: float, w: float) -> Array:
    return np.exp(-0.5 * ((x - c) / w) ** 2)


@register_task
class SyntheticTwoMinima(_Synthetic1D):
    """Fig. 4.3: equal-mean minima at 0.25 (sd ≈ 0.03) and 0.75 (sd ≈ 0.33)."""

    name = "synthetic_two_minima"
    summary = "1-D, two equal-mean minima with low and high cost variance (thesis Fig. 4.3)"

    @staticmethod
    def mean_fn(x: Array) -> Array:
        return 1.0 - 0.8 * _bump(x, 0.25, 0.07) - 0.8 * _bump(x, 0.75, 0.07)

    @staticmethod
    def sd_fn(x: Array) -> Array:
        return 0.03 + 0.3 * _bump(x, 0.75, 0.12)


@register_task
class SyntheticLocal(_Synthetic1D):
    """Fig. 5.1: low-variance minimum at 0.45 (mean 0.60), high-variance one at 0.70 (mean 0.53)."""

    name = "synthetic_local"
    summary = "1-D, cost variance growing with x, a low-risk and a high-risk local minimum (thesis Fig. 5.1)"

    @staticmethod
    def mean_fn(x: Array) -> Array:
        return 0.6 + 2.0 * (x - 0.45) ** 2 - 0.2 * _bump(x, 0.70, 0.06)

    @staticmethod
    def sd_fn(x: Array) -> Array:
        return 0.02 + 0.5 * x**2
