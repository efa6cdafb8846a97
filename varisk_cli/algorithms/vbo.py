"""Variational Bayesian optimisation (thesis Alg. 2, section 4.3).

Each model-based proposal: (a) fit the cost model (VHGP by default, eq. 4.40 bound with log
hyperpriors, warm-started from the previous fit plus random restarts) on every usable trial in
unit-scaled θ; (b) optimise the phase's criterion over the unit box under the policy's
constraints with the screened search of `varisk_cli.modelling.optimize_criterion` (one
vectorised valuation of 512 quasi-random points and the data, SLSQP from the best few):

* ``ei``:  maximise EI(θ, μ_best) (eq. 4.20) with μ_best = min_j E_q[Ĵ(θ_j)] and ξ·σ_f;
* ``cb``:  minimise E_q[Ĵ] + κ √V_q[Ĵ] (eq. 4.41), κ fixed;
* ``rcb``: the same with κ ~ N(kappa_mean, kappa_sd²) drawn per trial (4.3.4.2);
* ``eri``: maximise ERI(θ, κ, μ_best, s_best) (eq. 4.39), (μ_best, s_best) of the data point
  minimising E_q + κ√V_q (eq. 4.36-4.38), ξ·σ_f;
* ``random``: N0 uniform initial trials;
* ``vrts``, ``noise_info``, ``replicate``: exploration of the cost distribution for risk-seeking
  selection (issue 28, `varisk_cli.algorithms.exploration`): variable-risk Thompson sampling, the
  most uncertain log noise among policies CB(κ) could still pick, and replicates of such a θ.

ε-random sampling (4.3.4.2): with probability ``epsilon`` an ``ei``/``eri`` trial is drawn
uniformly instead (recorded as criterion ``random`` with ``info.epsilon_random``). So is a
model-based trial while fewer than `MIN_DATA` trials have a finite cost (``info.too_few_data``).

Batches (``batch: q > 1``, issue 15): each decision of a model-based phase proposes q trials,
which the runner evaluates together; members after the first optimise the criterion on the fit
of that decision conditioned on the earlier members (constant liar by default, or kriging
believer, `varisk_cli.algorithms.fantasies`); a member within `MIN_SEPARATION` of an earlier
member or a pending trial is rejected and the best distinct optimum taken (`_distinct`), so a
batch never hands out one θ twice. ``batch: 1`` is Alg. 2 as before, draw for draw.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from varisk_cli.algorithms.base import Algorithm, History, PhaseSpec, Proposal, check_batch
from varisk_cli.algorithms.exploration import EXPLORERS, candidate_set, propose_unit
from varisk_cli.algorithms.fantasies import DEFAULT_LIE, LIES, MIN_SEPARATION, Fantasised, nearest_pending
from varisk_cli.algorithms.random import random_proposals
from varisk_cli.algorithms.registry import register_algorithm
from varisk_cli.criteria import SPREADS
from varisk_cli.errors import UserError
from varisk_cli.modelling import (
    LOCAL_STARTS,
    RAW_SAMPLES,
    build_model,
    check_criterion,
    criterion_params,
    criterion_values,
    fit_model,
    optimize_criterion,
    predictive,
    to_feasible_theta,
    unit_box,
    usable_data,
)
from varisk_cli.policies.base import Policy

#: Fewest usable trials a model-based phase needs; fewer and the trial is drawn at random.
MIN_DATA = 2


class ModelBased(Algorithm):
    """Alg. 1/2 machinery shared by `VBO` and `BO`: model fit with warm start, criterion search.

    State carried between proposals: the last fitted model's ``state()`` (``snapshot``), used as
    the warm start of the next fit. A resumed run restores it, so it refits exactly as the
    uninterrupted run did. Randomness: ε draw, κ draw, model restarts and optimiser starts come
    from independent children of the proposal rng, in that fixed order.
    """

    default_model: ClassVar[dict[str, Any]] = {"kind": "vhgp", "restarts": 10}
    default_starts: ClassVar[int] = LOCAL_STARTS
    takes_pending: ClassVar[bool] = True

    def __init__(self, policy: Policy, settings: Mapping[str, Any], phases: list[PhaseSpec]) -> None:
        super().__init__(policy, settings, phases)
        self._state: dict[str, Any] | None = None
        self._data_theta = np.zeros((0, policy.dim))  # θ of the last fit's data, physical units
        self.model_settings = {**self.default_model, **dict(self.settings.get("model") or {})}
        build_model(self.model_settings)
        self.starts = int(self.settings.get("starts", self.default_starts))
        self.batch = check_batch(self.name, self.settings.get("batch", 1), phases)
        self.batch_lie = str(self.settings.get("batch_lie", DEFAULT_LIE))
        if self.batch_lie not in LIES:
            raise UserError("algorithm.batch_lie", f"unknown lie {self.batch_lie!r}",
                            f"choose one of {list(LIES)}: max (constant liar, default) or mean (kriging believer)",
                            self.batch_lie)
        known = set(self.phase_doc)
        for ph in phases:
            if ph.criterion not in known:
                raise UserError(f"algorithm.phases[{ph.index}].criterion",
                                f"{self.name} has no phase criterion {ph.criterion!r}",
                                f"choose one of {sorted(known)}", ph.criterion)
            alpha, spread = ph.settings.get("alpha"), ph.settings.get("spread")
            if alpha is not None and not 0.0 < float(alpha) < 1.0:
                raise UserError(f"algorithm.phases[{ph.index}].alpha", "the VaR/CVaR level must lie strictly "
                                "between 0 and 1", "e.g. alpha: 0.9 (the worst 10 % of outcomes)", alpha)
            if spread is not None and spread not in SPREADS:
                raise UserError(f"algorithm.phases[{ph.index}].spread", f"unknown spread {spread!r}",
                                f"choose one of {list(SPREADS)}", spread)
            if ph.criterion in EXPLORERS:
                _check_explorer(ph)

    def snapshot(self) -> dict[str, Any] | None:
        """The ``state()`` of the model fitted for the last proposal (None before the first fit)."""
        return None if self._state is None else dict(self._state)

    def restore(self, snapshot: Mapping[str, Any]) -> None:
        """Take a stored model state back as the warm start of the next fit (``--resume``)."""
        self._state = dict(snapshot)

    def fit(self, history: History, rng: np.random.Generator) -> tuple[Any, np.ndarray]:
        """Fit the model on the usable trials (warm start: the last state); returns (model, X_unit)."""
        theta, y, _ = usable_data(history)
        self._data_theta = theta
        X = unit_box(self.policy).to_unit(theta)
        model = fit_model(X, y, self.model_settings, rng=rng, warm_start=self._state)
        self._state = model.state()
        return model, X

    def propose(self, history: History, phase: PhaseSpec, n_max: int,
                rng: np.random.Generator, pending: np.ndarray | None = None) -> list[Proposal]:
        """``min(batch, n_max)`` model-based proposals (``random`` phases: ``n_max`` uniform ones).

        Member 0 is the proposal of ``batch: 1``, from the same rng children. Members j >= 1 take
        their ε, κ, optimiser and uniform draws from children of a second spawn of the decision's
        rng, and optimise the criterion on the one fit of the decision conditioned on members
        0..j−1 (`Fantasised`, lie ``batch_lie``), distinct from them (`_distinct`). ``pending``
        (k, D), physical units: trials of earlier decisions still without a cost (an external
        run); every member is conditioned on them and kept apart from them too, as from the
        batch's own earlier members.
        """
        r_eps, r_kappa, r_fit, r_opt, r_rand = rng.spawn(5)
        if phase.criterion == "random":
            return random_proposals(self.policy, max(1, n_max), r_rand)
        settings = {**{k: v[0] for k, v in self.phase_doc[phase.criterion].items()}, **phase.settings}
        n = max(1, min(self.batch, n_max))
        streams: list[list[np.random.Generator]] = [[r_eps, r_kappa, r_opt, r_rand]]
        streams += [child.spawn(4) for child in (rng.spawn(n - 1) if n > 1 else [])]
        fitted: list[tuple[Any, np.ndarray]] = []

        def fit_once() -> tuple[Any, np.ndarray]:
            if not fitted:
                fitted.append(self.fit(history, r_fit))
            return fitted[0]

        props: list[Proposal] = []
        outside = [] if pending is None else [np.asarray(t, dtype=float) for t in np.atleast_2d(pending)]
        for j, (re_, rk, ro, rr) in enumerate(streams):
            so_far = outside + [p.theta for p in props]
            prop = self._member(history, phase, settings, re_, rk, ro, rr, fit_once,
                                np.array(so_far) if so_far else None)
            if n > 1:
                prop.info.update({"batch_member": j, "batch_lie": self.batch_lie})
            props.append(prop)
        return props

    def _member(self, history: History, phase: PhaseSpec, settings: Mapping[str, Any],
                r_eps: np.random.Generator, r_kappa: np.random.Generator, r_opt: np.random.Generator,
                r_rand: np.random.Generator, fit_once: Any, pending: np.ndarray | None) -> Proposal:
        """One proposal; ``pending`` (k, D): the batch's earlier members, physical units."""
        eps = float(settings.get("epsilon", 0.0))
        kappa_draw = float(r_kappa.standard_normal())
        if r_eps.random() < eps:
            prop = random_proposals(self.policy, 1, r_rand)[0]
            prop.info = {"epsilon_random": True, "phase_criterion": phase.criterion}
            return prop
        if int(np.isfinite(history.cost).sum()) < MIN_DATA:
            prop = random_proposals(self.policy, 1, r_rand)[0]
            prop.info = {"too_few_data": True, "phase_criterion": phase.criterion}
            return prop
        crit, kappa = phase.criterion, float("nan")
        if crit in EXPLORERS:
            return self._explore(phase, settings, kappa_draw, r_opt, fit_once, pending)
        if crit == "rcb":
            kappa = float(settings.get("kappa_mean", 0.0)) + float(settings["kappa_sd"]) * kappa_draw
            crit = "cb"
        elif crit in ("cb", "eri"):
            kappa = float(settings["kappa"])
        model, X = fit_once()
        box = unit_box(self.policy)
        incumbents = X
        if pending is not None:
            F = box.to_unit(pending)
            model = Fantasised(model, F, self.batch_lie)
            incumbents = np.vstack([X, F])  # the fantasies count as data (Ginsbourger et al. 2010)
        params = criterion_params(crit, model, incumbents, kappa=0.0 if np.isnan(kappa) else kappa,
                                  xi=float(settings.get("xi", 0.0)), alpha=settings.get("alpha"),
                                  spread=settings.get("spread"))
        u, value = optimize_criterion(crit, model, params, self.policy, starts=self.starts, rng=r_opt,
                                      candidates=X)
        repeat: dict[str, Any] = {}
        if pending is not None and nearest_pending(u, incumbents[len(X):]) < MIN_SEPARATION:
            repeat = {"repeat_rejected": [float(v) for v in to_feasible_theta(self.policy, u)],
                      "repeat_value": value}
            u, value = self._distinct(crit, model, params, X, incumbents[len(X):], r_opt, u, value)
        theta = to_feasible_theta(self.policy, u)
        mean, sd = predictive(model, box.to_unit(theta)[None])
        info: dict[str, Any] = {"criterion_value": value, "pred_mean": float(mean[0]),
                                "pred_sd": float(sd[0]), "n_data": int(X.shape[0]), **repeat}
        info.update({k: v if isinstance(v, str) else float(v) for k, v in params.items()})
        return Proposal(theta=theta, criterion=phase.criterion, kappa=kappa, info=info)

    def _distinct(self, crit: str, model: Any, params: Mapping[str, Any], X: np.ndarray, F: np.ndarray,
                  rng: np.random.Generator, u: np.ndarray, value: float) -> tuple[np.ndarray, float]:
        """The best optimum of the criterion at least `MIN_SEPARATION` from every pending point.

        The criterion's optimum u (D,) lay within `MIN_SEPARATION` of a pending point of F (k, D)
        (unit space): a repeat, which a batch must not hand out (the lie did not move the optimum
        far enough, module docstring of `varisk_cli.algorithms.fantasies`). The criterion is
        valued on a candidate set (`RAW_SAMPLES` scrambled Sobol points, the data and points near
        them) of the points at least 2·`MIN_SEPARATION` from F, and the best is refined by SLSQP
        inside the ball around it that stays `MIN_SEPARATION` clear of F. Returns (u, value)
        unchanged when no candidate is that far from F (a box full of pending points).
        """
        C = candidate_set(self.policy, X, RAW_SAMPLES, rng)
        near = np.min(np.linalg.norm(C[:, None, :] - F[None], axis=2), axis=1)
        keep = near >= 2.0 * MIN_SEPARATION
        if not keep.any():
            return u, value
        C, near = C[keep], near[keep]
        vals = np.asarray(criterion_values(crit, model, params, C), dtype=float)
        if not np.isfinite(vals).any():
            return u, value
        i = int(np.nanargmax(vals) if check_criterion(crit).sense == "max" else np.nanargmin(vals))
        return optimize_criterion(crit, model, params, self.policy, starts=1, rng=rng, candidates=C[i][None],
                                  center=C[i], radius=float(near[i]) - MIN_SEPARATION, raw_samples=64)

    def _explore(self, phase: PhaseSpec, settings: Mapping[str, Any], kappa_draw: float, r_opt: np.random.Generator,
                 fit_once: Any, pending: np.ndarray | None) -> Proposal:
        """A ``vrts`` / ``noise_info`` / ``replicate`` proposal on the decision's fit (no fantasies:
        see `varisk_cli.algorithms.exploration` for what a batch member does instead)."""
        model, X = fit_once()
        box = unit_box(self.policy)
        kappa = float("nan")
        if phase.criterion == "vrts":
            kappa = float(settings.get("kappa_mean", 0.0)) + float(settings["kappa_sd"]) * kappa_draw
        u, record = propose_unit(phase.criterion, model, X, self.policy, settings, 0.0 if np.isnan(kappa) else kappa,
                                 r_opt, None if pending is None else box.to_unit(pending))
        if phase.criterion == "replicate":  # exactly the evaluated θ, not a round trip through the unit box
            theta = self._data_theta[int(np.argmin(np.linalg.norm(X - u[None], axis=1)))].copy()
        else:
            theta = to_feasible_theta(self.policy, u)
        mean, sd = predictive(model, box.to_unit(theta)[None])
        info: dict[str, Any] = {"pred_mean": float(mean[0]), "pred_sd": float(sd[0]), "n_data": int(X.shape[0]),
                                **record}
        return Proposal(theta=theta, criterion=phase.criterion, kappa=kappa, info=info)


def _check_explorer(ph: PhaseSpec) -> None:
    """The settings of a ``vrts`` / ``noise_info`` / ``replicate`` phase that can be wrong (exit 2)."""
    field = f"algorithm.phases[{ph.index}]"
    cand = ph.settings.get("candidates", 512)
    if isinstance(cand, bool) or not isinstance(cand, (int, np.integer)) or int(cand) < 1:
        raise UserError(f"{field}.candidates", "needs a whole number of at least 1 Sobol candidates",
                        "e.g. candidates: 512 (a power of two keeps the Sobol set balanced)", cand)
    if float(ph.settings.get("kappa_sd", 1.0)) < 0.0:
        raise UserError(f"{field}.kappa_sd", "the sd of the drawn κ must be >= 0", "e.g. kappa_sd: 1.5",
                        ph.settings.get("kappa_sd"))
    if float(ph.settings.get("kappa_min", -2.0)) > float(ph.settings.get("kappa_max", 2.0)):
        raise UserError(f"{field}.kappa_min", "kappa_min is above kappa_max",
                        "give the run's κ range with kappa_min <= kappa_max, e.g. -2 and 2",
                        [ph.settings.get("kappa_min"), ph.settings.get("kappa_max")])
    if float(ph.settings.get("beta", 2.0)) < 0.0:
        raise UserError(f"{field}.beta", "the bounds' width β must be >= 0", "e.g. beta: 2.0",
                        ph.settings.get("beta"))


STARTS_DOC = ("local SLSQP runs of the criterion search, from the best of 512 quasi-random points, the data "
              "and points near the best of them, all valued in one vectorised call (the thesis ran 25 random "
              "restarts, 4.3.1; this search finds the optimum at least as well, tests/test_criterion_search.py)")
_SPREAD_DOC = ("what the spread prices: total (thesis, V_q = c*² + E e^g), noise (the outcomes' "
               "spread E e^g only, not the model's uncertainty about the mean) or supported (the outcomes' "
               "spread with g at its one-sided bound μ ± σ against the criterion's side)")
_MODEL_DOC = "cost model: kind (vhgp | gp), restarts, log_ls_prior [mean, sd] of log length-scales"
BATCH_DOC = ("q: proposals per decision of a model-based phase, dispatched together (constant liar / "
             "kriging believer, algorithms/fantasies.py; members are distinct); 1: one at a time (Alg. 1/2)")
LIE_DOC = ("fantasy cost of a batch's pending trials: max (constant liar at the largest observed cost) or mean "
           "(kriging believer: only c*² shrinks, so EI/CB members repeat and are replaced by distinct optima)")


_CANDIDATES_DOC = ("scrambled Sobol points of the candidate set (plus the data and 4 points around each datum, "
                   "algorithms/exploration.py)")
#: Settings of variable-risk Thompson sampling (issue 28; also a BO phase).
VRTS_DOC: dict[str, tuple[Any, str]] = {
    "kappa_sd": (1.5, "κ ~ N(kappa_mean, kappa_sd²) drawn per trial; θ = argmin f + κ e^{g/2} of one joint "
                      "posterior draw (f, g) on the candidate set"),
    "kappa_mean": (0.0, "mean of the drawn κ"),
    "candidates": (512, _CANDIDATES_DOC),
    "epsilon": (0.0, "probability of a uniform random trial instead"),
}
INFO_DOC: dict[str, tuple[Any, str]] = {
    "kappa_min": (-2.0, "smallest κ the run's selections will use"),
    "kappa_max": (2.0, "largest κ the run's selections will use"),
    "beta": (2.0, "width of the bounds (a* ± β c*, μ* ± β σ*) that decide which policies CB(κ) could still pick"),
    "candidates": (512, _CANDIDATES_DOC + "; replicate: the evaluated θ only"),
    "epsilon": (0.0, "probability of a uniform random trial instead"),
}


@register_algorithm
class VBO(ModelBased):
    """Variational Bayesian optimisation, thesis Alg. 2 (see the module docstring)."""

    name = "vbo"
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {
        "model": ({"kind": "vhgp", "restarts": 10}, _MODEL_DOC),
        "starts": (LOCAL_STARTS, STARTS_DOC),
        "batch": (1, BATCH_DOC),
        "batch_lie": (DEFAULT_LIE, LIE_DOC),
    }
    phase_doc: ClassVar[dict[str, dict[str, tuple[Any, str]]]] = {
        "random": {},
        "ei": {
            "xi": (1.0, "exploration ξ, multiplied by the signal sd σ_f (Lizotte scaling, 2.3.2)"),
            "epsilon": (0.2, "probability of a uniform random trial instead (ε-random EI, 4.3.4.2)"),
        },
        "cb": {"kappa": (0.0, "risk factor κ of E + κ s (κ > 0 risk-averse), eq. 4.41"),
               "spread": ("total", _SPREAD_DOC)},
        "rcb": {
            "kappa_sd": (1.0, "κ ~ N(kappa_mean, kappa_sd²) drawn per trial (randomised CB, 4.3.4.2)"),
            "kappa_mean": (0.0, "mean of the randomised κ"),
            "spread": ("total", _SPREAD_DOC),
        },
        "var": {"alpha": (0.9, "level α: the α-quantile of the predictive cost (α > 0.5 risk-averse)"),
                "spread": ("total", _SPREAD_DOC)},
        "cvar": {"alpha": (0.9, "level α: mean cost of the worst 1 − α of outcomes"),
                 "spread": ("total", _SPREAD_DOC)},
        "eri": {
            "kappa": (0.0, "risk factor κ of the risk improvement, eq. 4.35"),
            "xi": (0.0, "exploration ξ, multiplied by σ_f"),
            "epsilon": (0.0, "probability of a uniform random trial instead"),
        },
        "vrts": VRTS_DOC,
        "noise_info": INFO_DOC,
        "replicate": INFO_DOC,
    }
