"""Joint posterior draws of (f, g) (models/posterior.py): their mean and covariance are the model's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from varisk_cli.models.gp import GP
from varisk_cli.models.posterior import joint_covariances, joint_sample
from varisk_cli.models.vhgp import VHGP


def _data(N: int = 30, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(N, 2))
    return X, np.sin(4 * X[:, 0]) + X[:, 1] + (0.02 + 0.3 * X[:, 0]) * rng.standard_normal(N)


@pytest.mark.parametrize("kind", ["vhgp", "gp"])
def test_covariance_diagonals_are_the_marginal_moments(kind: str) -> None:
    X, y = _data()
    model = (VHGP(restarts=1) if kind == "vhgp" else GP(restarts=1)).fit(X, y)
    Q = np.random.default_rng(1).uniform(size=(7, 2))
    a, Cf, mu, Sg = joint_covariances(model, Q)
    m = model.moments(Q)
    np.testing.assert_allclose(a, m.a)
    np.testing.assert_allclose(np.diag(Cf), m.c2, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(mu, m.mu)
    np.testing.assert_allclose(np.diag(Sg), m.s2, rtol=1e-8, atol=1e-12)
    assert Cf.shape == Sg.shape == (7, 7)
    assert np.all(np.linalg.eigvalsh(0.5 * (Cf + Cf.T)) > -1e-10)


def test_joint_covariance_is_the_gp_posterior_by_direct_inversion() -> None:
    """C_f = K** − K*ᵀ (K + σ_n² I)⁻¹ K* computed with a plain inverse (R&W eq. 2.24)."""
    X, y = _data(20)
    gp = GP(restarts=1).fit(X, y)
    Q = np.random.default_rng(2).uniform(size=(5, 2))
    sd = gp.std_.sd_
    ls, sf2, sn2 = gp.lengthscales_, (gp.signal_sd_ / sd) ** 2, (gp.noise_sd_ / sd) ** 2

    def k(A: np.ndarray, B: np.ndarray) -> np.ndarray:
        d = (A[:, None, :] - B[None, :, :]) / ls
        return sf2 * np.exp(-0.5 * np.sum(d * d, axis=2))

    K = k(X, X) + sn2 * np.eye(len(X))
    expect = (k(Q, Q) - k(Q, X) @ np.linalg.solve(K, k(X, Q))) * sd**2
    _, Cf, _, Sg = joint_covariances(gp, Q)
    np.testing.assert_allclose(Cf, expect, rtol=1e-5, atol=1e-9 * sd**2)
    assert not np.any(Sg)


def test_draws_have_the_posterior_mean_and_covariance_and_are_seeded() -> None:
    X, y = _data()
    model = VHGP(restarts=1).fit(X, y)
    Q = np.random.default_rng(3).uniform(size=(4, 2))
    a, Cf, mu, Sg = joint_covariances(model, Q)
    n = 20000
    f, g = joint_sample(model, Q, np.random.default_rng(0), n)
    assert f.shape == g.shape == (n, 4)
    for mean, cov, draws in ((a, Cf, f), (mu, Sg, g)):
        se = np.sqrt(np.diag(cov) / n)
        assert np.all(np.abs(draws.mean(0) - mean) < 5 * se + 1e-12)
        np.testing.assert_allclose(np.cov(draws.T), cov, atol=0.05 * float(np.max(np.diag(cov))) + 1e-12)
    f2, g2 = joint_sample(model, Q, np.random.default_rng(0), 3)
    f3, g3 = joint_sample(model, Q, np.random.default_rng(0), 3)
    np.testing.assert_array_equal(f2, f3)
    np.testing.assert_array_equal(g2, g3)
    assert math.isfinite(float(np.sum(f2)))
