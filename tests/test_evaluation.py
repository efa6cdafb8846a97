"""Evaluation statistics against hand data and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from varisk_cli.evaluation import compare, f_test, summarize, welch_test

A = np.array([1288.3, 1301.2, 1250.9, 1322.4, 1275.0, 1290.1])
B = np.array([1554.6, 1490.2, 1630.8, 1580.1, 1502.3, 1611.7, 1544.0])


def test_welch_matches_scipy_and_formula():
    r = welch_test(A, B)
    ref = stats.ttest_ind(A, B, equal_var=False)
    assert r.statistic == pytest.approx(ref.statistic) and r.p_value == pytest.approx(ref.pvalue)
    va, vb = A.var(ddof=1) / 6, B.var(ddof=1) / 7
    assert r.statistic == pytest.approx((A.mean() - B.mean()) / np.sqrt(va + vb))
    assert r.df == pytest.approx((va + vb) ** 2 / (va**2 / 5 + vb**2 / 6))
    assert 2 * stats.t.sf(abs(r.statistic), r.df) == pytest.approx(r.p_value)


def test_f_test_two_sided():
    r = f_test(A, B)
    f = A.var(ddof=1) / B.var(ddof=1)
    assert r.statistic == pytest.approx(f) and (r.df, r.df2) == (5, 6)
    assert r.p_value == pytest.approx(2 * min(stats.f.cdf(f, 5, 6), stats.f.sf(f, 5, 6)))
    assert f_test(B, A).p_value == pytest.approx(r.p_value)
    assert f_test(A, A).p_value == pytest.approx(1.0)


def test_summaries_and_pairs():
    s = summarize("x", [1.0, 2.0, 3.0], [False, True, False])
    assert (s.n, s.mean, s.sd, s.n_failed) == (3, 2.0, 1.0, 1)
    summaries, pairs = compare({"a": A, "b": B, "c": B + 5.0, "d": [1.0]})
    assert [x.label for x in summaries] == ["a", "b", "c", "d"]
    assert [(p.a, p.b) for p in pairs] == [("a", "b"), ("a", "c"), ("b", "c")]
    assert pairs[2].f.p_value == pytest.approx(1.0)
    with pytest.raises(ValueError):
        welch_test([1.0], B)


def test_welch_and_f_tests_equal_scipy_stats() -> None:
    """The tests go through scipy.special (importing scipy.stats costs ~0.5 s a command): the same
    statistics and p-values as scipy.stats, edge cases included."""
    import warnings

    from scipy import stats

    rng = np.random.default_rng(3)
    cases = [(rng.normal(0, rng.uniform(0.1, 10), n), rng.normal(rng.normal(), 1, m))
             for n, m in rng.integers(2, 30, (200, 2))]
    cases += [([1.0, 1.0, 1.0], [1.0, 1.0, 1.0]), ([1.0, 1.0, 1.0], [2.0, 2.0, 2.0]), ([1.0, 1.0], [1.0, 2.0, 3.0]),
              ([1.0, 2.0], [1e300, -1e300]), ([0.0, 0.0], [0.0, 1e-320])]
    for a, b in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = stats.ttest_ind(a, b, equal_var=False)
            f_ref = np.var(a, ddof=1) / np.var(b, ddof=1)
            f_p = min(1.0, 2.0 * min(stats.f.cdf(f_ref, len(a) - 1, len(b) - 1),
                                     stats.f.sf(f_ref, len(a) - 1, len(b) - 1)))
        got = welch_test(a, b)
        np.testing.assert_allclose([got.statistic, got.p_value], [ref.statistic, ref.pvalue], rtol=1e-12, atol=0)
        if np.var(b, ddof=1) > 0:
            fr = f_test(a, b)
            np.testing.assert_allclose([fr.statistic, fr.p_value], [f_ref, f_p], rtol=1e-12, atol=0)
