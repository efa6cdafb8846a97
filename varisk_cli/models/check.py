"""Held-out check of a fitted cost model: K-fold predictive coverage and NLPD.

For each of K folds the model is refitted on the other folds, warm-started from the fitted model
(`state()`, no random restarts: the check measures the model, not the optimiser), and scored on the
held-out costs y_j under its predictive q (eq. 4.8, the Gauss–Hermite mixture of
`varisk_cli.models.predictive`):

    coverage = fraction of j with |y_j − E_q[Ĵ_j]| ≤ 2 √V_q[Ĵ_j]     (≈ 95 % for a calibrated Gaussian),
    NLPD     = −(1/N) Σ_j log q(y_j)                                (nats per point; lower is better).

A coverage far below 95 % means the model is over-confident: e.g. a rare failure (one cost of
~30 among costs of ~10, 4.4.3) that the VHGP explains as a narrow low-noise region. With N ≤
`LOO_MAX` points every fold holds one point (leave-one-out).

The check also measures how much of the costs' variation the fitted model puts into its *mean*:

    mean share = sd over the data of E_q[Ĵ(θ_i)] / sd of the costs y_i.

Below `FLAT_MEAN` the model explains the differences between the costs as noise, not as an effect
of θ (the VHGP can: with 9 recoveries among 36 failures, 4.4.3 at 9.9 Ns, seed 0, its cold refit's
mean varies by 0.07 over the trials while the costs span 11.9-33.5), and a CB/VaR/CVaR pick then
follows the predicted spread alone. numpy/scipy only.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from varisk_cli.models.predictive import log_density

Array = np.ndarray

#: Up to this many data points the check is leave-one-out.
LOO_MAX = 20
#: Nominal coverage of ± 2 sd for a Gaussian.
NOMINAL = 0.9545
#: Mean share (module docstring) below which the check says the fitted mean is flat.
FLAT_MEAN = 0.1


@dataclass
class ModelCheck:
    """Result of `kfold_check`.

    Attributes:
        n: held-out points scored. folds: K. coverage: fraction within ± 2 sd. nlpd: mean −log q.
        threshold: coverage below which `warning` is set. warning: one sentence, or None.
        outside: indices (into the model's data) of the points outside ± 2 sd.
        mean_share: sd of the fitted model's predictive mean over its data / sd of the costs (NaN for
            constant costs). mean_warning: one sentence when it is below `FLAT_MEAN`, or None.
    """

    n: int
    folds: int
    coverage: float
    nlpd: float
    threshold: float
    warning: str | None
    outside: list[int]
    mean_share: float = math.nan
    mean_warning: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"n": self.n, "folds": self.folds, "coverage_2sd": self.coverage, "nlpd": self.nlpd,
                "warning_below": self.threshold, "warning": self.warning, "outside_2sd": self.outside,
                "mean_share": self.mean_share, "mean_warning": self.mean_warning}


def mean_share(model: Any) -> float:
    """sd over the model's data of its predictive mean / sd of the costs (NaN for constant costs)."""
    y = np.asarray(model.y_, dtype=float)
    sd_y = float(np.std(y))
    if not sd_y > 0.0:
        return math.nan
    return float(np.std(model.moments(np.asarray(model.X_, dtype=float)).mean)) / sd_y


def flat_mean_warning(share: float | None) -> str | None:
    """One sentence when the mean share is below `FLAT_MEAN` (NaN or None: no warning)."""
    if share is None or not share < FLAT_MEAN:
        return None
    return (f"the fitted mean is flat: it varies by {share:.1%} of the costs' spread over the data, so the "
            "model explains the differences between the costs as noise, not as an effect of the policy, "
            "and a risk-sensitive pick (CB, VaR, CVaR) follows the predicted spread alone. Often a few good "
            "(or bad) outcomes in a narrow region; evaluate more there, or compare with the homoscedastic GP of a "
            "`bo` run on the same task")


def coverage_threshold(n: int) -> float:
    """Coverage below which a check warns: 95 % less the larger of 10 points and 3 binomial sds."""
    return NOMINAL - max(0.10, 3.0 * math.sqrt(NOMINAL * (1.0 - NOMINAL) / max(n, 1)))


def kfold_check(model: Any, *, folds: int = 5, seed: int = 0) -> ModelCheck:
    """K-fold (leave-one-out for N ≤ `LOO_MAX`) coverage and NLPD of a fitted GP or VHGP.

    Args:
        model: a fitted model with ``X_``, ``y_``, ``state()``, ``from_state``, ``fit``, ``moments``.
        folds: K for N > `LOO_MAX`. seed: the fold assignment (a permutation of the data).

    Raises:
        ValueError: fewer than 3 data points.
    """
    X, y = np.asarray(model.X_, dtype=float), np.asarray(model.y_, dtype=float)
    N = len(y)
    if N < 3:
        raise ValueError(f"a held-out check needs at least 3 data points, the model has {N}")
    k = N if N <= LOO_MAX else int(folds)
    assign = np.empty(N, dtype=int)
    assign[np.random.default_rng(seed).permutation(N)] = np.arange(N) % k
    state = model.state()
    mean, sd, logq = np.empty(N), np.empty(N), np.empty(N)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for f in range(k):
            test = assign == f
            fold = type(model).from_state(state)
            fold.restarts = 0
            fold.random_state = seed
            fold.fit(X[~test], y[~test], warm_start=state)
            m = fold.moments(X[test])
            mean[test], sd[test] = m.mean, np.sqrt(np.maximum(m.var, 0.0))
            logq[test] = log_density(m, y[test])
    inside = np.abs(y - mean) <= 2.0 * sd
    cov = float(np.mean(inside))
    thr = coverage_threshold(N)
    warning = None
    if cov < thr:
        # counts and one decimal: a rounded 85 % "below" an 85 % threshold read as a contradiction
        warning = (f"the model is over-confident: only {int(inside.sum())} of {N} held-out costs "
                   f"({100 * cov:.1f} %) fall within its ± 2 sd (a calibrated model: about 95 %; this warning "
                   f"below {100 * thr:.1f} % for {N} points); its risk estimates "
                   "(sd, CB, VaR/CVaR) understate the spread there. Look at the points outside — often "
                   "rare failures — and evaluate more where they lie")
    share = mean_share(model)
    return ModelCheck(N, k, cov, float(-np.mean(logq)), thr, warning, np.flatnonzero(~inside).tolist(), share,
                      flat_mean_warning(share))
