"""Offline selection: reweighting (eq. 5.17), snapshot rebuild, Alg. 4 locality, user errors."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from varisk_cli.algorithms.base import History
from varisk_cli.errors import UserError
from varisk_cli.policies.scalar import Scalar
from varisk_cli.selection import refit_or_rebuild, reselect, reweighted_cost

GP = {"kind": "gp", "restarts": 2}


def history(theta: np.ndarray, terms: np.ndarray, weights: np.ndarray) -> History:
    n = theta.shape[0]
    return History(theta, terms @ weights, terms, ("near", "far"), np.zeros(n, bool), np.zeros(n, int),
                   [{} for _ in range(n)])


@pytest.fixture
def two_terms():
    rng = np.random.default_rng(0)
    x = np.linspace(0.0, 1.0, 25)[:, None]
    near = (x[:, 0] - 0.2) ** 2 + 0.005 * rng.standard_normal(25)
    far = (x[:, 0] - 0.8) ** 2 + 0.005 * rng.standard_normal(25)
    return Scalar({"x": (0.0, 1.0)}), history(x, np.c_[near, far], np.array([1.0, 0.01]))


def test_reweighting_moves_the_choice(two_terms):
    policy, hist = two_terms
    rng = np.random.default_rng(1)
    (base,) = reselect(hist, policy, model_settings=GP, snapshot=None, kappas=[0.0], starts=4, rng=rng)
    (rew,) = reselect(hist, policy, model_settings=GP, snapshot=None, kappas=[0.0], starts=4,
                      weights={"near": 0.01, "far": 1.0}, rng=rng)
    assert abs(base.theta[0] - 0.2) < 0.1 and abs(rew.theta[0] - 0.8) < 0.1
    assert rew.weights == {"near": 0.01, "far": 1.0} and rew.n_data == 25
    np.testing.assert_allclose(reweighted_cost(hist, {"far": 2.0}), 2.0 * hist.terms[:, 1])
    with pytest.raises(UserError, match="no cost term"):
        reweighted_cost(hist, {"energy": 1.0})


def test_snapshot_rebuilt_only_for_its_data(two_terms):
    policy, hist = two_terms
    model = refit_or_rebuild(hist, policy, GP, rng=np.random.default_rng(0))
    state = model.state()
    again = refit_or_rebuild(hist, policy, GP, state, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(again.lengthscales_, model.lengthscales_)
    fewer = History(hist.theta[:-1], hist.cost[:-1], hist.terms[:-1], hist.term_names, hist.failed[:-1],
                    hist.phase[:-1], hist.info[:-1])
    refit = refit_or_rebuild(fewer, policy, GP, state, rng=np.random.default_rng(5))
    assert refit.state()["X"].shape[0] == 24


def test_local_selection_stays_in_the_ball():
    rng = np.random.default_rng(2)
    policy = Scalar({"a": (0.0, 10.0), "b": (-1.0, 1.0)})
    theta = policy.sample(rng, 40)
    u = (theta - policy.lower) / (policy.upper - policy.lower)
    cost = np.sum((u - 0.9) ** 2, axis=1) + 0.01 * rng.standard_normal(40)
    hist = history(theta, np.c_[cost, np.zeros(40)], np.array([1.0, 0.0]))
    center = np.array([3.0, -0.2])
    sels = reselect(hist, policy, model_settings=GP, snapshot=None, kappas=[-1.0, 1.0], local=True,
                    center=center, radius=0.3, starts=4, rng=rng, min_neighbors=4)
    assert [s.kappa for s in sels] == [-1.0, 1.0]
    for s in sels:
        d = np.linalg.norm((s.theta - center) / (policy.upper - policy.lower))
        assert d <= 0.3 + 1e-6 and s.local and s.radius == 0.3
        assert 4 <= s.n_data < 40
    (glob,) = reselect(hist, policy, model_settings=GP, snapshot=None, kappas=[0.0], starts=4, rng=rng)
    assert np.linalg.norm((glob.theta - policy.lower) / (policy.upper - policy.lower) - 0.9) < 0.2


def test_user_errors(two_terms):
    policy, hist = two_terms
    rng = np.random.default_rng(0)
    kw: dict[str, Any] = {"model_settings": GP, "snapshot": None, "rng": rng, "starts": 2}
    with pytest.raises(UserError, match="radius"):
        reselect(hist, policy, kappas=[0.0], local=True, center=np.array([0.5]), radius=0.01, **kw)
    # widened, the same request uses the 5th-nearest trial's distance
    (s,) = reselect(hist, policy, kappas=[0.0], local=True, center=np.array([0.5]), radius=0.01, widen=True, **kw)
    u = (hist.theta - policy.lower) / (policy.upper - policy.lower)
    fifth = np.sort(np.linalg.norm(u - (0.5 - policy.lower) / (policy.upper - policy.lower), axis=1))[4]
    assert s.radius == pytest.approx(fifth, rel=1e-6) and s.n_data >= 5
    with pytest.raises(UserError, match="unknown criterion"):
        reselect(hist, policy, kappas=[0.0], criterion="nope", **kw)
    with pytest.raises(UserError, match="needs a risk factor"):
        reselect(hist, policy, kappas=[], criterion="cb", **kw)
    tiny = History(hist.theta[:1], hist.cost[:1], hist.terms[:1], hist.term_names, hist.failed[:1],
                   hist.phase[:1], hist.info[:1])
    with pytest.raises(UserError, match="finite cost"):
        reselect(tiny, policy, kappas=[0.0], **kw)
    (one,) = reselect(hist, policy, kappas=[1.0, 2.0], criterion="mean", **kw)
    assert np.isnan(one.kappa) and one.label == "mean"


def test_bad_model_settings_are_user_errors(two_terms):
    policy, hist = two_terms
    with pytest.raises(UserError, match=r"algorithm\.model"):
        reselect(hist, policy, model_settings={"kind": "gp", "restart": 2}, snapshot=None, kappas=[0.0],
                 rng=np.random.default_rng(0))
    (sel,) = reselect(hist, policy, model_settings={"kind": "gp", "restarts": 1, "log_ls_prior": [0.0, 2.0]},
                      snapshot=None, kappas=[0.0], starts=2, rng=np.random.default_rng(0))
    assert policy.violation(sel.theta) == ""


def test_local_reselect_defaults_to_the_updated_rssgd_policy(tmp_path):
    """Alg. 4 around RSSGD's learned policy: the run's final (updated) policy, not the last trial's
    pre-update centre (issue 13, item 6)."""
    import numpy as np

    from varisk_cli.config import load_config
    from varisk_cli.offline import final_rssgd_policy, reselect_run
    from varisk_cli.runner import execute
    from varisk_cli.store.run import RunStore

    from helpers import write_config

    cfg_path = write_config(tmp_path, task={"name": "synthetic_local"},
                            algorithm={"name": "rssgd", "model": {"kind": "gp", "restarts": 1}, "eta": 0.5,
                                       "sigma": 0.075, "kappa": 2.0, "theta0": [0.9],
                                       "phases": [{"criterion": "rssgd", "trials": 8}]})
    run_dir = tmp_path / "results" / "t"
    execute(load_config(cfg_path), run_dir)
    store = RunStore.open(run_dir)
    final = final_rssgd_policy(store)
    last_centre = np.asarray(store.history().info[-1]["center"], dtype=float)
    assert final is not None and not np.allclose(final, last_centre)
    sid = reselect_run(store, kappas=[0.0], local=True, radius=0.5)
    assert np.allclose(store.selection(sid)["center"], final)


def test_selections_carry_the_models_mean_share(two_terms):
    """A structured fit's share is near 1; a GP whose signal is pinned at 1e-3 of the data's sd calls
    the trend noise (share < FLAT_MEAN), and the selection says so."""
    from varisk_cli.models.check import FLAT_MEAN

    policy, hist = two_terms
    rng = np.random.default_rng(3)
    (good,) = reselect(hist, policy, model_settings=GP, snapshot=None, kappas=[0.0], starts=4, rng=rng)
    assert good.mean_share > 0.9
    flat_gp = {"kind": "gp", "restarts": 0, "log_sf_prior": [float(np.log(1e-3)), 0.01]}
    (flat,) = reselect(hist, policy, model_settings=flat_gp, snapshot=None, kappas=[0.0], starts=4, rng=rng)
    assert flat.mean_share < FLAT_MEAN


def test_a_pick_at_a_box_corner_reads_as_the_bound() -> None:
    """Issue 27 point 9: a corner optimum came back from the unit box as 5.2e-18, not 0."""
    from varisk_cli.factory import make_policy
    from varisk_cli.modelling import snap_to_bounds

    policy = make_policy({"kind": "bang_bang", "bounds": {"t1": [0.0, 1.5], "t2": [0.0, 1.5]}, "settings": {}})
    np.testing.assert_array_equal(snap_to_bounds(policy, np.array([5.2e-18, 1.5 - 1e-13])), [0.0, 1.5])
    np.testing.assert_array_equal(snap_to_bounds(policy, np.array([1e-6, 0.7])), [1e-6, 0.7])


def test_filmstrip_titles_name_theta_with_units() -> None:
    from pathlib import Path

    from varisk_cli.config import load_config
    from varisk_cli.report.render import theta_text

    cfg = load_config(Path(__file__).parent.parent / "configs" / "pendulum_vbo.yaml")
    assert theta_text(cfg, np.array([0.3, 0.95])) == "t1 = 0.3 s, t2 = 0.95 s"


class _Moments:
    def __init__(self, c2: np.ndarray, var: np.ndarray) -> None:
        self.c2, self.var = c2, var


class _StubModel:
    """Prior latent variance 1 far from the data; at x[0] = k/10 the (c*², V_q) of case k."""

    lengthscales_ = np.array([10.0])  # every point within a length-scale of the trial at 0.5

    def __init__(self, cases: list[tuple[float, float]]) -> None:
        self.cases = cases

    def moments(self, x: np.ndarray) -> _Moments:
        if np.all(x > 100):
            return _Moments(np.ones(len(x)), np.full(len(x), 2.0))
        c2, var = zip(*(self.cases[round(v * 10)] for v in x[:, 0]), strict=True)
        return _Moments(np.array(c2), np.array(var))


def test_extrapolation_needs_a_large_and_unpinned_mean_uncertainty() -> None:
    """The measured cases of `modelling.extrapolation`'s rule, as (prior share, latent share)."""
    from varisk_cli import modelling

    cases = [
        (0.67, 0.67 / 0.17),  # the uBot κ = −2 corner: 67 % of the prior left, 17 % of V_q → flagged
        (0.58, 0.58 / 0.435),  # the quickstart's untried end → flagged
        (0.90, 0.90 / 0.98),  # the pendulum's risk-seeking corner → flagged
        (0.05, 0.05 / 0.75),  # the quickstart's quiet minimum: most of V_q, but pinned down → not
        (0.83, 0.83 / 0.02),  # a trial of a noise-dominated model: unpinned, but 2 % of V_q → not
        (0.30, 0.30 / 0.40),  # neither large nor unpinned enough → not
    ]
    model = _StubModel(cases)
    flags = modelling.extrapolation(model, np.array([[0.5]]), np.arange(len(cases))[:, None] / 10)
    assert [f["flag"] for f in flags] == [True, True, True, False, False, False]
    assert [round(f["prior_share"], 2) for f in flags] == [c[0] for c in cases]
    assert "67 % of the model's prior uncertainty" in flags[0]["why"] and "17 % of its predicted variance" in flags[0]["why"]
