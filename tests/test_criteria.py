"""Criteria tested from hand-built predictive moments: no model is fitted here."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import norm

from varisk_cli import criteria as C
from varisk_cli.models.base import Moments


def smooth_moments(x: np.ndarray, *, grad: bool = True, s2_scale: float = 1.0) -> Moments:
    """Moments that are smooth functions of x (M, 2), with their analytic derivatives."""
    x = np.atleast_2d(x)
    x1, x2 = x[:, 0], x[:, 1]
    a = np.sin(x1) + 0.3 * x2
    c2 = 0.1 + x1**2 + 0.05 * x2**2
    mu = -1.0 + 0.5 * np.cos(x2) + 0.2 * x1
    s2 = s2_scale * (0.2 + 0.3 * x1**2 * x2**2)
    if not grad:
        return Moments(a, c2, mu, s2)
    zero = np.zeros_like(x1)
    da = np.stack([np.cos(x1), 0.3 + zero], 1)
    dc2 = np.stack([2 * x1, 0.1 * x2], 1)
    dmu = np.stack([0.2 + zero, -0.5 * np.sin(x2)], 1)
    ds2 = s2_scale * np.stack([0.6 * x1 * x2**2, 0.6 * x1**2 * x2], 1)
    return Moments(a, c2, mu, s2, da, dc2, dmu, ds2)


def gp_moments(a, c2, noise_var) -> Moments:
    a = np.atleast_1d(np.asarray(a, float))
    return Moments(a, np.broadcast_to(np.asarray(c2, float), a.shape).copy(),
                   np.full(a.shape, math.log(noise_var)), np.zeros(a.shape))


CRITERIA_UNDER_TEST = {
    "ei": lambda m: C.expected_improvement(m, 0.2, 0.1),
    "ei_latent": lambda m: C.expected_improvement(m, 0.2, 0.1, noise=False),
    "pi": lambda m: C.probability_of_improvement(m, 0.2, 0.1),
    "pi_latent": lambda m: C.probability_of_improvement(m, 0.2, 0.1, noise=False),
    "eri_averse": lambda m: C.expected_risk_improvement(m, 1.3, 0.2, 0.6, 0.1),
    "eri_seeking": lambda m: C.expected_risk_improvement(m, -1.3, 0.2, 0.6, 0.1),
    "cb": lambda m: C.confidence_bound(m, 1.5),
    "cb_noise": lambda m: C.confidence_bound(m, -1.5, spread="noise"),
    "var_averse": lambda m: C.value_at_risk(m, 0.9),
    "var_seeking": lambda m: C.value_at_risk(m, 0.2),
    "var_noise": lambda m: C.value_at_risk(m, 0.9, spread="noise"),
    "cvar": lambda m: C.conditional_value_at_risk(m, 0.9),
    "cvar_noise": lambda m: C.conditional_value_at_risk(m, 0.75, spread="noise"),
    "cb_supported_seeking": lambda m: C.confidence_bound(m, -1.5, spread="supported"),
    "cb_supported_averse": lambda m: C.confidence_bound(m, 2.0, spread="supported"),
    "var_supported_seeking": lambda m: C.value_at_risk(m, 0.2, spread="supported"),
    "var_supported_averse": lambda m: C.value_at_risk(m, 0.9, spread="supported"),
    "cvar_supported": lambda m: C.conditional_value_at_risk(m, 0.75, spread="supported"),
    "gamma_approx": lambda m: C.exponential_utility_approx(m, -1.5),
    "sharpe": C.sharpe_ratio,
    "mean": C.mean,
}
#: The exact γ (eq. 2.23) exists only for σ*² = 0 (a GP): tested there alone.
GP_ONLY = {
    "gamma_averse": lambda m: C.exponential_utility(m, -1.5),
    "gamma_seeking": lambda m: C.exponential_utility(m, 2.0),
    "gamma_small_kappa": lambda m: C.exponential_utility(m, 1e-3),
}
X = np.array([[0.3, -0.7], [1.1, 0.4], [-0.5, 1.5], [0.0, 0.9], [-1.2, -0.3]])


@pytest.mark.parametrize(("name", "s2_scale"),
                         [(n, s) for n in sorted(CRITERIA_UNDER_TEST) for s in (1.0, 1e-12, 0.0)]
                         + [(n, 0.0) for n in sorted(GP_ONLY)])
def test_gradient_matches_finite_differences(name, s2_scale):
    f = {**CRITERIA_UNDER_TEST, **GP_ONLY}[name]
    values, grad = f(smooth_moments(X, s2_scale=s2_scale))
    assert values.shape == (len(X),) and grad is not None and grad.shape == X.shape
    h = 1e-6
    fd = np.zeros_like(grad)
    for j in range(X.shape[1]):
        e = np.zeros(X.shape[1])
        e[j] = h
        up, _ = f(smooth_moments(X + e, grad=False, s2_scale=s2_scale))
        down, _ = f(smooth_moments(X - e, grad=False, s2_scale=s2_scale))
        fd[:, j] = (up - down) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-8 * np.max(np.abs(fd)))


@pytest.mark.parametrize("name", ["ei", "pi", "var_averse", "var_seeking", "cvar"])
def test_gradient_through_s2_at_zero_s2_is_the_one_sided_limit(name):
    """At σ*² = 0 the σ*²-derivative is ½ f''(μ*) (heat identity), the right derivative of the rule."""
    f = CRITERIA_UNDER_TEST[name]
    a, c2, mu = np.array([0.1, -0.4]), np.array([0.3, 0.05]), np.array([-1.0, 0.2])
    D = np.zeros((2, 1))
    m0 = Moments(a, c2, mu, np.zeros(2), D, D, D, np.ones((2, 1)))
    _, grad = f(m0)
    h = 1e-6
    v0, _ = f(Moments(a, c2, mu, np.zeros(2)))
    vh, _ = f(Moments(a, c2, mu, np.full(2, h)))
    assert grad is not None
    np.testing.assert_allclose(grad[:, 0], (vh - v0) / h, rtol=1e-4, atol=1e-9)


def test_gradient_is_continuous_across_the_tiny_s2_switch():
    D = np.zeros((1, 1))
    grads = []
    for s2 in (0.9e-10, 1.1e-10):
        m = Moments(np.array([0.1]), np.array([0.3]), np.array([-1.0]), np.array([s2]), D, D, D, np.ones((1, 1)))
        g = C.expected_improvement(m, 0.0)[1]
        assert g is not None
        grads.append(g)
    np.testing.assert_allclose(grads[0], grads[1], rtol=1e-4)


def test_gauss_hermite_ei_and_pi_match_monte_carlo():
    a, c2, mu, s2, mu_best, xi = 0.2, 0.3, -0.5, 0.8, 0.0, 0.1
    m = Moments(np.array([a]), np.array([c2]), np.array([mu]), np.array([s2]))
    rng = np.random.default_rng(12345)
    n = 10**6
    g = rng.normal(mu, math.sqrt(s2), n)
    J = a + np.sqrt(c2 + np.exp(g)) * rng.standard_normal(n)
    improvement = np.maximum(mu_best + xi - J, 0.0)
    ei, _ = C.expected_improvement(m, mu_best, xi)
    assert abs(ei[0] - improvement.mean()) < 3 * improvement.std() / math.sqrt(n)
    hit = (J <= mu_best + xi).astype(float)
    pi, _ = C.probability_of_improvement(m, mu_best, xi)
    assert abs(pi[0] - hit.mean()) < 3 * hit.std() / math.sqrt(n)


def test_hand_computed_ei_and_pi():
    # Numbers from scipy.stats.norm: s(uΦ(u) + φ(u)) and Φ(u).
    # u = 0.5, s = 1 (c2 = 0.75, σ_n² = 0.25): EI = 0.6977965574013061, PI = 0.6914624612740131.
    # u = -0.4, s = 2 (a = 1, c2 = 3, σ_n² = 1, μ_best = 0, ξ = 0.2): EI = 0.460877673894906,
    # PI = 0.3445782583896758.
    ei, _ = C.expected_improvement(gp_moments(0.0, 0.75, 0.25), 0.5)
    pi, _ = C.probability_of_improvement(gp_moments(0.0, 0.75, 0.25), 0.5)
    assert ei[0] == pytest.approx(0.6977965574013061, rel=1e-12)
    assert pi[0] == pytest.approx(0.6914624612740131, rel=1e-12)
    m = gp_moments(1.0, 3.0, 1.0)
    assert C.expected_improvement(m, 0.0, 0.2)[0][0] == pytest.approx(0.460877673894906, rel=1e-12)
    assert C.probability_of_improvement(m, 0.0, 0.2)[0][0] == pytest.approx(0.3445782583896758, rel=1e-12)
    # Latent variance (eq. 2.14): s = √3, u = -0.8/√3: EI = 0.36341082866783536, PI = 0.32208361134185515.
    assert C.expected_improvement(m, 0.0, 0.2, noise=False)[0][0] == pytest.approx(0.36341082866783536, rel=1e-12)
    assert C.probability_of_improvement(m, 0.0, 0.2, noise=False)[0][0] == pytest.approx(0.32208361134185515,
                                                                                         rel=1e-12)


def test_zero_spread_ei_is_zero_and_pi_is_an_indicator():
    m = Moments(np.array([-1.0, 1.0]), np.zeros(2), np.zeros(2), np.zeros(2),
                np.ones((2, 1)), np.ones((2, 1)), None, None)
    ei, dei = C.expected_improvement(m, 0.0, noise=False)
    pi, dpi = C.probability_of_improvement(m, 0.0, noise=False)
    np.testing.assert_array_equal(ei, [0.0, 0.0])
    np.testing.assert_array_equal(pi, [1.0, 0.0])
    assert dei is not None and dpi is not None
    assert np.all(np.isfinite(dei)) and np.all(np.isfinite(dpi))


def test_gaussian_gamma_is_exactly_mean_minus_kappa_var_over_four():
    """For a Gaussian (σ*² = 0), log E[e^{−κJ/2}] is exact, so γ equals its approximation 2.27."""
    m = gp_moments([0.3, -1.0, 2.0], [0.2, 1.0, 0.0], 0.5)
    for kappa in (-3.0, -0.5, 0.7, 2.0):
        np.testing.assert_allclose(C.exponential_utility(m, kappa)[0], C.exponential_utility_approx(m, kappa)[0],
                                   rtol=1e-13)


def test_gamma_is_risk_sensitive_in_the_thesis_sense():
    low = gp_moments([0.0], 0.1, math.exp(-3.0))
    high = gp_moments([0.0], 0.1, 1.0)
    averse, seeking = -1.0, 1.0  # κ < 0 risk-averse (eq. 2.27)
    assert C.exponential_utility(low, averse)[0] < C.exponential_utility(high, averse)[0]
    assert C.exponential_utility(low, seeking)[0] > C.exponential_utility(high, seeking)[0]
    assert C.confidence_bound(low, 1.0)[0] < C.confidence_bound(high, 1.0)[0]  # κ > 0 risk-averse (4.41)


def test_exact_gamma_refuses_a_heteroscedastic_predictive():
    """E[exp(κ²e^g/8)] diverges for σ*² > 0 (issue 13): no number is returned, and γ is no
    registered criterion (gamma_approx, eq. 2.27, is)."""
    m = Moments(np.array([0.0]), np.array([0.1]), np.array([-1.0]), np.array([0.5]))
    with pytest.raises(ValueError, match="not defined"):
        C.exponential_utility(m, -1.0)
    assert "gamma" not in C.CRITERIA and "gamma_approx" in C.CRITERIA


def test_var_and_cvar_match_monte_carlo():
    """Quantile and tail mean of 10⁶ draws of Ĵ = a + √(c² + e^g) ε, g ~ N(μ, σ²), against the
    Gauss–Hermite mixture; both spreads, both tails for VaR."""
    a, c2, mu, s2 = 0.2, 0.3, -0.5, 0.8
    m = Moments(np.array([a]), np.array([c2]), np.array([mu]), np.array([s2]))
    rng = np.random.default_rng(7)
    n = 10**6
    g = rng.normal(mu, math.sqrt(s2), n)
    eps = rng.standard_normal(n)
    for spread, latent in (("total", c2), ("noise", 0.0)):
        J = a + np.sqrt(latent + np.exp(g)) * eps
        for alpha in (0.1, 0.5, 0.9, 0.99):
            q = np.quantile(J, alpha)
            dens = np.mean(np.abs(J - q) < 0.01) / 0.02
            se_q = math.sqrt(alpha * (1 - alpha) / n) / dens
            v = C.value_at_risk(m, alpha, spread=spread)[0][0]
            assert abs(v - q) < 4 * se_q + 1e-4, (spread, alpha, v, q)
            tail = J[J >= q]
            c = C.conditional_value_at_risk(m, alpha, spread=spread)[0][0]
            assert abs(c - tail.mean()) < 4 * tail.std() / math.sqrt(tail.size) + 4 * se_q, (spread, alpha)


def test_cvar_dominates_var_and_the_mean():
    m = smooth_moments(X, grad=False)
    mean = C.mean(m)[0]
    for alpha in (0.5, 0.9):
        var = C.value_at_risk(m, alpha)[0]
        cvar = C.conditional_value_at_risk(m, alpha)[0]
        assert np.all(cvar >= var) and np.all(cvar >= mean)
    np.testing.assert_allclose(C.value_at_risk(m, 0.5)[0], m.a, rtol=1e-12)  # a symmetric mixture


def test_noise_spread_ignores_the_latent_variance():
    m1 = Moments(np.array([0.0]), np.array([0.1]), np.array([-1.0]), np.array([0.3]))
    m2 = Moments(np.array([0.0]), np.array([5.0]), np.array([-1.0]), np.array([0.3]))
    for f in (lambda m: C.confidence_bound(m, -2.0, spread="noise"),
              lambda m: C.value_at_risk(m, 0.1, spread="noise"),
              lambda m: C.conditional_value_at_risk(m, 0.9, spread="noise")):
        assert f(m1)[0][0] == f(m2)[0][0]
    assert C.confidence_bound(m2, -2.0)[0][0] < C.confidence_bound(m1, -2.0)[0][0]


def test_supported_spread_is_the_closed_form_at_the_bound_of_g():
    """spread="supported": Ĵ ~ N(a, exp(μ ± zσ)), + for risk-averse, − for risk-seeking criteria."""
    a, c2, mu, s2 = 0.2, 0.3, -0.5, 0.8
    m = Moments(np.array([a]), np.array([c2]), np.array([mu]), np.array([s2]))
    z, sig = C.SUPPORT_Z, math.sqrt(s2)
    hi, lo = math.exp(0.5 * (mu + z * sig)), math.exp(0.5 * (mu - z * sig))
    assert C.confidence_bound(m, 2.0, spread="supported")[0][0] == pytest.approx(a + 2.0 * hi, rel=1e-13)
    assert C.confidence_bound(m, -2.0, spread="supported")[0][0] == pytest.approx(a - 2.0 * lo, rel=1e-13)
    for alpha, sd in ((0.9, hi), (0.2, lo)):
        q = a + sd * float(norm.ppf(alpha))
        assert C.value_at_risk(m, alpha, spread="supported")[0][0] == pytest.approx(q, rel=1e-10)
    u = float(norm.ppf(0.9))
    cvar = a + hi * math.exp(-0.5 * u * u) / math.sqrt(2 * math.pi) / 0.1
    assert C.conditional_value_at_risk(m, 0.9, spread="supported")[0][0] == pytest.approx(cvar, rel=1e-9)


def test_supported_spread_penalises_extrapolation_for_risk_seekers():
    """Same mean and log-noise mean: where g* is uncertain (far from data) a risk-seeking pick
    gains less under "supported" and more under "noise" / "total" — the latent c*² is ignored."""
    near = Moments(np.array([0.0]), np.array([0.01]), np.array([-1.0]), np.array([0.05]))
    far = Moments(np.array([0.0]), np.array([2.0]), np.array([-1.0]), np.array([2.0]))
    cb = C.confidence_bound
    assert cb(far, -2.0, spread="supported")[0][0] > cb(near, -2.0, spread="supported")[0][0]
    assert cb(far, -2.0, spread="noise")[0][0] < cb(near, -2.0, spread="noise")[0][0]
    assert cb(far, -2.0)[0][0] < cb(near, -2.0)[0][0]
    # risk-averse: uncertain spread is guarded against under every rule
    assert cb(far, 2.0, spread="supported")[0][0] > cb(near, 2.0, spread="supported")[0][0]


def test_incumbent_and_registry():
    m = Moments(np.array([0.0, 0.1, 0.5]), np.array([1.0, 0.01, 0.0]), np.full(3, -5.0), np.zeros(3))
    i, mu_best, s_best = C.incumbent(m)
    assert (i, mu_best) == (0, 0.0) and s_best == pytest.approx(math.sqrt(1.0 + math.exp(-5.0)))
    assert C.incumbent(m, kappa=2.0)[0] == 1
    assert set(C.CRITERIA) == {"ei", "pi", "cb", "eri", "var", "cvar", "gamma_approx", "sharpe", "mean"}
    example_args = {"mu_best": 0.0, "s_best": 1.0, "kappa": 1.0}
    for name, info in C.CRITERIA.items():
        assert info.name == name and info.sense in ("min", "max") and info.description
        values, grad = info.func(m, *(example_args[a] for a in info.args))
        assert values.shape == (3,) and grad is None


def test_bad_shapes_are_named():
    with pytest.raises(ValueError, match=r"Moments\.c2"):
        C.expected_improvement(Moments(np.zeros(3), np.zeros(2), np.zeros(3), np.zeros(3)), 0.0)
    with pytest.raises(ValueError, match=r"Moments\.ds2"):
        C.mean(Moments(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2),
                       np.zeros((2, 1)), None, None, np.zeros((2, 3))))


finite: dict[str, Any] = {"allow_nan": False, "allow_infinity": False}
moments_st = st.tuples(
    st.floats(-3, 3, **finite), st.floats(0, 4, **finite), st.floats(-6, 2, **finite), st.floats(0, 3, **finite),
).map(lambda t: Moments(np.array([t[0]]), np.array([t[1]]), np.array([t[2]]), np.array([t[3]]),
                        np.array([[1.0]]), np.array([[0.5]]), np.array([[-0.3]]), np.array([[0.2]])))
mu_best_st = st.floats(-3, 3, **finite)
xi_st = st.floats(0, 1, **finite)


@settings(max_examples=60, deadline=None)
@given(moments_st, mu_best_st, xi_st)
def test_ei_is_nonnegative_and_pi_a_probability(m, mu_best, xi):
    ei, dei = C.expected_improvement(m, mu_best, xi)
    pi, _ = C.probability_of_improvement(m, mu_best, xi)
    assert dei is not None
    assert np.all(ei >= 0.0) and np.all(np.isfinite(dei))
    assert np.all((pi >= 0.0) & (pi <= 1.0))


@settings(max_examples=60, deadline=None)
@given(moments_st, mu_best_st, st.floats(0, 3, **finite), xi_st)
def test_eri_at_kappa_zero_is_ei_exactly(m, mu_best, s_best, xi):
    ei, dei = C.expected_improvement(m, mu_best, xi)
    eri, deri = C.expected_risk_improvement(m, 0.0, mu_best, s_best, xi)
    np.testing.assert_array_equal(eri, ei)
    np.testing.assert_array_equal(deri, dei)


@settings(max_examples=60, deadline=None)
@given(moments_st, st.floats(-5, 5, **finite), st.floats(1e-3, 5, **finite))
def test_cb_increases_with_kappa(m, kappa, step):
    assert C.confidence_bound(m, kappa + step)[0][0] > C.confidence_bound(m, kappa)[0][0]


@settings(max_examples=60, deadline=None)
@given(moments_st.map(lambda m: Moments(m.a, m.c2, m.mu, np.zeros_like(m.s2))))
def test_gamma_tends_to_the_mean_as_kappa_vanishes(m):
    assert C.exponential_utility(m, 0.0)[0][0] == m.a[0]
    for kappa in (1e-4, -1e-4, 1e-7, -1e-7):
        gamma = C.exponential_utility(m, kappa)[0][0]
        approx = C.exponential_utility_approx(m, kappa)[0][0]
        # γ = E − κV/4 + O(κ²): the error shrinks with κ and γ → E.
        assert abs(gamma - approx) <= 1e3 * kappa**2 * (1.0 + m.var[0]) ** 3
        assert abs(gamma - m.a[0]) <= abs(kappa) * (m.var[0] + 1.0)


@settings(max_examples=60, deadline=None)
@given(st.floats(-3, 3, **finite), st.floats(0, 4, **finite), st.floats(-6, 2, **finite), mu_best_st, xi_st)
def test_gp_case_gauss_hermite_equals_closed_form(a, c2, log_noise, mu_best, xi):
    m = Moments(np.array([a, a]), np.array([c2, c2]), np.array([log_noise] * 2), np.array([0.0, 1e-30]))
    ei, _ = C.expected_improvement(m, mu_best, xi)  # σ*² not all 0: the 45-node rule runs
    s = math.sqrt(c2 + math.exp(log_noise))
    u = (mu_best - a + xi) / s
    closed = s * (u * norm.cdf(u) + norm.pdf(u))
    np.testing.assert_allclose(ei, [closed, closed], rtol=1e-10, atol=1e-300)
    pi, _ = C.probability_of_improvement(m, mu_best, xi)
    np.testing.assert_allclose(pi, [norm.cdf(u)] * 2, rtol=1e-10, atol=1e-300)
