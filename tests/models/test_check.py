"""The held-out model check (K-fold / leave-one-out coverage and NLPD)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from varisk_cli.models import GP, VHGP
from varisk_cli.models.base import Moments
from varisk_cli.models.check import coverage_threshold, kfold_check
from varisk_cli.models.predictive import cdf, log_density


def test_predictive_density_and_cdf_match_monte_carlo():
    m = Moments(np.array([0.2]), np.array([0.3]), np.array([-0.5]), np.array([0.8]))
    rng = np.random.default_rng(3)
    n = 10**6
    J = 0.2 + np.sqrt(0.3 + np.exp(rng.normal(-0.5, math.sqrt(0.8), n))) * rng.standard_normal(n)
    for y in (-1.0, 0.2, 1.5):
        p = np.mean(J <= y)
        assert abs(cdf(m, np.array([y]))[0] - p) < 4 * math.sqrt(p * (1 - p) / n)
        h = 0.02
        dens = np.mean(np.abs(J - y) < h / 2) / h
        assert abs(math.exp(log_density(m, np.array([y]))[0]) - dens) < 0.01


def test_calibrated_data_pass_and_kfold_is_used_for_large_n():
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(40, 1))
    y = np.sin(6 * X[:, 0]) + (0.05 + 0.5 * X[:, 0]) * rng.normal(size=40)
    chk = kfold_check(VHGP(random_state=0).fit(X, y))
    assert chk.folds == 5 and chk.n == 40
    assert chk.coverage >= chk.threshold and chk.warning is None


def test_overconfident_model_is_flagged():
    """A GP with its noise pinned at 1 % of the data's sd (true: ~ 100 %) and a smooth mean (ℓ pinned
    at 0.5, so it cannot interpolate the noise away) is over-confident."""
    rng = np.random.default_rng(1)
    X = rng.uniform(size=(15, 1))
    y = np.sin(3 * X[:, 0]) + 0.3 * rng.normal(size=15)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gp = GP(restarts=2, random_state=0, log_sn_prior=(math.log(1e-2), 0.01),
                log_ls_prior=(math.log(0.5), 0.01)).fit(X, y)
    chk = kfold_check(gp)
    assert chk.folds == chk.n == 15
    assert chk.coverage < chk.threshold and chk.warning and "over-confident" in chk.warning
    assert len(chk.outside) == round((1 - chk.coverage) * 15)
    # the numbers it quotes agree with it: the share inside, with a decimal, below the threshold
    import re

    found = re.search(r"only (\d+) of 15 held-out costs \(([\d.]+) %\).*below ([\d.]+) %", chk.warning)
    assert found is not None, chk.warning
    inside, share, below = found.groups()
    assert int(inside) == 15 - len(chk.outside) and float(share) < float(below)


def test_threshold_and_small_data():
    assert coverage_threshold(10) < coverage_threshold(1000) <= 0.9545 - 0.10 + 1e-12
    with pytest.raises(ValueError, match="at least 3"):
        kfold_check(GP(restarts=0).fit(np.array([[0.1], [0.9]]), np.array([1.0, 2.0])))


def test_mean_share_is_the_fitted_means_share_of_the_costs_spread():
    class Stub:
        X_ = np.array([[0.0], [0.5], [1.0]])
        y_ = np.array([1.0, 3.0, 5.0])

        def moments(self, X):
            return Moments(np.array([2.5, 3.0, 3.5]), np.ones(3), np.zeros(3), np.zeros(3))

    from varisk_cli.models.check import mean_share

    assert mean_share(Stub()) == pytest.approx(np.std([2.5, 3.0, 3.5]) / np.std([1.0, 3.0, 5.0]))
    Stub.y_ = np.full(3, 2.0)
    assert math.isnan(mean_share(Stub()))


def test_flat_mean_is_flagged_and_a_structured_one_is_not():
    """A GP whose signal is pinned at 1e-3 of the data's sd explains a clear trend as noise."""
    rng = np.random.default_rng(2)
    X = rng.uniform(size=(25, 1))
    y = 3.0 * X[:, 0] + 0.1 * rng.normal(size=25)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flat = GP(restarts=0, random_state=0, log_sf_prior=(math.log(1e-3), 0.01)).fit(X, y)
        good = GP(restarts=1, random_state=0).fit(X, y)
    chk = kfold_check(flat)
    assert chk.mean_share < 0.1 and chk.mean_warning and "flat" in chk.mean_warning
    ok = kfold_check(good)
    assert ok.mean_share > 0.9 and ok.mean_warning is None
    assert ok.to_dict()["mean_share"] == ok.mean_share
