"""Statistics of new rollouts of selected policies (``varisk evaluate``).

Per policy: sample mean, sample standard deviation (ddof=1) and failure count. Between each pair
of policies: Welch's (Behrens–Fisher) t-test on the means and the two-sided F-test on the
variances, as in the thesis' hardware comparisons (3.4, 4.4.3). Pure functions over cost arrays.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike
from scipy import special

Array = np.ndarray


@dataclass
class PolicyStats:
    """Summary of one policy's evaluation rollouts.

    Attributes:
        label: the policy's name. n: number of rollouts. mean: sample mean.
        sd: sample standard deviation (ddof=1; NaN when n < 2). n_failed: failed rollouts.
    """

    label: str
    n: int
    mean: float
    sd: float
    n_failed: int


@dataclass
class TwoSampleTest:
    """A two-sample test: statistic, degrees of freedom (df2 for the F-test) and two-sided p-value."""

    statistic: float
    df: float
    p_value: float
    df2: float = float("nan")


@dataclass
class PairComparison:
    """Welch t-test on means and F-test on variances between policies ``a`` and ``b``."""

    a: str
    b: str
    welch: TwoSampleTest
    f: TwoSampleTest


def summarize(label: str, costs: ArrayLike, failed: ArrayLike | None = None) -> PolicyStats:
    """`PolicyStats` of costs of shape (n,) and optional failure flags of shape (n,)."""
    x = np.asarray(costs, dtype=float).ravel()
    sd = float(np.std(x, ddof=1)) if x.size >= 2 else float("nan")
    n_failed = int(np.sum(np.asarray(failed, dtype=bool))) if failed is not None else 0
    return PolicyStats(label, int(x.size), float(np.mean(x)) if x.size else float("nan"), sd, n_failed)


def welch_test(a: ArrayLike, b: ArrayLike) -> TwoSampleTest:
    """Welch's unequal-variance t-test of H0: E[a] = E[b].

    t = (ā − b̄) / sqrt(s_a²/n_a + s_b²/n_b), with Welch–Satterthwaite degrees of freedom
    ν = (s_a²/n_a + s_b²/n_b)² / ((s_a²/n_a)²/(n_a−1) + (s_b²/n_b)²/(n_b−1)).

    Args:
        a, b: costs, shapes (n_a,), (n_b,), each n >= 2.
    """
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    _check_sizes(a, b)
    # scipy.stats.ttest_ind(a, b, equal_var=False)'s arithmetic (tested against it), through
    # scipy.special: importing scipy.stats costs every command that evaluates ~0.5 s
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        va, vb = np.var(a, ddof=1) / a.size, np.var(b, ddof=1) / b.size
        denom = va**2 / (a.size - 1) + vb**2 / (b.size - 1)
        df_p = float((va + vb) ** 2 / denom)
        t = float((np.mean(a) - np.mean(b)) / np.sqrt(va + vb))
    df = df_p if denom > 0 else float("nan")
    # an undefined ν means zero variances: then t is 0, ±inf or NaN and any ν gives its p (as scipy)
    p = float(2.0 * special.stdtr(1.0 if np.isnan(df_p) else df_p, -abs(t)))
    return TwoSampleTest(t, df, p)


def f_test(a: ArrayLike, b: ArrayLike) -> TwoSampleTest:
    """Two-sided F-test of H0: V[a] = V[b].

    F = s_a² / s_b² ~ F(n_a − 1, n_b − 1) under H0; p = 2 min(P(F' <= F), P(F' >= F)), capped at 1.

    Args:
        a, b: costs, shapes (n_a,), (n_b,), each n >= 2.
    """
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    _check_sizes(a, b)
    d1, d2 = a.size - 1, b.size - 1
    va, vb = np.var(a, ddof=1), np.var(b, ddof=1)
    if vb == 0.0:
        f = float("inf") if va > 0 else float("nan")
        p = 0.0 if va > 0 else float("nan")
        return TwoSampleTest(f, float(d1), p, float(d2))
    f = float(va / vb)
    p = float(min(1.0, 2.0 * min(special.fdtr(d1, d2, f), special.fdtrc(d1, d2, f))))  # F(d1, d2) cdf, sf
    return TwoSampleTest(f, float(d1), p, float(d2))


def compare(costs: Mapping[str, ArrayLike], failed: Mapping[str, ArrayLike] | None = None
            ) -> tuple[list[PolicyStats], list[PairComparison]]:
    """Summaries of every policy and the tests between every pair (in the mapping's order).

    Args:
        costs: ``label -> costs`` of shape (n_label,). failed: ``label -> flags`` of the same shape.

    Returns:
        one `PolicyStats` per label, one `PairComparison` per unordered pair (pairs with a
        policy of fewer than two rollouts are left out).
    """
    failed = failed or {}
    summaries = [summarize(k, v, failed.get(k)) for k, v in costs.items()]
    pairs = []
    for ka, kb in combinations(costs, 2):
        a, b = np.asarray(costs[ka], float).ravel(), np.asarray(costs[kb], float).ravel()
        if a.size < 2 or b.size < 2:
            continue
        pairs.append(PairComparison(ka, kb, welch_test(a, b), f_test(a, b)))
    return summaries, pairs


def _check_sizes(a: Array, b: Array) -> None:
    if a.size < 2 or b.size < 2:
        raise ValueError(f"each sample needs at least 2 costs, got {a.size} and {b.size}")
