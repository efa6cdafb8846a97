"""Replicate-based mean–variance BO: replicates, resume mid-group, risk-averse preference."""

from __future__ import annotations

import numpy as np
from algo_harness import drive, phases

from varisk_cli.algorithms.baselines import MeanVarianceBO, replicate_groups

FAST = {"model": {"kind": "gp", "restarts": 1}, "repeats": 3, "starts": 4, "alpha": 1.0, "beta": 1.0}


def noisy_valley(theta, rng):
    """Equal means at x = 0.2 and 0.8; noise sd 0.05 on the left, 1.0 on the right."""
    x = float(theta[0])
    mean = 4.0 * min((x - 0.2) ** 2, (x - 0.8) ** 2)
    return float(mean + (0.05 if x < 0.5 else 1.0) * rng.standard_normal())


def test_groups_statistics():
    from varisk_cli.algorithms.base import History

    th = np.array([[0.0], [1.0], [0.0], [1.0], [0.5]])
    y = np.array([1.0, 2.0, 3.0, np.nan, 5.0])
    h = History(th, y, y[:, None], ("c",), np.zeros(5, bool), np.zeros(5, int), [{}] * 5)
    theta, n, mean, var = replicate_groups(h)
    np.testing.assert_array_equal(theta[:, 0], [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(n, [2, 1, 1])
    np.testing.assert_allclose(mean, [2.0, 5.0, 2.0])
    assert var[0] == 2.0 and np.isnan(var[1]) and np.isnan(var[2])


def test_mvbo_replicates_resume_and_prefers_low_variance(box1):
    ph = phases(("random", 12, {}), ("mv", 15, {}))
    alg = MeanVarianceBO(box1, FAST, ph)
    hist, props, _ = drive(alg, noisy_valley, seed=0, batch=2)
    for g in range(9):
        np.testing.assert_array_equal(hist.theta[3 * g:3 * g + 3], np.repeat(hist.theta[3 * g][None], 3, 0))
    assert [p.info["rep"] for p in props[:6]] == [0, 1, 2, 0, 1, 2]
    (best,) = alg.finalize(hist, np.random.default_rng(0))
    assert best["theta"][0] < 0.5
    part, _, psnaps = drive(MeanVarianceBO(box1, FAST, ph), noisy_valley, seed=0, batch=2, stop_after=17)
    resumed = MeanVarianceBO(box1, FAST, ph)
    resumed.restore(next(s for s in reversed(psnaps) if s is not None))
    rest, _, _ = drive(resumed, noisy_valley, seed=0, batch=2, history=part)
    np.testing.assert_allclose(rest.theta, hist.theta, atol=1e-10)
