"""GP (eqs. 2.11-2.16): exact gradients, predictions, robustness, state round trip."""

import math

import numpy as np
import pytest

from varisk_cli.errors import ModelError
from varisk_cli.models.gp import GP, gp_log_posterior
from varisk_cli.models.priors import LogNormalPrior

from helpers import ROBUST_CASES, robust_case


def _data(N=30, D=2, seed=0, noise=0.1):
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(N, D))
    y = np.sin(6 * X[:, 0]) + X[:, -1] + noise * rng.normal(size=N)
    return X, y


def _rel_err(a, b):
    return np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-3 * np.max(np.abs(b)) + 1e-12))


def test_log_posterior_gradient_matches_finite_differences():
    X, y = _data()
    z = (y - y.mean()) / y.std()
    priors = (LogNormalPrior(0.0, 3.0), LogNormalPrior(0.0, 3.0), LogNormalPrior(-2.0, 3.0))
    p = np.array([0.2, math.log(0.3), math.log(0.6), math.log(0.2)])
    _, g, _ = gp_log_posterior(p, X, z, priors)
    h = 1e-5
    fd = np.array(
        [
            (gp_log_posterior(p + h * e, X, z, priors)[0] - gp_log_posterior(p - h * e, X, z, priors)[0])
            / (2 * h)
            for e in np.eye(p.size)
        ]
    )
    assert _rel_err(g, fd) < 1e-5


def test_profiled_mean_is_the_likelihood_maximiser():
    X, y = _data()
    z = (y - y.mean()) / y.std() + 0.7
    p = np.array([0.0, math.log(0.3), math.log(0.5), math.log(0.2)])
    _, _, fac = gp_log_posterior(p, X, z, (None, None, None))
    L = fac["L"]
    Kinv = np.linalg.inv(L @ L.T)
    one = np.ones(len(z))
    assert np.isclose(fac["mean"], one @ Kinv @ z / (one @ Kinv @ one), rtol=1e-10)


def test_fit_predicts_and_recovers_noise():
    X, y = _data(N=60, noise=0.1)
    m = GP(restarts=3, random_state=0).fit(X, y)
    assert 0.06 < m.noise_sd_ < 0.16
    Xt = np.random.default_rng(5).uniform(size=(20, 2))
    mean, var = m.predict(Xt)
    truth = np.sin(6 * Xt[:, 0]) + Xt[:, 1]
    assert np.sqrt(np.mean((mean - truth) ** 2)) < 0.1
    assert np.all(var > m.noise_sd_**2 * 0.99)
    mo = m.moments(Xt)
    assert np.allclose(mo.mu, math.log(m.noise_sd_**2)) and np.all(mo.s2 == 0)


def test_moments_input_gradients_match_finite_differences():
    X, y = _data(N=25)
    m = GP(restarts=2, random_state=1).fit(X, 1e3 * y + 5.0)
    Xs = np.random.default_rng(3).uniform(size=(5, 2))
    mo = m.moments(Xs, grad=True)
    h = 1e-6
    assert mo.da is not None and mo.dc2 is not None
    for d in range(2):
        e = np.zeros(2)
        e[d] = h
        up, dn = m.moments(Xs + e), m.moments(Xs - e)
        assert _rel_err(mo.da[:, d], (up.a - dn.a) / (2 * h)) < 1e-5
        assert _rel_err(mo.dc2[:, d], (up.c2 - dn.c2) / (2 * h)) < 1e-5
    assert np.all(mo.dmu == 0) and np.all(mo.ds2 == 0)


def test_state_round_trip_gives_identical_moments():
    X, y = _data()
    m = GP(restarts=2, random_state=0).fit(X, y)
    st = m.state()
    assert all(isinstance(v, (np.ndarray, float, int, str)) for v in st.values())
    m2 = GP.from_state(st)
    Xs = np.random.default_rng(1).uniform(size=(10, 2))
    a, b = m.moments(Xs, grad=True), m2.moments(Xs, grad=True)
    for f in ("a", "c2", "mu", "s2", "da", "dc2"):
        assert np.allclose(getattr(a, f), getattr(b, f), rtol=1e-12, atol=1e-12)


def test_warm_start_only_runs_one_solve_and_is_deterministic():
    X, y = _data(N=40)
    first = GP(restarts=2, random_state=0).fit(X[:30], y[:30])
    warm = GP(restarts=0).fit(X, y, warm_start=first.state())
    assert warm.n_restarts_run_ == 1
    assert np.isfinite(warm.log_posterior_)
    again = GP(restarts=2, random_state=np.random.default_rng(4)).fit(X, y)
    same = GP(restarts=2, random_state=np.random.default_rng(4)).fit(X, y)
    assert again.log_posterior_ == same.log_posterior_


@pytest.mark.parametrize("case", ROBUST_CASES)
def test_robust_fits_give_finite_predictions(case):
    rng = np.random.default_rng(0)
    X, y = _data(N=12)
    X, y = robust_case(case, X, y, rng)
    m = GP(restarts=2, random_state=0).fit(X, y)
    mean, var = m.predict(rng.uniform(size=(5, X.shape[1])))
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var > 0)
    if case == "constant":
        assert np.allclose(mean, 3.0)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_costs_raise_model_error(bad):
    X, y = _data(N=5)
    y[2] = bad
    with pytest.raises(ModelError, match="NaN or inf"):
        GP(restarts=1).fit(X, y)


def test_empty_data_raises_model_error():
    with pytest.raises(ModelError):
        GP().fit(np.zeros((0, 2)), np.zeros(0))


def test_make_model_and_model_from_state_dispatch_on_kind():
    from varisk_cli.models import VHGP, make_model, model_from_state

    X, y = _data(N=15)
    gp = make_model("gp", restarts=1, random_state=0)
    vh = make_model("vhgp", restarts=1, random_state=0)
    assert isinstance(gp, GP) and isinstance(vh, VHGP)
    for model in (gp.fit(X, y), vh.fit(X, y)):
        again = model_from_state(model.state())
        assert type(again) is type(model)
        assert np.array_equal(again.predict(X)[1], model.predict(X)[1])
    with pytest.raises(ModelError, match="unknown model kind"):
        make_model("sparse")
    with pytest.raises(ModelError, match="unknown model kind"):
        model_from_state({"kind": "nope"})


@pytest.mark.parametrize("optimizer", ["mma", "slsqp"])
def test_nlopt_optimizers_reach_the_lbfgsb_optimum(optimizer: str) -> None:
    rng = np.random.default_rng(5)
    X = rng.uniform(size=(25, 2))
    y = np.sin(4 * X[:, 0]) + X[:, 1] + 0.05 * rng.standard_normal(25)
    ref = GP(restarts=3, random_state=1).fit(X, y)
    alt = GP(restarts=3, random_state=1, optimizer=optimizer).fit(X, y)
    assert np.isfinite(alt.log_posterior_)
    assert alt.log_posterior_ >= ref.log_posterior_ - 0.05 * abs(ref.log_posterior_)
    assert GP.from_state(alt.state()).optimizer == optimizer


def test_unknown_optimizer_is_rejected() -> None:
    with pytest.raises(ModelError, match="optimizer"):
        GP(optimizer="bfgs")
