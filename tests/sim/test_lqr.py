"""The balance LQR: its cost equals xᵀPx on the linear model, and it stabilises the linearisation."""

from __future__ import annotations

import numpy as np

from varisk_cli.sim.lqr import design_lqr
from varisk_cli.sim.params import UbotParams


def test_lqr_cost_equals_riccati_value() -> None:
    lq = design_lqr(UbotParams())
    x0 = np.array([0.05, -0.2, 0.1, 0.3])
    x, cost = x0.copy(), 0.0
    for _ in range(20000):
        u = -lq.K @ x
        cost += x @ lq.Q @ x + lq.R[0, 0] * u * u
        x = lq.A @ x + lq.B[:, 0] * u
    np.testing.assert_allclose(cost, x0 @ lq.P @ x0, rtol=1e-8)


def test_linearisation_is_an_unstable_pendulum_that_the_lqr_stabilises() -> None:
    lq = design_lqr(UbotParams())
    assert np.max(np.abs(np.linalg.eigvals(lq.A))) > 1.01
    assert np.max(np.abs(np.linalg.eigvals(lq.A - np.outer(lq.B[:, 0], lq.K)))) < 1.0
    # lean forward -> drive the wheels forward
    assert -lq.K @ np.array([0.1, 0.0, 0.0, 0.0]) > 0
