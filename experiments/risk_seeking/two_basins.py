"""Two basins of equal mean cost, one quiet and one noisy: the instrument of issue 28.

A user task for the `python` task (``task.params.function=experiments.risk_seeking.two_basins:cost``),
not a shipped one. On θ = (x, y) ∈ [0, 1]²:

    E[J](θ)  = 1 − exp(−‖θ − q‖²/(2w²)) − exp(−‖θ − n‖²/(2w²)),   w = `WIDTH`,
    sd[J](θ) = SD_QUIET + (SD_NOISY − SD_QUIET) · exp(−‖θ − n‖²/(2w²)),

with the quiet basin at q = `QUIET` (sd 0.02) and the noisy one at n = `NOISY` (sd 0.3); both
basins have mean cost ≈ 0 (their centres are far enough apart that the other Gaussian adds
< 1e-5), the box corners ≈ 1 (the worst cost). So CB(θ, κ) = E + κ·sd is optimal in the quiet
basin for κ > 0 (−: 0.04 at κ = 2 against 0.6) and in the noisy one for κ < 0 (−0.6 at κ = −2
against −0.04). The cost is Gaussian given θ: J = E[J] + sd[J]·ε, ε ~ N(0, 1) from ``rng``.

``shift`` shifts both basins by the same offset (a task the methods were not tuned on):
``task.params.kwargs={shift: [dx, dy]}``. More than two policy parameters make the task
D-dimensional: the extra coordinates of both centres are 0.5 (same widths, so each basin is a
smaller share of the box: its volume within 2w of the centre falls from 18 % of the box at D = 2
to 6 % at D = 3 and 1.6 % at D = 4).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

QUIET = (0.25, 0.3)
NOISY = (0.72, 0.7)
WIDTH = 0.12
SD_QUIET = 0.02
SD_NOISY = 0.3


def _centres(shift: Sequence[float] = (0.0, 0.0), dim: int = 2) -> tuple[np.ndarray, np.ndarray]:
    s = np.zeros(dim)
    s[:2] = np.asarray(shift, dtype=float)
    pad = np.full(dim - 2, 0.5)
    return np.concatenate([QUIET, pad]) + s, np.concatenate([NOISY, pad]) + s


def truth(theta: np.ndarray, shift: Sequence[float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """True mean and sd of the cost at θ (M, D) -> ((M,), (M,)), D >= 2."""
    t = np.atleast_2d(np.asarray(theta, dtype=float))
    q, n = _centres(shift, t.shape[1])
    bump_q = np.exp(-np.sum((t - q) ** 2, axis=1) / (2 * WIDTH**2))
    bump_n = np.exp(-np.sum((t - n) ** 2, axis=1) / (2 * WIDTH**2))
    return 1.0 - bump_q - bump_n, SD_QUIET + (SD_NOISY - SD_QUIET) * bump_n


def basin(theta: np.ndarray, shift: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """(M,) labels: "quiet" / "noisy" within 2w of a basin's centre, else "other"."""
    t = np.atleast_2d(np.asarray(theta, dtype=float))
    q, n = _centres(shift, t.shape[1])
    dq, dn = np.linalg.norm(t - q, axis=1), np.linalg.norm(t - n, axis=1)
    return np.where(dq < 2 * WIDTH, "quiet", np.where(dn < 2 * WIDTH, "noisy", "other"))


def cost(theta: dict, rng: np.random.Generator, shift: Sequence[float] = (0.0, 0.0)) -> float:
    """One noisy cost J(θ) for ``theta = {"x": .., "y": .., ...}`` (the python task's contract; the
    parameters in their config order)."""
    mean, sd = truth(np.array([list(theta.values())], dtype=float), shift)
    return float(mean[0] + sd[0] * rng.standard_normal())
