"""Full-factorial grid over the box: the ground-truth cost distribution study (thesis Fig. 4.4a)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from varisk_cli.algorithms.base import Algorithm, History, PhaseSpec, Proposal
from varisk_cli.algorithms.registry import register_algorithm
from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy

Array = np.ndarray


def grid_points(policy: Policy, points: int) -> Array:
    """The feasible nodes of a ``points``^D grid over the box, in a fixed (C) order.

    Node ``j`` of dimension ``d`` is ``lower_d + j (upper_d - lower_d) / (points - 1)``
    (the box centre when ``points == 1``); the last dimension varies fastest.

    Returns:
        shape (G, D) with G <= points^D: the nodes that satisfy the policy's constraints (to the
        tolerance of `Policy.violation`, the check the runner applies to every proposal).
    """
    if points < 1:
        raise UserError("algorithm.phases.points", "a grid needs at least one point per dimension",
                        "set points to an integer >= 1", points)
    if points == 1:
        axes = [np.array([0.5 * (lo + hi)]) for lo, hi in zip(policy.lower, policy.upper, strict=True)]
    else:
        axes = [np.linspace(lo, hi, points) for lo, hi in zip(policy.lower, policy.upper, strict=True)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, policy.dim)
    if policy.n_constraints == 0:
        return mesh
    keep = np.array([not policy.violation(row) for row in mesh])
    return mesh[keep]


@register_algorithm
class Grid(Algorithm):
    """Evaluate every feasible grid node ``repeats`` times, in a deterministic order.

    Phase criterion ``grid`` with settings ``points`` (per dimension) and ``repeats``. The
    sequence is repeat-major: the whole grid once, then again, ``repeats`` times; trial ``k`` of
    the phase is node ``k mod G`` of `grid_points`. A phase whose ``trials`` equals
    G × repeats (G = points^D when there are no constraints) covers the grid exactly; a smaller
    ``trials`` stops at the budget after the first ``trials`` entries of that sequence (complete
    passes first); a larger one is a config error raised at construction.
    """

    name = "grid"
    no_batch = "it proposes a phase's grid points together already (they are dispatched to the executor at once)"
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {}
    phase_doc: ClassVar[dict[str, dict[str, tuple[Any, str]]]] = {
        "grid": {
            "points": (20, "grid nodes per dimension (the thesis' ground truth uses 20x20)"),
            "repeats": (1, "rollouts per grid node (the thesis' ground truth uses 100)"),
        },
    }

    def __init__(self, policy: Policy, settings: Mapping[str, Any], phases: list[PhaseSpec]) -> None:
        super().__init__(policy, settings, phases)
        self._nodes: dict[int, Array] = {}
        for ph in phases:
            if ph.criterion != "grid":
                continue
            for key in ("points", "repeats"):
                value = ph.settings.get(key, 1)
                if not isinstance(value, int) or value < 1:
                    raise UserError(f"algorithm.phases.{ph.index}.{key}", "must be a whole number of at least 1",
                                    "e.g. points: 20, repeats: 100 (thesis Fig. 4.4a)", value)
            nodes = self._grid(ph)
            total = nodes.shape[0] * int(ph.settings.get("repeats", 1))
            if total == 0:
                raise UserError(f"algorithm.phases.{ph.index}.points", "no grid node satisfies the "
                                "policy's constraints", "use more points or relax the constraints")
            if ph.trials > total:
                raise UserError(f"algorithm.phases.{ph.index}.trials",
                                f"the grid has only {nodes.shape[0]} feasible nodes x "
                                f"{int(ph.settings.get('repeats', 1))} repeats = {total} trials",
                                f"set trials to at most {total} or raise points/repeats", ph.trials)

    def _grid(self, phase: PhaseSpec) -> Array:
        if phase.index not in self._nodes:
            self._nodes[phase.index] = grid_points(self.policy, int(phase.settings.get("points", 20)))
        return self._nodes[phase.index]

    def propose(self, history: History, phase: PhaseSpec, n_max: int,
                rng: np.random.Generator) -> list[Proposal]:
        """The next ``n_max`` entries of the phase's sequence (the count done is read from history)."""
        nodes = self._grid(phase)
        done = int(np.sum(history.phase == phase.index))
        idx = (done + np.arange(max(1, n_max))) % nodes.shape[0]
        return [Proposal(theta=nodes[i].copy(), criterion="grid",
                         info={"node": int(i), "repeat": int((done + k) // nodes.shape[0])})
                for k, i in enumerate(idx)]
