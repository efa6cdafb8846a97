"""Baselines the thesis' methods are compared with: CMA-ES and replicate-based mean–variance BO.

(Uniform random search, the third baseline, is `varisk_cli.algorithms.random`.)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import cma
import numpy as np

from varisk_cli.algorithms._modelling import project_feasible
from varisk_cli.algorithms.base import Algorithm, History, PhaseSpec, Proposal
from varisk_cli.algorithms.registry import register_algorithm
from varisk_cli.policies.base import Policy

Array = np.ndarray


@register_algorithm
class CMAES(Algorithm):
    """CMA-ES (Hansen's ``cma`` package) in the unit-scaled box, one generation per batch.

    The search runs on u = (θ − l)/(u − l) ∈ [0, 1]^D with cma's ``bounds`` option. Its random
    numbers come from a `numpy.random.Generator` seeded by ``cma_seed``, drawn from the run's rng
    at the phase's first proposal and stored in every proposal's ``info``; cma's own seeding of
    the global numpy state is switched off. The ES is not pickled: each `propose` rebuilds it
    by replaying ask/tell over the phase's complete generations in the history (same seed ⇒ same
    asks), then asks the current generation and returns its next ``n_max`` members. A resumed run
    therefore proposes exactly what the uninterrupted run did. A phase budget that is not a
    multiple of the population size ends inside the last generation. Trials without a finite cost
    (`History.usable`) rank last in their generation.

    Constraints c(θ) <= 0: an infeasible candidate is replaced by its projection onto the feasible
    set (`project_feasible`), the projection is evaluated, and the candidate is ranked by
    J(projection) + 100·spread·d², with d the unit-space distance to the projection and spread the
    generation's cost range, so the search distribution is pushed back into the feasible set.
    """

    name = "cmaes"
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {
        "sigma0": (0.3, "initial step size in the unit-scaled box [0, 1]^D"),
        "popsize": (0, "population size λ; 0: cma's default 4 + 3 ln D"),
        "theta0": ([], "initial mean, physical units; empty: the centre of the box"),
    }
    phase_doc: ClassVar[dict[str, dict[str, tuple[Any, str]]]] = {"cmaes": {}, "random": {}}

    def __init__(self, policy: Policy, settings: Mapping[str, Any], phases: list[PhaseSpec]) -> None:
        super().__init__(policy, settings, phases)
        self._span = policy.upper - policy.lower

    def _x0(self) -> Array:
        theta0 = self.settings.get("theta0") or []
        if len(theta0) == 0:
            return np.full(self.policy.dim, 0.5)
        return np.clip((np.asarray(theta0, float) - self.policy.lower) / self._span, 0.0, 1.0)

    def _new_es(self, seed: int) -> cma.CMAEvolutionStrategy:
        gen = np.random.default_rng(seed)
        dim = self.policy.dim
        opts: dict[str, Any] = {
            "bounds": [[0.0] * dim, [1.0] * dim], "seed": np.nan, "verbose": -9,
            "verb_log": 0, "verb_disp": 0, "verb_filenameprefix": "",
            "randn": lambda lam, n: gen.standard_normal((lam, n)),
        }
        if int(self.settings.get("popsize", 0)) > 0:
            opts["popsize"] = int(self.settings["popsize"])
        return cma.CMAEvolutionStrategy(self._x0(), float(self.settings.get("sigma0", 0.3)), opts)

    def _phenotype(self, u: Array) -> tuple[Array, float]:
        """θ to evaluate for a candidate u and the squared unit distance it was moved."""
        theta = self.policy.lower + np.clip(u, 0.0, 1.0) * self._span
        proj = project_feasible(self.policy, theta)
        return proj, float(np.sum(((proj - theta) / self._span) ** 2))

    def propose(self, history: History, phase: PhaseSpec, n_max: int,
                rng: np.random.Generator) -> list[Proposal]:
        """Next members of the current generation (see the class docstring for the replay)."""
        from varisk_cli.algorithms.random import random_proposals

        if phase.criterion == "random":
            return random_proposals(self.policy, max(1, n_max), rng)
        rows = np.flatnonzero(history.phase == phase.index)
        seed = int(history.info[rows[0]]["cma_seed"]) if rows.size else int(rng.integers(2**63 - 1))
        es = self._new_es(seed)
        lam = es.popsize
        n_gen, k = divmod(rows.size, lam)
        for g in range(n_gen):
            asked = es.ask()
            idx = rows[g * lam:(g + 1) * lam]
            f = _rank_costs(history.cost[idx])
            d2 = np.array([self._phenotype(u)[1] for u in asked])
            spread = float(np.ptp(f)) if f.size > 1 else 1.0
            es.tell(asked, list(f + 100.0 * max(spread, 1e-12) * d2))
        asked = es.ask()
        out = []
        for i in range(k, min(lam, k + max(1, n_max))):
            theta, moved = self._phenotype(asked[i])
            out.append(Proposal(theta=theta, criterion="cmaes",
                                info={"cma_seed": seed, "generation": n_gen, "member": i,
                                      "repair_d2": moved}))
        return out


def _rank_costs(cost: Array) -> Array:
    """Costs of shape (λ,) with NaN replaced by a value worse than every finite one."""
    f = np.asarray(cost, dtype=float).copy()
    ok = np.isfinite(f)
    if not ok.any():
        return np.zeros_like(f)
    f[~ok] = f[ok].max() + max(float(np.ptp(f[ok])), 1.0)
    return f
