"""What every cost-distribution model exposes to the criteria.

The VHGP predictive (eq. 4.8) is ``q(Ĵ*) = ∫ N(Ĵ* | a*, c*² + e^{g*}) N(g* | μ*, σ*²) dg*``.
A homoscedastic GP is the special case σ*² = 0 and μ* = log σ_n² (constant). Every criterion in
`varisk_cli.criteria` is a pure function of these four moments and their θ-gradients, so the
criteria never see a model object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Array = np.ndarray


@dataclass
class Moments:
    """Predictive moments at M query points, in cost units (the model undoes its standardisation).

    Attributes:
        a: latent cost mean a*, shape (M,).
        c2: latent cost variance c*², shape (M,).
        mu: mean μ* of the log noise variance g*, shape (M,).
        s2: variance σ*² of g*, shape (M,) (zeros for a homoscedastic GP).
        da, dc2, dmu, ds2: gradients with respect to the query inputs (unit-scaled θ),
            shape (M, D) each, or None when not requested.
    """

    a: Array
    c2: Array
    mu: Array
    s2: Array
    da: Array | None = None
    dc2: Array | None = None
    dmu: Array | None = None
    ds2: Array | None = None

    @property
    def mean(self) -> Array:
        """E_q[Ĵ*] = a* (eq. 4.9)."""
        return self.a

    @property
    def var(self) -> Array:
        """V_q[Ĵ*] = c*² + exp(μ* + σ*²/2) (eq. 4.10)."""
        return self.c2 + np.exp(self.mu + 0.5 * self.s2)

    @property
    def noise_var(self) -> Array:
        """E[e^{g*}] = exp(μ* + σ*²/2): the expected cost-noise variance r(θ)²."""
        return np.exp(self.mu + 0.5 * self.s2)
