"""RSSGD's update (Alg. 3 step e, eq. 5.14 with the η/r̃ scaling) against hand computations.

The critic is replaced by one with fixed predictive moments (as BoTorch tests acquisitions from
fixed posterior moments), so every number the update uses is known: the update must equal

    Δu = −clip(η / r̃_θ, lo, hi) · (Ĵ_{θ+z} − J̃_θ + κ (r̃_{θ+z} − r̃_θ)) · z

in the unit box, computed here by hand for each case.
"""

from __future__ import annotations

import numpy as np
import pytest
from algo_harness import phases

from varisk_cli.algorithms.base import History
from varisk_cli.algorithms.rssgd import RSSGD
from varisk_cli.models.base import Moments


class FixedCritic:
    """Predictive mean 1 + 0.3 u₀ − 0.2 u₁ and sd 0.2 + 0.4 u₀ (latent variance 0: all noise)."""

    lengthscales_ = np.array([1.0, 1.0])

    @staticmethod
    def mean(u):
        return 1.0 + 0.3 * u[..., 0] - 0.2 * u[..., 1]

    @staticmethod
    def sd(u):
        return 0.2 + 0.4 * u[..., 0]

    def moments(self, X):
        X = np.atleast_2d(X)
        return Moments(a=self.mean(X), c2=np.zeros(len(X)), mu=np.log(self.sd(X) ** 2), s2=np.zeros(len(X)))


def one_trial(policy, center, theta, cost):
    """A history of one trial executed at ``theta`` from the policy ``center`` (physical units)."""
    return History(np.array([theta], float), np.array([cost]), np.array([[cost]]), ("cost",),
                   np.zeros(1, bool), np.zeros(1, int), [{"center": list(center)}])


@pytest.mark.parametrize(("eta", "kappa", "cost"), [(0.05, 0.0, 1.4), (0.05, 2.0, 1.4), (0.5, 0.0, 3.0),
                                                   (0.001, 2.0, 0.7)])
def test_update_is_eq_5_14(box2, monkeypatch, eta, kappa, cost):
    lo, hi = 0.01, 0.5
    alg = RSSGD(box2, {"eta": eta, "kappa": kappa, "step_range": [lo, hi], "theta0": [0.0, 1.0]},
                phases(("rssgd", 2, {})))
    critic = FixedCritic()
    monkeypatch.setattr(alg, "critic", lambda history, center_u, rng: (critic, 7))
    # box2 is a ∈ [-1, 1], b ∈ [0, 2]: u = ((a + 1) / 2, b / 2)
    center, theta = np.array([0.0, 1.0]), np.array([0.2, 0.9])
    u_c, u_t = np.array([0.5, 0.5]), np.array([0.6, 0.45])
    z = u_t - u_c
    j_tilde = 1.0 + 0.3 * 0.5 - 0.2 * 0.5  # 1.05
    r_tilde, r_z = 0.2 + 0.4 * 0.5, 0.2 + 0.4 * 0.6  # 0.40, 0.44
    step = min(max(eta / r_tilde, lo), hi)
    expected = u_c - step * (cost - j_tilde + kappa * (r_z - r_tilde)) * z
    st = alg.update(one_trial(box2, center, theta, cost), 0, np.random.default_rng(0))
    np.testing.assert_allclose(st.center, expected, atol=1e-12)
    assert st.j_tilde == pytest.approx(j_tilde) and st.r_tilde == pytest.approx(r_tilde)
    assert st.r_tilde_z == pytest.approx(r_z) and st.step == pytest.approx(step)
    assert st.critic == "local" and st.n_local == 7


def test_step_clamp_values(box2, monkeypatch):
    """η/r̃ = 0.125 inside [0.01, 0.5]; η = 0.5 gives 1.25 → 0.5; η = 0.001 gives 0.0025 → 0.01."""
    for eta, step in ((0.05, 0.125), (0.5, 0.5), (0.001, 0.01)):
        alg = RSSGD(box2, {"eta": eta, "theta0": [0.0, 1.0]}, phases(("rssgd", 2, {})))
        monkeypatch.setattr(alg, "critic", lambda history, center_u, rng: (FixedCritic(), 7))
        st = alg.update(one_trial(box2, [0.0, 1.0], [0.2, 0.9], 1.4), 0, np.random.default_rng(0))
        assert st.step == pytest.approx(step)


def test_global_baseline_by_hand(box2):
    """Fewer than ``min_neighbors`` trials near θ: J̃ = mean, r̃ = sd (ddof 0) of every usable cost,
    so κ drops out (module docstring of rssgd)."""
    alg = RSSGD(box2, {"eta": 0.5, "kappa": 2.0, "theta0": [0.0, 1.0]}, phases(("rssgd", 3, {})))
    h = History(np.array([[0.9, 0.1], [0.2, 0.9]]), np.array([3.0, 1.0]), np.array([[3.0], [1.0]]), ("cost",),
                np.zeros(2, bool), np.zeros(2, int), [{"center": [0.8, 0.2]}, {"center": [0.0, 1.0]}])
    st = alg.update(h, 0, np.random.default_rng(0))
    z = np.array([0.6, 0.45]) - np.array([0.5, 0.5])
    step = 0.5 / 1.0  # r̃ = sd(3, 1) = 1
    np.testing.assert_allclose(st.center, np.array([0.5, 0.5]) - step * (1.0 - 2.0) * z, atol=1e-12)
    assert st.critic == "global" and st.j_tilde == 2.0 and st.r_tilde == 1.0
