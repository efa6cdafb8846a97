"""Log-normal hyperpriors (eq. 4.40).

A positive hyperparameter ψ gets log ψ ~ N(m, s²); the models optimise log ψ directly, so the prior
enters the objective as the Gaussian log density of log ψ and its gradient in log space:

    log N(log ψ | m, s²) = -(log ψ - m)² / (2 s²) - log s - ½ log 2π,
    d/d log ψ            = -(log ψ - m) / s².

The default on length-scales, log ℓ ~ N(0, 3²) in unit-scaled θ, puts the 95% interval at
ℓ ∈ [e^{-5.9}, e^{5.9}] ≈ [0.003, 360] box widths: vague, as section 4.3.4.1 recommends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

Array = np.ndarray

DEFAULT_LOG_LS_PRIOR = (0.0, 3.0)


@dataclass(frozen=True)
class LogNormalPrior:
    """log ψ ~ N(mean, sd²) (eq. 4.40).

    Attributes:
        mean: m, the prior mean of log ψ.
        sd: s > 0, the prior standard deviation of log ψ.
    """

    mean: float
    sd: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mean) and math.isfinite(self.sd) and self.sd > 0):
            raise ValueError(
                f"a log-normal prior needs a finite mean and sd > 0, got ({self.mean}, {self.sd})"
            )

    @classmethod
    def coerce(cls, spec: LogNormalPrior | tuple[float, float] | None) -> LogNormalPrior | None:
        """Accept a prior, a ``(mean, sd)`` pair, or None (a flat prior)."""
        if spec is None or isinstance(spec, LogNormalPrior):
            return spec
        mean, sd = spec
        return cls(float(mean), float(sd))

    def logpdf(self, log_psi: Array | float) -> tuple[float, Array]:
        """Summed log density of log ψ (any shape) and its gradient d/d log ψ (same shape)."""
        z = np.asarray(log_psi, dtype=float)
        u = (z - self.mean) / self.sd
        value = float(np.sum(-0.5 * u**2) - z.size * (math.log(self.sd) + 0.5 * math.log(2.0 * math.pi)))
        return value, -u / self.sd


def log_prior(prior: LogNormalPrior | None, log_psi: Array | float) -> tuple[float, Array]:
    """``prior.logpdf(log_psi)``, or (0, zeros) for a flat prior (None)."""
    if prior is None:
        return 0.0, np.zeros(np.shape(log_psi))
    return prior.logpdf(log_psi)


def prior_to_array(spec: LogNormalPrior | tuple[float, float] | None) -> Array:
    """[mean, sd] of a prior for storage, shape (2,); a flat prior (None) is [nan, nan]."""
    prior = LogNormalPrior.coerce(spec)
    return np.array([np.nan, np.nan]) if prior is None else np.array([prior.mean, prior.sd])


def prior_from_array(arr: Array) -> LogNormalPrior | None:
    """Inverse of `prior_to_array`."""
    mean, sd = np.asarray(arr, dtype=float).ravel()
    return None if np.isnan(mean) else LogNormalPrior(float(mean), float(sd))
