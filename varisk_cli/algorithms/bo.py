"""Bayesian optimisation with expected improvement (thesis Alg. 1, section 2.3, setup of 3.3.3).

A homoscedastic GP (MAP hyperparameters, log ℓ ~ N(0, 3²), 30 restarts plus the previous
optimum as warm start), EI with ξ = xi·σ_f (Lizotte scaling; xi = 0.1 in 3.3.3) maximised under
the policy's constraints (the thesis: 40 random SLSQP starts; here the screened search of
`varisk_cli.modelling.optimize_criterion`, ``starts`` local runs from the best of 512 quasi-random
points and the data). After the last trial, `finalize` returns the
greedy policy maximising the probability of improvement (eq. 3.11),
PI(θ) = Φ((μ_best − E[Ĵ(θ)]) / s(θ)), μ_best = min_i E[Ĵ(θ_i)] over the data.
``batch: q`` proposes q EI trials per decision as VBO does (constant liar / kriging believer on
the GP, distinct members, `varisk_cli.algorithms.fantasies`). A ``vrts`` phase (issue 28) is Thompson sampling on
the GP: its g is the constant log σ_n², so κ only shifts every candidate's score alike.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from varisk_cli.algorithms.base import History
from varisk_cli.algorithms.fantasies import DEFAULT_LIE
from varisk_cli.algorithms.registry import register_algorithm
from varisk_cli.algorithms.vbo import BATCH_DOC, LIE_DOC, MIN_DATA, STARTS_DOC, VRTS_DOC, ModelBased
from varisk_cli.modelling import (
    LOCAL_STARTS,
    criterion_params,
    optimize_criterion,
    predictive,
    to_feasible_theta,
    unit_box,
)


@register_algorithm
class BO(ModelBased):
    """Alg. 1: GP + ε-random EI; greedy PI selection at the end (eq. 3.11)."""

    name = "bo"
    default_model: ClassVar[dict[str, Any]] = {"kind": "gp", "restarts": 30}
    default_starts: ClassVar[int] = LOCAL_STARTS
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {
        "model": ({"kind": "gp", "restarts": 30},
                  "cost model: kind (gp | vhgp), restarts, log_ls_prior [mean, sd] of log length-scales"),
        "starts": (LOCAL_STARTS, STARTS_DOC.replace("25 random restarts, 4.3.1", "40 random restarts, 3.3.3")),
        "batch": (1, BATCH_DOC),
        "batch_lie": (DEFAULT_LIE, LIE_DOC),
    }
    phase_doc: ClassVar[dict[str, dict[str, tuple[Any, str]]]] = {
        "random": {},
        "ei": {
            "xi": (0.1, "exploration ξ, multiplied by the signal sd σ_f (ξ = 0.1·σ_f in 3.3.3)"),
            "epsilon": (0.0, "probability of a uniform random trial instead (ε-random EI)"),
        },
        "vrts": VRTS_DOC,
    }

    def finalize(self, history: History, rng: np.random.Generator) -> list[dict[str, Any]]:
        """The greedy PI pick (eq. 3.11) on a model refitted to all usable trials."""
        if int(np.isfinite(history.cost).sum()) < MIN_DATA:
            return []
        r_fit, r_opt = rng.spawn(2)
        model, X = self.fit(history, r_fit)
        params = criterion_params("pi", model, X)
        u, value = optimize_criterion("pi", model, params, self.policy, starts=self.starts, rng=r_opt,
                                      candidates=X)
        theta = to_feasible_theta(self.policy, u)
        mean, sd = predictive(model, unit_box(self.policy).to_unit(theta)[None])
        return [{"label": "greedy-pi", "theta": theta, "criterion": "pi", "kappa": float("nan"),
                 "pred_mean": float(mean[0]), "pred_sd": float(sd[0]), "pi": value,
                 "mu_best": params["mu_best"]}]
