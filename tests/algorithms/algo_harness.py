"""A constrained test policy and a minimal runner loop shared by the algorithm tests."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from varisk_cli.algorithms.base import Algorithm, History, PhaseSpec, Proposal
from varisk_cli.policies.base import Policy


class Ordered(Policy):
    """2-D box [0, 1]² with the ordering constraint θ0 >= θ1 (like λ_left >= λ_right, 4.4.3)."""

    kind = "test_ordered"

    @property
    def n_constraints(self) -> int:
        return 1

    def constraints(self, theta):
        theta = np.asarray(theta, float)
        return np.array([theta[1] - theta[0]]), np.array([[-1.0, 1.0]])


Objective = Callable[[np.ndarray, np.random.Generator], float]


def append(history: History, props: list[Proposal], phase: int, objective: Objective,
           seed: int) -> History:
    """History plus the proposals, each evaluated with its own rollout rng (seed, trial index)."""
    theta = np.array([p.theta for p in props])
    cost = np.array([objective(t, np.random.default_rng([seed, 999, len(history) + i]))
                     for i, t in enumerate(theta)])
    return History(np.vstack([history.theta, theta]), np.concatenate([history.cost, cost]),
                   np.vstack([history.terms, cost[:, None]]), history.term_names,
                   np.concatenate([history.failed, np.zeros(len(cost), bool)]),
                   np.concatenate([history.phase, np.full(len(cost), phase)]),
                   history.info + [dict(p.info) for p in props])


def drive(alg: Algorithm, objective: Objective, seed: int, *, batch: int = 1,
          history: History | None = None, stop_after: int | None = None):
    """The runner's loop (base.py): per-trial rng from SeedSequence(seed, trial index).

    Returns (history, proposals in order, snapshots after each propose).
    """
    dim = alg.policy.dim
    hist = history if history is not None else History.empty(dim, ("cost",))
    proposals: list[Proposal] = []
    snaps: list[dict[str, Any] | None] = []
    start = 0
    for ph in alg.phases:
        end = start + ph.trials
        while len(hist) < end:
            if stop_after is not None and len(hist) >= stop_after:
                return hist, proposals, snaps
            n = min(batch, end - len(hist))
            rng = np.random.default_rng(np.random.SeedSequence([seed, len(hist)]))
            props = alg.propose(hist, ph, n, rng)
            assert 1 <= len(props) <= n
            proposals.extend(props)
            snaps.append(alg.snapshot())
            for p in props:
                assert alg.policy.violation(p.theta, tol=1e-6) == "", p.theta
            hist = append(hist, props, ph.index, objective, seed)
        start = end
    return hist, proposals, snaps


def phases(*specs: tuple[str, int, dict]) -> list[PhaseSpec]:
    return [PhaseSpec(i, c, n, dict(s)) for i, (c, n, s) in enumerate(specs)]
