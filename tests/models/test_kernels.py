"""SE kernel (eq. 2.11): contracted gradients against full Jacobians and finite differences."""

import numpy as np

from varisk_cli.models.kernels import (
    se,
    se_hyper_jacobian,
    se_input_grad,
    se_input_jacobian,
    se_trace_grad,
)


def _setup(seed=0, N=7, D=3):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(N, D))
    log_ls = rng.normal(-0.5, 0.3, D)
    return rng, X, 0.3, log_ls


def test_kernel_matches_formula_and_is_symmetric():
    _, X, log_sf, log_ls = _setup()
    K = se(X, None, log_sf, log_ls)
    ls = np.exp(log_ls)
    i, j = 1, 4
    expect = np.exp(2 * log_sf) * np.exp(-0.5 * np.sum(((X[i] - X[j]) / ls) ** 2))
    assert np.isclose(K[i, j], expect, rtol=1e-14)
    assert np.array_equal(K, K.T)
    assert np.allclose(np.diag(K), np.exp(2 * log_sf))
    assert np.allclose(se(X, X, log_sf, log_ls), K, rtol=1e-14)


def test_hyper_jacobian_matches_finite_differences():
    _, X, log_sf, log_ls = _setup()
    J = se_hyper_jacobian(X, log_sf, log_ls)
    p = np.concatenate([[log_sf], log_ls])
    h = 1e-6
    for k in range(p.size):
        pp, pm = p.copy(), p.copy()
        pp[k] += h
        pm[k] -= h
        fd = (se(X, None, pp[0], pp[1:]) - se(X, None, pm[0], pm[1:])) / (2 * h)
        assert np.allclose(J[k], fd, rtol=1e-6, atol=1e-9)


def test_trace_grad_equals_full_jacobian_contraction():
    rng, X, log_sf, log_ls = _setup()
    G = rng.normal(size=(7, 7))
    G = G + G.T
    K = se(X, None, log_sf, log_ls)
    g_sf, g_ls = se_trace_grad(X, K, G, log_ls)
    J = se_hyper_jacobian(X, log_sf, log_ls)
    ref = np.einsum("ij,kij->k", G, J)
    assert np.allclose(np.concatenate([[g_sf], g_ls]), ref, rtol=1e-10)


def test_input_grad_matches_jacobian_and_finite_differences():
    rng, X, log_sf, log_ls = _setup()
    Xs = rng.uniform(size=(4, 3))
    Ks = se(Xs, X, log_sf, log_ls)
    J = se_input_jacobian(Xs, X, log_sf, log_ls)
    h = 1e-6
    for d in range(3):
        e = np.zeros(3)
        e[d] = h
        fd = (se(Xs + e, X, log_sf, log_ls) - se(Xs - e, X, log_sf, log_ls)) / (2 * h)
        assert np.allclose(J[:, :, d], fd, rtol=1e-6, atol=1e-10)
    w = rng.normal(size=7)
    assert np.allclose(se_input_grad(Xs, X, Ks, w, log_ls), np.einsum("i,mid->md", w, J), rtol=1e-12)
    W = rng.normal(size=(4, 7))
    assert np.allclose(se_input_grad(Xs, X, Ks, W, log_ls), np.einsum("mi,mid->md", W, J), rtol=1e-12)
