"""Uniform random search: the N0 initial design of Alg. 1/2 and the random-search baseline."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from varisk_cli.algorithms.base import Algorithm, History, PhaseSpec, Proposal
from varisk_cli.algorithms.registry import register_algorithm
from varisk_cli.policies.base import Policy


def random_proposals(policy: Policy, n: int, rng: np.random.Generator,
                     criterion: str = "random") -> list[Proposal]:
    """``n`` proposals drawn uniformly within the policy's bounds and constraints.

    Rejection sampling through `Policy.sample`, so θ ~ U(box ∩ {c(θ) <= 0}).

    Args:
        policy: the parameter space. n: number of proposals. rng: the only source of randomness.
        criterion: name recorded with each proposal.

    Returns:
        ``n`` proposals, each with ``theta`` of shape (D,) in physical units.
    """
    theta = policy.sample(rng, n)
    return [Proposal(theta=row.copy(), criterion=criterion) for row in theta]


@register_algorithm
class RandomSearch(Algorithm):
    """Random search: every phase draws θ uniformly in the feasible set, ``n_max`` at a time.

    Phase criterion ``random`` (no settings). The proposals depend only on ``rng``, so a resumed
    run reproduces them from the per-trial rng the runner derives.
    """

    name = "random"
    no_batch = "it proposes a phase's trials together already (they are dispatched to the executor at once)"
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {}
    phase_doc: ClassVar[dict[str, dict[str, tuple[Any, str]]]] = {"random": {}}

    def propose(self, history: History, phase: PhaseSpec, n_max: int,
                rng: np.random.Generator) -> list[Proposal]:
        """Return ``n_max`` uniform feasible proposals (at least one)."""
        return random_proposals(self.policy, max(1, n_max), rng)
