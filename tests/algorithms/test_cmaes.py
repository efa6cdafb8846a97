"""CMA-ES baseline: feasibility, determinism, resume by replay, descent on a quadratic."""

from __future__ import annotations

import numpy as np
from algo_harness import drive, phases

from varisk_cli.algorithms.baselines import CMAES


def quad(theta, rng):
    return float((theta[0] - 0.3) ** 2 + (theta[1] - 1.5) ** 2 + 0.01 * rng.standard_normal())


def test_cmaes_descends_and_is_deterministic(box2):
    ph = phases(("cmaes", 60, {}))
    h1, _, _ = drive(CMAES(box2, {"sigma0": 0.3}, ph), quad, seed=1, batch=6)
    h2, _, _ = drive(CMAES(box2, {"sigma0": 0.3}, ph), quad, seed=1, batch=6)
    np.testing.assert_array_equal(h1.theta, h2.theta)
    assert np.mean(h1.cost[-6:]) < np.mean(h1.cost[:6])
    assert np.linalg.norm(h1.theta[-6:].mean(0) - [0.3, 1.5]) < 0.3


def test_cmaes_resume_equals_uninterrupted(box2):
    ph = phases(("random", 3, {}), ("cmaes", 20, {"popsize": 6}))
    full, _, _ = drive(CMAES(box2, {"popsize": 6}, ph), quad, seed=2, batch=4)
    part, _, _ = drive(CMAES(box2, {"popsize": 6}, ph), quad, seed=2, batch=4, stop_after=13)
    rest, _, _ = drive(CMAES(box2, {"popsize": 6}, ph), quad, seed=2, batch=4, history=part)
    np.testing.assert_array_equal(full.theta, rest.theta)


def test_cmaes_respects_constraints(ordered):
    def cost(theta, rng):
        return float((theta[0] - 0.2) ** 2 + (theta[1] - 0.8) ** 2)

    hist, _, _ = drive(CMAES(ordered, {}, phases(("cmaes", 30, {}))), cost, seed=0, batch=5)
    assert np.all(hist.theta[:, 0] >= hist.theta[:, 1] - 1e-7)
    assert np.linalg.norm(hist.theta[-5:].mean(0) - [0.5, 0.5]) < 0.25


def test_cmaes_in_one_dimension(box1):
    """A slope to the bound grows σ past cma's std cap, which must not crash in 1-D."""
    def cost(theta, rng):
        return float(-theta[0] + 0.5 * rng.standard_normal())

    hist, _, _ = drive(CMAES(box1, {"popsize": 4, "sigma0": 0.3}, phases(("cmaes", 40, {}))), cost,
                       seed=1, batch=4)
    assert np.all((hist.theta >= 0.0) & (hist.theta <= 1.0))
    assert hist.theta[-8:].mean() > 0.6
