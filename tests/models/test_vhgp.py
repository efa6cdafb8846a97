"""VHGP (eqs. 4.5-4.10, 4.40): exact gradients, agreement with the GP, heteroscedastic recovery,
robustness, warm starts and the state round trip."""

import math
from typing import Any

import numpy as np
import pytest

from varisk_cli.errors import ModelError
from varisk_cli.models.gp import GP
from varisk_cli.models.vhgp import VHGP, vhgp_bound, vhgp_bound_reference

from helpers import ROBUST_CASES, robust_case


def _rel_err(a, b):
    return np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-3 * np.max(np.abs(b)) + 1e-12))


def _two_minima(N=80, seed=3):
    """cos(4πx): equal-mean minima at x = 0.25 (noise sd 0.05) and x = 0.75 (noise sd 0.6)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(size=N)
    log_sd = math.log(0.05) + math.log(0.6 / 0.05) / (1.0 + np.exp(-(x - 0.5) / 0.03))
    return x[:, None], np.cos(4 * np.pi * x) + np.exp(log_sd) * rng.normal(size=N)


@pytest.mark.parametrize("seed", [0, 1])
def test_bound_gradient_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    N, D = 12, 2
    X = rng.uniform(size=(N, D))
    z = rng.normal(size=N)
    priors = VHGP()._priors()
    p = np.concatenate(
        [rng.normal(-0.5, 0.7, N), [0.1], np.log([0.3, 0.5]), [-0.2], np.log([0.4, 0.6]), [-1.0]]
    )
    _, g, _ = vhgp_bound(p, X, z, priors)
    h = 1e-5
    fd = np.array(
        [
            (vhgp_bound(p + h * e, X, z, priors, 0.0)[0] - vhgp_bound(p - h * e, X, z, priors, 0.0)[0])
            / (2 * h)
            for e in np.eye(p.size)
        ]
    )
    assert _rel_err(g, fd) < 1e-5


@pytest.mark.parametrize("spread", ["moderate", "box_ends"])
def test_fast_bound_matches_the_reference_form(spread):
    """The B⁻¹ form of `vhgp_bound` equals `vhgp_bound_reference` (Σ and C built explicitly): value,
    gradient and the factors the predictions use, with log λ anywhere up to both box ends."""
    from varisk_cli.models.vhgp import LOG_LAMBDA_BOUNDS

    rng = np.random.default_rng(7)
    N, D = 40, 3
    X = rng.uniform(size=(N, D))
    z = rng.normal(size=N)
    if spread == "moderate":
        log_lam = rng.normal(-0.5, 1.0, N)
    else:
        log_lam = rng.choice(np.array(LOG_LAMBDA_BOUNDS), N) + rng.normal(0.0, 0.01, N)
        log_lam = np.clip(log_lam, *LOG_LAMBDA_BOUNDS)
    p = np.concatenate([log_lam, [0.2], np.log([0.3, 0.5, 0.8]), [-0.3], np.log([0.4, 0.6, 0.2]), [-1.5]])
    full = VHGP()._priors()
    for priors in (full, (None, full[1], None, full[3], None)):  # some flat: `_prior_terms` skips them
        v, g, fac = vhgp_bound(p, X, z, priors)
        v0, g0, fac0 = vhgp_bound_reference(p, X, z, priors)
        assert np.isclose(v, v0, rtol=1e-12, atol=1e-9)
        assert np.max(np.abs(g - g0)) < 1e-9 * max(1.0, float(np.max(np.abs(g0))))
    assert np.isclose(v, v0, rtol=1e-12, atol=1e-9)
    assert np.max(np.abs(g - g0)) < 1e-9 * max(1.0, float(np.max(np.abs(g0))))
    for key in ("LA", "alpha", "LB", "wr"):
        assert np.allclose(fac[key], fac0[key], rtol=1e-10, atol=1e-12), key


def test_bound_matches_its_definition_with_explicit_inverses():
    """F of eq. 4.5 written with μ, Σ of eqs. 4.6-4.7 and the Gaussian KL, against the fast form."""
    rng = np.random.default_rng(2)
    N = 8
    X = rng.uniform(size=(N, 1))
    z = rng.normal(size=N)
    lam = np.exp(rng.normal(-0.5, 0.5, N))
    p = np.concatenate([np.log(lam), [0.0], [math.log(0.4)], [math.log(0.7)], [math.log(0.5)], [-1.5]])
    F = vhgp_bound(p, X, z, (None,) * 5, 0.0)[2]["F"]
    from varisk_cli.models.kernels import se

    Kf = se(X, None, 0.0, np.array([math.log(0.4)]))
    Kg = se(X, None, math.log(0.7), np.array([math.log(0.5)])) + 1e-12 * np.eye(N)
    mu = Kg @ (lam - 0.5) + -1.5
    Sigma = np.linalg.inv(np.linalg.inv(Kg) + np.diag(lam))
    from varisk_cli.models.vhgp import R_FLOOR

    A = Kf + np.diag(R_FLOOR + np.exp(mu - np.diag(Sigma) / 2))
    loglik = -0.5 * z @ np.linalg.solve(A, z) - 0.5 * np.linalg.slogdet(A)[1] - N / 2 * math.log(2 * math.pi)
    d = mu + 1.5
    Kinv = np.linalg.inv(Kg)
    kl = 0.5 * (
        np.trace(Kinv @ Sigma) + d @ Kinv @ d - N + np.linalg.slogdet(Kg)[1] - np.linalg.slogdet(Sigma)[1]
    )
    assert np.isclose(F, loglik - 0.25 * np.trace(Sigma) - kl, rtol=1e-6)


def test_moments_input_gradients_match_finite_differences():
    X, y = _two_minima(N=40)
    m = VHGP(restarts=1, random_state=0).fit(X, 10 * y + 3)
    Xs = np.array([[0.13], [0.31], [0.62], [0.9]])
    mo = m.moments(Xs, grad=True)
    h = 1e-6
    up, dn = m.moments(Xs + h), m.moments(Xs - h)
    for name in ("a", "c2", "mu", "s2"):
        fd = (getattr(up, name) - getattr(dn, name)) / (2 * h)
        assert _rel_err(getattr(mo, "d" + name)[:, 0], fd) < 1e-5, name


def test_small_constant_noise_predicts_as_the_gp():
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(40, 2))
    y = np.sin(5 * X[:, 0]) + np.cos(3 * X[:, 1]) + 0.05 * rng.normal(size=40)
    gp = GP(restarts=3, random_state=0).fit(X, y)
    vh = VHGP(restarts=3, random_state=0).fit(X, y)
    Xs = rng.uniform(size=(30, 2))
    gm, gv = gp.predict(Xs)
    vm, vv = vh.predict(Xs)
    assert np.max(np.abs(gm - vm)) < 0.1 * np.std(y)
    assert np.allclose(np.sqrt(vv), np.sqrt(gv), rtol=0.3)
    assert np.allclose(np.sqrt(vh.moments(Xs).noise_var), gp.noise_sd_, rtol=0.3)


def test_recovers_low_and_high_noise_at_equal_mean_minima():
    X, y = _two_minima()
    vh = VHGP(restarts=2, random_state=0).fit(X, y)
    noise_sd = np.sqrt(vh.moments(np.array([[0.25], [0.75]])).noise_var)
    assert abs(noise_sd[0] - 0.05) < 0.3 * 0.05
    assert abs(noise_sd[1] - 0.6) < 0.3 * 0.6
    gp = GP(restarts=2, random_state=0).fit(X, y)
    gp_noise = np.sqrt(gp.moments(np.array([[0.25], [0.75]])).noise_var)
    assert gp_noise[0] == gp_noise[1]


def test_state_round_trip_gives_identical_moments():
    X, y = _two_minima(N=30)
    m = VHGP(restarts=1, random_state=0).fit(X, y)
    st = m.state()
    assert all(isinstance(v, (np.ndarray, float, int, str)) for v in st.values())
    m2 = VHGP.from_state(st)
    Xs = np.linspace(0, 1, 11)[:, None]
    a, b = m.moments(Xs, grad=True), m2.moments(Xs, grad=True)
    for f in ("a", "c2", "mu", "s2", "da", "dc2", "dmu", "ds2"):
        assert np.allclose(getattr(a, f), getattr(b, f), rtol=1e-12, atol=1e-12), f
    assert m2.bound_ == m.bound_


def test_warm_start_reuses_lambda_and_runs_without_random_restarts():
    X, y = _two_minima(N=50)
    first = VHGP(restarts=1, random_state=0).fit(X[:40], y[:40])
    x0 = VHGP._warm_params(first.state(), X, first.std_)
    assert np.array_equal(x0[:40], first.log_lambda_)
    assert np.allclose(x0[40:50], math.log(0.5))
    warm = VHGP(restarts=5).fit(X, y, warm_start=first.state())
    # the warm start and, at N <= restart_subset, the three informed starts; no random restarts
    assert warm.n_restarts_run_ == 4
    assert VHGP(restarts=5, restart_subset=20).fit(X, y, warm_start=first.state()).n_restarts_run_ == 1
    assert warm.objective_ >= VHGP(restarts=0).fit(X, y).objective_ - 1.0


def test_restarts_on_subsets_for_large_data(monkeypatch: pytest.MonkeyPatch) -> None:
    import varisk_cli.models.vhgp as vhgp_module
    from varisk_cli.models.vhgp import FIXED_POINT_ITERS

    rng = np.random.default_rng(0)
    X = rng.uniform(size=(60, 1))
    y = np.sin(6 * X[:, 0]) + 0.1 * rng.normal(size=60)
    sizes: list[int] = []

    def counting(params: np.ndarray, X_: np.ndarray, *args: Any, **kwargs: Any) -> Any:
        sizes.append(X_.shape[0])
        return vhgp_bound(params, X_, *args, **kwargs)

    monkeypatch.setattr(vhgp_module, "vhgp_bound", counting)
    m = VHGP(restarts=2, restart_subset=20, random_state=0).fit(X, y)
    # three informed starts, the default and two random ones screened on one subset of 20 points,
    # the best of them solved there, again on round(√(20·60)) = 35 points (N ≥ 2.5 × 20), then the
    # winner alone on all the data
    assert m.n_restarts_run_ == 9
    assert set(sizes) == {20, 35, 60}
    # all-data evaluations: the fixed-point steps, one solve (≤ max_evals) and the final factorisation
    assert sizes.count(60) <= 1 + FIXED_POINT_ITERS + m.max_evals + 1
    assert sizes.index(35) > len(sizes) // 2  # none before the screens
    assert sizes.index(60) > sizes.index(35) and 35 not in sizes[sizes.index(60):]
    assert np.all(np.isfinite(m.predict(X)[1]))
    # below 2.5 × restart_subset the subset optimum goes straight to all the data
    sizes.clear()
    short = VHGP(restarts=2, restart_subset=20, random_state=0).fit(X[:45], y[:45])
    assert set(sizes) == {20, 45} and short.n_restarts_run_ == 8


def _continuation_data(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(120, 2))
    return X, np.sin(6 * X[:, 0]) + X[:, 1] + np.exp(-3 + 2.5 * X[:, 0]) * rng.normal(size=120)


@pytest.mark.parametrize("seed", [0, 2, 5])
def test_continuation_never_ends_below_the_direct_full_data_solve(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 25: the subset optimum solved on √(mN) points before all N, with a 40-pair L-BFGS-B
    memory and restarts of the full-data solve, against the schedule before it (straight to all N,
    memory 10, no restarts) on fixed data: never a lower bound."""
    import varisk_cli.models.vhgp as vhgp_module

    X, y = _continuation_data(seed)
    kw: dict[str, Any] = dict(restarts=3, restart_subset=24, random_state=0)
    new = VHGP(**kw).fit(X, y)
    monkeypatch.setattr(vhgp_module, "CONTINUATION_RATIO", math.inf)
    monkeypatch.setattr(vhgp_module, "LARGE_MAXCOR", 10)
    monkeypatch.setattr(vhgp_module, "FULL_RESTARTS", 0)
    direct = VHGP(**kw).fit(X, y)
    assert new.n_restarts_run_ == direct.n_restarts_run_ + 1
    assert new.objective_ >= direct.objective_ - 1e-6


def test_full_data_solve_is_restarted_within_its_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 25: L-BFGS-B's relative-reduction test can end the full-data solve on a flat stretch
    (0.35-0.86 nats short on two of the optimum generator's N = 300-500 problems), so it is restarted
    from its end point at a tenth of the tolerance, a few evaluations at a time, while a restart gains."""
    import varisk_cli.models.vhgp as vhgp_module

    X, y = _continuation_data(0)
    calls: list[tuple[int, float, int]] = []
    solve = VHGP._solve_counted

    def recording(self: VHGP, x0: np.ndarray, X_: np.ndarray, *args: Any) -> Any:
        out = solve(self, x0, X_, *args)
        if X_.shape[0] == X.shape[0]:
            calls.append((args[1], args[2], out[2]))  # (max_evals, ftol_rel, evaluations used)
        return out

    monkeypatch.setattr(VHGP, "_solve_counted", recording)
    m = VHGP(restarts=3, restart_subset=24, random_state=0).fit(X, y)
    assert 2 <= len(calls) <= 1 + vhgp_module.FULL_RESTARTS
    budget, ftol, _ = calls[0]
    for k, (max_evals, ftol_k, _) in enumerate(calls[1:], start=1):
        assert max_evals == min(vhgp_module.RESTART_EVALS, budget - sum(c[2] for c in calls[:k]))
        assert ftol_k == pytest.approx(ftol * vhgp_module.RESTART_FTOL)
    # seven screened starts, the best solved, the continuation, the full-data solve with its restarts
    assert m.n_restarts_run_ == 10


def test_polish_solves_the_capped_winner_to_convergence():
    """On large data a cold fit's one all-data solve runs to ``max_evals`` (``polish``, default) or
    stops at ``refine_evals`` (issue 13's N = 200 misses were capped solves): never lower, here higher."""
    rng = np.random.default_rng(1)
    X = rng.uniform(size=(60, 2))
    y = np.sin(6 * X[:, 0]) + X[:, 1] + np.exp(-2 + 2 * X[:, 1]) * rng.normal(size=60)
    kw: dict[str, Any] = dict(restarts=2, restart_subset=20, refine_evals=5, random_state=0)
    capped = VHGP(polish=False, **kw).fit(X, y)
    polished = VHGP(**kw).fit(X, y)
    assert polished.objective_ > capped.objective_ + 1e-3
    assert polished.n_restarts_run_ == capped.n_restarts_run_
    # a warm refit stays cheap: no polish there
    warm = VHGP(**kw).fit(X, y, warm_start=polished.state())
    assert warm.n_restarts_run_ == VHGP(polish=False, **kw).fit(X, y, warm_start=polished.state()).n_restarts_run_


@pytest.mark.parametrize("case", ROBUST_CASES)
def test_robust_fits_give_finite_predictions(case):
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(12, 2))
    y = np.sin(6 * X[:, 0]) + X[:, 1] + 0.1 * rng.normal(size=12)
    X, y = robust_case(case, X, y, rng)
    m = VHGP(restarts=1, random_state=0).fit(X, y)
    Xs = rng.uniform(size=(5, X.shape[1]))
    mo = m.moments(Xs, grad=True)
    for name in ("a", "c2", "mu", "s2", "da", "dc2", "dmu", "ds2"):
        assert np.all(np.isfinite(getattr(mo, name))), name
    assert np.all(mo.var > 0)
    if case == "constant":
        assert np.allclose(mo.a, 3.0)
    if case in ("tiny", "huge"):
        scale = 1e-6 if case == "tiny" else 1e8
        ref = VHGP(restarts=1, random_state=0).fit(X, y / scale).moments(Xs)
        assert np.allclose(mo.a / scale, ref.a, rtol=1e-4)
        assert np.allclose(mo.var / scale**2, ref.var, rtol=1e-3)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_costs_raise_model_error(bad):
    X, y = _two_minima(N=6)
    y[1] = bad
    with pytest.raises(ModelError, match="NaN or inf"):
        VHGP(restarts=1).fit(X, y)


def test_vhgp_with_nlopt_slsqp_fits() -> None:
    rng = np.random.default_rng(2)
    X = rng.uniform(size=(30, 1))
    y = np.cos(5 * X[:, 0]) + (0.05 + 0.3 * X[:, 0]) * rng.standard_normal(30)
    ref = VHGP(restarts=2, random_state=0).fit(X, y)
    alt = VHGP(restarts=2, random_state=0, optimizer="slsqp").fit(X, y)
    assert np.isfinite(alt.bound_)
    assert alt.bound_ >= ref.bound_ - 0.1 * abs(ref.bound_)
    assert np.all(np.isfinite(alt.predict(X)[1]))


def _repeated_costs():
    """Issue 13's repro: three θ, each evaluated 10 times with identical costs (zero noise)."""
    T = np.random.default_rng(0).uniform(size=(3, 2))
    return T, np.repeat(T, 10, 0), np.repeat([4.8, 6.3, 5.3], 10)


def test_repeated_identical_costs_predict_the_data_means():
    T, X, y = _repeated_costs()
    for seed in (0, 2):
        m = VHGP(random_state=seed).fit(X, y)
        mean, var = m.predict(T)
        assert np.allclose(mean, [4.8, 6.3, 5.3], atol=1e-3), mean
        assert np.all(np.isfinite(var)) and np.all(var > 0)
        # the noise floor holds every r_i ≥ R_FLOOR (standardised), so zᵀA⁻¹z is a true quadratic form
        z = m.std_.transform(y)
        assert float(z @ m.alpha_) >= 0.0


def test_near_zero_noise_bound_matches_a_direct_solve():
    """At the fitted optimum of the repro, the bound's data term equals a dense LU solve (no blow-up
    of an explicit inverse at condition numbers of 1e17+)."""
    from varisk_cli.models.kernels import se
    from varisk_cli.models.vhgp import R_FLOOR, _slices

    _, X, y = _repeated_costs()
    m = VHGP(random_state=2).fit(X, y)
    z = m.std_.transform(y)
    N, D = X.shape
    sl = _slices(N, D)
    p = m.params_
    Kf = se(X, None, float(p[sl["log_sf"]][0]), p[sl["log_ls_f"]])
    Kg = se(X, None, float(p[sl["log_sg"]][0]), p[sl["log_ls_g"]])
    lam = np.exp(p[sl["log_lambda"]])
    Sigma = Kg - Kg @ np.linalg.solve(Kg + np.diag(1.0 / lam), Kg)
    r = R_FLOOR + np.exp(Kg @ (lam - 0.5) + float(p[sl["mu0"]][0]) - 0.5 * np.diag(Sigma))
    A = Kf + np.diag(r)
    assert np.linalg.cond(A) < 1e12
    assert np.isclose(z @ np.linalg.solve(A, z), z @ m.alpha_, rtol=1e-6)


@pytest.mark.parametrize("where", ["floor", "guard"])
def test_bound_gradient_matches_finite_differences_at_the_extremes(where):
    """Value and gradient agree where the noise floor dominates (log r ≪ log R_FLOOR) and where the
    overflow guard holds log r at LOG_R_MAX (the old hard clip made them disagree there)."""
    rng = np.random.default_rng(4)
    N, D = 10, 1
    X = rng.uniform(size=(N, D))
    z = np.sin(5 * X[:, 0])
    z = (z - z.mean()) / z.std()
    priors = VHGP()._priors()
    if where == "floor":  # e^{μ0} ≈ R_FLOOR: ∂r/∂ log r = e^{log r} is about half of r there
        p = np.concatenate([np.full(N, math.log(0.5)), [-2.0], [math.log(0.3)], [-1.0], [math.log(0.5)],
                            [-13.8]])
    else:
        p = np.concatenate([np.full(N, 7.5), [0.0], [math.log(0.3)], [0.5], [math.log(5.0)], [4.0]])
        from varisk_cli.models.kernels import se
        from varisk_cli.models.vhgp import LOG_R_MAX

        Kg = se(X, None, 0.5, np.array([math.log(5.0)]))
        assert np.all(Kg @ (np.exp(p[:N]) - 0.5) + 4.0 - 1.0 > LOG_R_MAX + 1.0)
    _, g, _ = vhgp_bound(p, X, z, priors)
    h = 1e-5
    fd = np.array([(vhgp_bound(p + h * e, X, z, priors, 0.0)[0] - vhgp_bound(p - h * e, X, z, priors, 0.0)[0])
                   / (2 * h) for e in np.eye(p.size)])
    assert np.max(np.abs(g - fd)) < 1e-6 * max(1.0, float(np.max(np.abs(fd))))


@pytest.mark.parametrize("kind", ["constant", "single"])
def test_degenerate_costs_warn_and_give_finite_non_tiny_sd(kind):
    from varisk_cli.models._numerics import ModelWarning

    rng = np.random.default_rng(0)
    X = rng.uniform(size=(8, 2)) if kind == "constant" else rng.uniform(size=(1, 2))
    y = np.full(X.shape[0], 3.0)
    for model in (VHGP(random_state=0), GP(random_state=0)):
        with pytest.warns(ModelWarning, match="cannot be learnt"):
            model.fit(X, y)
        mean, var = model.predict(np.vstack([X, rng.uniform(size=(3, 2))]))
        assert np.allclose(mean, 3.0)
        assert np.all(np.isfinite(var)) and np.all(np.sqrt(var) > 0.05)


def test_fit_without_a_seed_is_reproducible():
    X, y = _two_minima(N=25)
    a = VHGP(restarts=3).fit(X, y)
    b = VHGP(restarts=3).fit(X, y)
    assert a.objective_ == b.objective_
    assert np.array_equal(a.params_, b.params_)
