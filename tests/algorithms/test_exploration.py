"""Exploration phases for the cost distribution (issue 28): vrts, noise_info, replicate."""

from __future__ import annotations

import numpy as np
import pytest
from algo_harness import drive, phases

from varisk_cli.algorithms.bo import BO
from varisk_cli.algorithms.exploration import candidate_set, plausible, propose_unit, thompson
from varisk_cli.algorithms.vbo import VBO
from varisk_cli.models.vhgp import VHGP

FAST = {"model": {"kind": "vhgp", "restarts": 1}, "starts": 4}


def two_levels(theta, rng):
    """Equal-mean basins: quiet near l = 0.2 (sd 0.02), noisy near l = 0.8 (sd 0.3)."""
    base = 1.0 - np.exp(-((theta[0] - 0.2) ** 2) / 0.02) - np.exp(-((theta[0] - 0.8) ** 2) / 0.02)
    return float(base + (0.02 + 0.28 * float(theta[0] > 0.5)) * rng.standard_normal())


def test_candidate_set_holds_the_data_and_only_feasible_points(ordered):
    X = np.array([[0.6, 0.1], [0.9, 0.5]])
    C = candidate_set(ordered, X, 64, np.random.default_rng(0))
    np.testing.assert_array_equal(C[:2], X)
    assert C.shape[1] == 2 and 2 + 32 < len(C) <= 2 + 64 + 8
    assert np.all(C[:, 0] >= C[:, 1]) and np.all((C >= 0) & (C <= 1))
    np.testing.assert_array_equal(C, candidate_set(ordered, X, 64, np.random.default_rng(0)))


@pytest.mark.parametrize("crit,settings", [("vrts", {"kappa_sd": 1.5}), ("noise_info", {}), ("replicate", {})])
def test_phases_are_feasible_deterministic_and_batchable(ordered, crit, settings):
    ph = phases(("random", 8, {}), (crit, 4, settings))
    full, props, _ = drive(VBO(ordered, FAST, ph), two_levels, seed=3, batch=2)
    again, _, _ = drive(VBO(ordered, FAST, ph), two_levels, seed=3, batch=2)
    np.testing.assert_array_equal(full.theta, again.theta)
    assert [p.criterion for p in props][8:] == [crit] * 4
    assert np.all(full.theta[:, 0] >= full.theta[:, 1] - 1e-9)
    if crit == "replicate":  # exactly an evaluated θ
        for t in full.theta[8:]:
            assert np.any(np.all(full.theta[:8] == t, axis=1))
    if crit == "vrts":
        assert len({p.kappa for p in props[8:]}) == 4


def test_thompson_with_certain_posterior_is_argmin_of_cb(monkeypatch: pytest.MonkeyPatch) -> None:
    """A posterior with no uncertainty: the draw is the mean, so vrts picks argmin CB(κ)."""
    from varisk_cli.models import posterior

    def certain(model: object, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        x = np.asarray(X)[:, 0]
        zero = np.zeros((len(x), len(x)))
        return 1.0 - 0.1 * x, zero, np.log((0.01 + x) ** 2), zero

    monkeypatch.setattr(posterior, "joint_covariances", certain)
    C = np.linspace(0, 1, 11)[:, None]
    i_seek, _ = thompson(None, C, -2.0, np.random.default_rng(0))
    i_avert, _ = thompson(None, C, 2.0, np.random.default_rng(0))
    assert (i_seek, i_avert) == (10, 0)  # CB(−2) = 1 − 0.1x − 2(0.01 + x): largest x; CB(2): smallest


def test_noise_info_and_replicate_go_where_the_noise_is_unknown():
    """Data dense in the quiet basin and 3 trials in the noisy one: the information phases' picks have a
    larger g-variance than the median candidate's, and `plausible` keeps the noisy basin for κ < 0."""
    rng = np.random.default_rng(0)
    X = np.vstack([rng.uniform(0.1, 0.3, (15, 1)), rng.uniform(0.75, 0.85, (3, 1)), rng.uniform(0, 1, (6, 1))])
    y = np.array([two_levels(x, rng) for x in X])
    model = VHGP(restarts=2).fit(X, y)
    from varisk_cli.policies.scalar import Scalar

    policy = Scalar({"x": (0.0, 1.0)})
    C = candidate_set(policy, X, 128, np.random.default_rng(1))
    mask = plausible(model, C, -2.0, 2.0, 2.0)
    assert mask.any() and not mask.all()
    s2 = model.moments(C).s2
    _u, rec = propose_unit("noise_info", model, X, policy, {}, 0.0, np.random.default_rng(2))
    assert rec["g_var"] >= np.median(s2) and 0 < rec["n_plausible"] < rec["n_candidates"]
    u_rep, rec_rep = propose_unit("replicate", model, X, policy, {}, 0.0, np.random.default_rng(2))
    assert np.any(np.all(X == u_rep, axis=1)) and rec_rep["n_candidates"] == len(X)


def test_bo_takes_a_vrts_phase(box2):
    ph = phases(("random", 5, {}), ("vrts", 2, {"kappa_sd": 1.0}))
    hist, props, _ = drive(BO(box2, {"model": {"kind": "gp", "restarts": 1}, "starts": 4}, ph), two_levels, seed=1)
    assert [p.criterion for p in props][5:] == ["vrts", "vrts"] and len(hist) == 7


@pytest.mark.parametrize("crit,settings,field", [
    ("vrts", {"candidates": 0}, "candidates"), ("vrts", {"kappa_sd": -1.0}, "kappa_sd"),
    ("noise_info", {"kappa_min": 3.0}, "kappa_min"), ("replicate", {"beta": -1.0}, "beta"),
])
def test_bad_exploration_settings_are_user_errors(ordered, crit, settings, field):
    from varisk_cli.errors import UserError

    with pytest.raises(UserError) as err:
        VBO(ordered, FAST, phases(("random", 3, {}), (crit, 2, settings)))
    assert err.value.field == f"algorithm.phases[1].{field}"
