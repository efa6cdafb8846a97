"""BO (Alg. 1) and VBO (Alg. 2): feasibility, determinism, resume, finding low cost, risk choice."""

from __future__ import annotations

import numpy as np
from algo_harness import drive, phases

from varisk_cli.algorithms.bo import BO
from varisk_cli.algorithms.vbo import VBO

FAST_GP = {"model": {"kind": "gp", "restarts": 2}, "starts": 4}


def bowl(theta, rng):
    """Quadratic with input-dependent noise; minimum at (0.3, 1.5) in the box2 fixture."""
    d2 = (theta[0] - 0.3) ** 2 + (theta[1] - 1.5) ** 2
    return float(d2 + (0.01 + 0.03 * abs(theta[0])) * rng.standard_normal())


def last_snapshot(snaps):
    return next(s for s in reversed(snaps) if s is not None)


def test_vbo_phases_feasible_deterministic_and_resumable(ordered):
    def cost(theta, rng):
        return float((theta[0] - 0.7) ** 2 + (theta[1] - 0.2) ** 2 + 0.05 * rng.standard_normal())

    ph = phases(("random", 5, {}), ("ei", 2, {"xi": 1.0, "epsilon": 0.0}), ("cb", 1, {"kappa": 1.0}),
                ("rcb", 2, {"kappa_sd": 1.0}), ("eri", 2, {"kappa": 1.0, "xi": 0.0}))
    full, props, _ = drive(VBO(ordered, FAST_GP, ph), cost, seed=5, batch=3)
    again, _, _ = drive(VBO(ordered, FAST_GP, ph), cost, seed=5, batch=3)
    np.testing.assert_array_equal(full.theta, again.theta)
    assert np.all(full.theta[:, 0] >= full.theta[:, 1] - 1e-9)
    assert [p.criterion for p in props][5:] == ["ei", "ei", "cb", "rcb", "rcb", "eri", "eri"]
    kappas = [p.kappa for p in props]
    assert kappas[7] == 1.0 and kappas[8] != kappas[9]
    part, _, psnaps = drive(VBO(ordered, FAST_GP, ph), cost, seed=5, batch=3, stop_after=9)
    resumed = VBO(ordered, FAST_GP, ph)
    resumed.restore(last_snapshot(psnaps))
    rest, _, _ = drive(resumed, cost, seed=5, batch=3, history=part)
    np.testing.assert_allclose(rest.theta, full.theta, atol=1e-10)


def test_epsilon_one_gives_random_trials(box2):
    ph = phases(("random", 3, {}), ("ei", 3, {"epsilon": 1.0}))
    _, props, snaps = drive(VBO(box2, FAST_GP, ph), bowl, seed=0)
    assert all(p.info.get("epsilon_random") for p in props[3:])
    assert all(s is None for s in snaps)


def test_bo_finds_the_bowl_and_greedy_pi(box2):
    ph = phases(("random", 6, {}), ("ei", 9, {"xi": 0.1}))
    alg = BO(box2, FAST_GP, ph)
    hist, _, _ = drive(alg, bowl, seed=1)
    best = hist.theta[np.argmin(hist.cost)]
    assert np.linalg.norm(best - [0.3, 1.5]) < 0.3
    (pick,) = alg.finalize(hist, np.random.default_rng(0))
    assert pick["criterion"] == "pi" and box2.violation(pick["theta"]) == ""
    assert np.linalg.norm(pick["theta"] - [0.3, 1.5]) < 0.35
    assert np.isfinite(pick["pred_mean"]) and pick["pred_sd"] > 0


def test_vbo_finds_the_bowl(box2):
    ph = phases(("random", 6, {}), ("ei", 9, {"xi": 1.0, "epsilon": 0.0}))
    hist, _, _ = drive(VBO(box2, FAST_GP, ph), bowl, seed=2)
    assert np.min(np.linalg.norm(hist.theta[6:] - [0.3, 1.5], axis=1)) < 0.3


def two_minima(theta, rng):
    """Equal-mean minima at x = 0.25 (noise sd 0.05) and x = 0.75 (noise sd 0.6), thesis Fig. 4.3."""
    x = float(theta[0])
    mean = 1.0 - np.exp(-((x - 0.25) ** 2) / 0.01) - np.exp(-((x - 0.75) ** 2) / 0.01)
    sd = 0.05 + 0.55 / (1.0 + np.exp(-(x - 0.5) / 0.05))
    return float(mean + sd * rng.standard_normal())


def test_vbo_cb_picks_by_risk(box1):
    """After 40 random trials, CB κ=+1.5 picks the low-noise minimum and κ=−1.5 the noisy one."""
    settings = {"model": {"kind": "vhgp", "restarts": 5}, "starts": 6}
    hist, _, _ = drive(VBO(box1, settings, phases(("random", 40, {}))), two_minima, seed=3, batch=40)
    for kappa, where in ((1.5, 0.25), (-1.5, 0.75)):
        alg = VBO(box1, settings, phases(("random", 40, {}), ("cb", 1, {"kappa": kappa})))
        (prop,) = alg.propose(hist, alg.phases[1], 1, np.random.default_rng(7))
        assert prop.kappa == kappa and abs(float(prop.theta[0]) - where) < 0.08


def test_vbo_cvar_and_var_phases_pick_by_risk(box1):
    """CVaR_0.9 (the mean of the worst 10 %) picks the low-noise minimum; VaR_0.1 (the cost beaten
    one time in ten, risk-seeking) the noisy one; bad settings are named at construction."""
    import pytest

    from varisk_cli.errors import UserError

    settings = {"model": {"kind": "vhgp", "restarts": 5}, "starts": 6}
    hist, _, _ = drive(VBO(box1, settings, phases(("random", 40, {}))), two_minima, seed=3, batch=40)
    for crit, opts, where in (("cvar", {"alpha": 0.9}, 0.25), ("var", {"alpha": 0.1}, 0.75)):
        alg = VBO(box1, settings, phases(("random", 40, {}), (crit, 1, opts)))
        (prop,) = alg.propose(hist, alg.phases[1], 1, np.random.default_rng(7))
        assert prop.criterion == crit and prop.info["alpha"] == opts["alpha"]
        assert abs(float(prop.theta[0]) - where) < 0.08
    with pytest.raises(UserError, match="strictly between"):
        VBO(box1, settings, phases(("cvar", 1, {"alpha": 1.0})))
    with pytest.raises(UserError, match="unknown spread"):
        VBO(box1, settings, phases(("cb", 1, {"kappa": 1.0, "spread": "latent"})))
