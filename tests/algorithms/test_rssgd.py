"""RSSGD (Alg. 3): descent on a quadratic, feasibility, resume from Proposal.info, perturbations."""

from __future__ import annotations

import numpy as np
import pytest
from algo_harness import drive, phases

from varisk_cli.algorithms.rssgd import RSSGD
from varisk_cli.errors import UserError

FAST = {"model": {"kind": "gp", "restarts": 1}, "theta0": [0.0, 0.0], "min_neighbors": 4,
        "sigma": 0.05, "eta": 0.5}


def quad(theta, rng):
    return float((theta[0] - 0.4) ** 2 + (theta[1] - 1.0) ** 2 + 0.01 * rng.standard_normal())


def test_rssgd_descends_and_resumes(box2):
    ph = phases(("rssgd", 24, {}))
    alg = RSSGD(box2, FAST, ph)
    hist, props, snaps = drive(alg, quad, seed=0)
    centers = np.array([p.info["center"] for p in props])
    np.testing.assert_allclose(centers[0], [0.0, 0.0])
    start = quad(centers[0], np.random.default_rng(0))
    (final,) = alg.finalize(hist, np.random.default_rng(1))
    assert quad(final["theta"], np.random.default_rng(0)) < start - 0.2
    assert {p.info["critic"] for p in props} >= {"global", "local"}
    part, _, psnaps = drive(RSSGD(box2, FAST, ph), quad, seed=0, stop_after=15)
    resumed = RSSGD(box2, FAST, ph)
    resumed.restore(next(s for s in reversed(psnaps) if s is not None))
    rest, _, _ = drive(resumed, quad, seed=0, history=part)
    np.testing.assert_allclose(rest.theta, hist.theta, atol=1e-10)
    assert snaps[-1] is not None


def test_rssgd_stays_feasible_at_a_constraint(ordered):
    def cost(theta, rng):
        return float((theta[0] - 0.2) ** 2 + (theta[1] - 0.9) ** 2 + 0.01 * rng.standard_normal())

    settings = {**FAST, "theta0": [0.9, 0.1], "perturbation": "lengthscale"}
    hist, props, _ = drive(RSSGD(ordered, settings, phases(("rssgd", 15, {}))), cost, seed=3)
    assert np.all(hist.theta[:, 0] >= hist.theta[:, 1] - 1e-9)
    c = np.array([p.info["center"] for p in props])
    assert np.all(c[:, 0] >= c[:, 1] - 1e-9)


def test_perturbation_settings(box2):
    alg = RSSGD(box2, {"perturbation": "diagonal", "sigma_diag": [0.1, 0.01]}, phases(("rssgd", 1, {})))
    np.testing.assert_allclose(alg.perturbation_sd(None), [0.1, 0.01])
    ls = RSSGD(box2, {"perturbation": "lengthscale", "sigma": 0.1}, phases(("rssgd", 1, {})))
    np.testing.assert_allclose(ls.perturbation_sd(np.array([0.5, 2.0])), [0.05, 0.2])
    np.testing.assert_allclose(ls.perturbation_sd(None), [0.1, 0.1])
    with pytest.raises(UserError):
        RSSGD(box2, {"perturbation": "diagonal"}, phases(("rssgd", 1, {})))
