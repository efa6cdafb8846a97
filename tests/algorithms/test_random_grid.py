"""Random search and the grid study: feasibility, determinism, grid order and budget rules."""

from __future__ import annotations

import numpy as np
import pytest
from algo_harness import drive, phases

from varisk_cli.algorithms.grid import Grid, grid_points
from varisk_cli.algorithms.random import RandomSearch
from varisk_cli.algorithms.registry import algorithm_names
from varisk_cli.errors import UserError


def quad(theta, rng):
    return float(np.sum(theta**2) + 0.1 * rng.standard_normal())


def test_registered():
    assert {"random", "grid"} <= set(algorithm_names())


def test_random_feasible_and_deterministic(ordered):
    alg = RandomSearch(ordered, {}, phases(("random", 12, {})))
    h1, _, _ = drive(alg, quad, seed=3, batch=5)
    h2, _, _ = drive(RandomSearch(ordered, {}, phases(("random", 12, {}))), quad, seed=3, batch=5)
    assert len(h1) == 12
    np.testing.assert_array_equal(h1.theta, h2.theta)
    assert np.all(h1.theta[:, 0] >= h1.theta[:, 1])
    h3, _, _ = drive(RandomSearch(ordered, {}, phases(("random", 12, {}))), quad, seed=4, batch=5)
    assert not np.allclose(h1.theta, h3.theta)


def test_grid_full_factorial_repeat_major(box2):
    alg = Grid(box2, {}, phases(("grid", 18, {"points": 3, "repeats": 2})))
    hist, props, _ = drive(alg, quad, seed=0, batch=4)
    nodes = grid_points(box2, 3)
    assert nodes.shape == (9, 2)
    np.testing.assert_allclose(hist.theta[:9], nodes)
    np.testing.assert_allclose(hist.theta[9:], nodes)
    assert {tuple(r) for r in nodes} == {(a, b) for a in (-1.0, 0.0, 1.0) for b in (0.0, 1.0, 2.0)}
    assert [p.info["repeat"] for p in props] == [0] * 9 + [1] * 9


def test_grid_constraints_and_budget(ordered):
    nodes = grid_points(ordered, 4)
    assert nodes.shape == (10, 2) and np.all(nodes[:, 0] >= nodes[:, 1])
    hist, _, _ = drive(Grid(ordered, {}, phases(("grid", 7, {"points": 4, "repeats": 1}))), quad, 0)
    np.testing.assert_allclose(hist.theta, nodes[:7])
    with pytest.raises(UserError, match="trials"):
        Grid(ordered, {}, phases(("grid", 11, {"points": 4, "repeats": 1})))


def test_grid_resume_reads_position_from_history(box1):
    ph = phases(("grid", 6, {"points": 3, "repeats": 2}))
    full, _, _ = drive(Grid(box1, {}, ph), quad, 0)
    part, _, _ = drive(Grid(box1, {}, ph), quad, 0, stop_after=4)
    resumed, _, _ = drive(Grid(box1, {}, ph), quad, 0, history=part)
    np.testing.assert_array_equal(full.theta, resumed.theta)
