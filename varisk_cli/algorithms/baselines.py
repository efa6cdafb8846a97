"""Baselines the thesis' methods are compared with: CMA-ES and replicate-based mean–variance BO.

(Uniform random search, the third baseline, is `varisk_cli.algorithms.random`.)

The mean–variance BO follows RAHBO (Makarova et al. 2021, "Risk-averse heteroscedastic Bayesian
optimization"), transcribed to cost minimisation; see `MeanVarianceBO`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import cma
import numpy as np

from varisk_cli.algorithms.base import Algorithm, History, PhaseSpec, Proposal
from varisk_cli.algorithms.random import random_proposals
from varisk_cli.algorithms.registry import register_algorithm
from varisk_cli.modelling import (
    build_model,
    fit_model,
    project_feasible,
    to_feasible_theta,
    unit_box,
    unit_constraints,
)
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
    no_batch = "its batch is a generation: set algorithm.popsize (λ) instead"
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
        if dim == 1:
            # cma (4.x) caps each std at a third of the bound range by rescaling sigma_vec, which
            # raises "not yet initialized" in 1-D; the bound handling alone keeps samples in [0, 1].
            opts["maxstd"] = np.inf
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


def replicate_groups(history: History) -> tuple[Array, Array, Array, Array]:
    """Trials grouped by identical θ (replicates), with their sample statistics.

    Returns:
        theta (G, D) of the groups, n (G,) usable replicates, mean (G,), var (G,) (ddof 1, NaN
        for groups with fewer than two usable costs).
    """
    ok = np.isfinite(history.cost)
    if not ok.any():
        d = history.theta.shape[1]
        return np.zeros((0, d)), np.zeros(0, int), np.zeros(0), np.zeros(0)
    theta, inv = np.unique(history.theta[ok], axis=0, return_inverse=True)
    inv = np.asarray(inv).ravel()
    y = history.cost[ok]
    n = np.bincount(inv, minlength=theta.shape[0])
    mean = np.bincount(inv, weights=y, minlength=theta.shape[0]) / n
    ss = np.bincount(inv, weights=(y - mean[inv]) ** 2, minlength=theta.shape[0])
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.where(n >= 2, ss / np.maximum(n - 1, 1), np.nan)
    return theta, n, mean, var


@register_algorithm
class MeanVarianceBO(Algorithm):
    """Replicate-based mean–variance BO in the style of RAHBO, for costs (minimisation).

    Every proposed θ is executed ``repeats`` (= r) times in a row. From the groups of replicates
    (identical θ, `replicate_groups`) with at least two usable costs, two GPs are fitted in
    unit-scaled θ: f on the sample means m̂_g and h on the log sample variances log ŝ²_g. The next
    θ minimises the optimistic mean–variance bound

        a(θ) = [μ_f(θ) − β σ_f(θ)] + α exp(μ_h(θ) − β σ_h(θ)),

    μ, σ² the latent posterior mean and variance of each GP (RAHBO's UCB_f − α·LCB_var with the
    signs turned for a cost: a lower confidence bound on the mean plus α times a lower confidence
    bound on the variance, which is exp of the lower bound on log-variance). α weighs variance
    (cost² units) against mean; β is the exploration width. Phase ``random`` draws θ uniformly
    (each also repeated r times); a ``mv`` trial falls back to a random θ while fewer than two
    groups have a variance. `finalize` reports the evaluated θ minimising μ_f + α exp(μ_h) (RAHBO's
    reported point: the best posterior mean–variance trade-off among the evaluated inputs).

    State: ``info`` records ``group`` and ``rep`` per trial, so an interrupted replicate set is
    completed on resume; the snapshot holds both GP states (keys prefixed ``mean.`` and
    ``logvar.``), the warm starts of the next fits.
    """

    name = "mvbo"
    no_batch = ("its batch is the r replicates of each θ, dispatched together: set algorithm.repeats instead "
                "(several θ per decision are not implemented for its replicate-based models)")
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {
        "model": ({"kind": "gp", "restarts": 10}, "settings of both GPs (kind gp; restarts, log_ls_prior)"),
        "repeats": (5, "r: rollouts of every proposed θ"),
        "alpha": (1.0, "risk weight α: minimise E + α·V"),
        "beta": (2.0, "confidence-bound width β (exploration)"),
        "starts": (25, "random restarts of the acquisition optimisation"),
    }
    phase_doc: ClassVar[dict[str, dict[str, tuple[Any, str]]]] = {"random": {}, "mv": {}}

    def __init__(self, policy: Policy, settings: Mapping[str, Any], phases: list[PhaseSpec]) -> None:
        super().__init__(policy, settings, phases)
        s = self.settings
        self.model_settings = {"kind": "gp", "restarts": 10, **dict(s.get("model") or {})}
        build_model(self.model_settings)
        self.repeats = max(1, int(s.get("repeats", 5)))
        self.alpha = float(s.get("alpha", 1.0))
        self.beta = float(s.get("beta", 2.0))
        self.starts = int(s.get("starts", 25))
        self.box = unit_box(policy)
        self._states: dict[str, dict[str, Any]] = {}

    def snapshot(self) -> dict[str, Any] | None:
        """Both GP states, flattened with ``mean.`` / ``logvar.`` key prefixes (None before a fit)."""
        if not self._states:
            return None
        return {f"{k}.{key}": v for k, st in self._states.items() for key, v in st.items()}

    def restore(self, snapshot: Mapping[str, Any]) -> None:
        """Split a stored snapshot back into the two warm-start states."""
        self._states = {}
        for key, v in snapshot.items():
            head, _, rest = key.partition(".")
            if head in ("mean", "logvar") and rest:
                self._states.setdefault(head, {})[rest] = v

    def fit(self, history: History, rng: np.random.Generator) -> tuple[Any, Any, Array, Array] | None:
        """(mean GP, log-variance GP, unit θ of the groups (G, D), group means (G,)), or None."""
        theta, _, mean, var = replicate_groups(history)
        ok = np.isfinite(var)
        if ok.sum() < 2:
            return None
        X = self.box.to_unit(theta[ok])
        r_f, r_h = rng.spawn(2)
        f = fit_model(X, mean[ok], self.model_settings, rng=r_f, warm_start=self._states.get("mean"))
        logv = np.log(np.maximum(var[ok], 1e-12 * max(1.0, float(np.max(var[ok])))))
        h = fit_model(X, logv, self.model_settings, rng=r_h, warm_start=self._states.get("logvar"))
        self._states = {"mean": f.state(), "logvar": h.state()}
        return f, h, X, mean[ok]

    def acquisition(self, f: Any, h: Any, X: Array, grad: bool = False) -> tuple[Array, Array | None]:
        """a(θ) of the class docstring at unit X (M, D): values (M,), gradient (M, D) or None."""
        mf, mh = f.moments(X, grad=grad), h.moments(X, grad=grad)
        sf, sh = np.sqrt(np.maximum(mf.c2, 1e-300)), np.sqrt(np.maximum(mh.c2, 1e-300))
        ev = np.exp(mh.a - self.beta * sh)
        val = mf.a - self.beta * sf + self.alpha * ev
        if not grad:
            return val, None
        assert mf.da is not None and mf.dc2 is not None and mh.da is not None and mh.dc2 is not None
        g = (mf.da - self.beta * mf.dc2 / (2.0 * sf[:, None])
             + self.alpha * ev[:, None] * (mh.da - self.beta * mh.dc2 / (2.0 * sh[:, None])))
        return val, g

    def _acquisition_at(self, f: Any, h: Any, u: Array) -> tuple[float, Array]:
        val, g = self.acquisition(f, h, u[None, :], grad=True)
        assert g is not None
        return float(val[0]), g[0]

    def propose(self, history: History, phase: PhaseSpec, n_max: int,
                rng: np.random.Generator) -> list[Proposal]:
        """The outstanding replicates of the current θ, or the first replicates of a new θ."""
        from varisk_cli.optim import NoFeasiblePoint, optimize

        r_fit, r_opt, r_rand = rng.spawn(3)
        rows = np.flatnonzero(history.phase == phase.index)
        n = max(1, n_max)
        if rows.size:
            last = history.info[int(rows[-1])]
            group = int(last.get("group", -1))
            done = int(np.sum([int(history.info[i].get("group", -2)) == group for i in rows]))
            if done < self.repeats:
                theta = history.theta[int(rows[-1])].copy()
                return [Proposal(theta=theta.copy(), criterion=phase.criterion,
                                 info={"group": group, "rep": done + i})
                        for i in range(min(n, self.repeats - done))]
            group += 1
        else:
            group = 0
        theta = None
        if phase.criterion == "mv":
            fitted = self.fit(history, r_fit)
            if fitted is not None:
                f, h, X, _ = fitted
                cfun, m = unit_constraints(self.policy)
                vals, _ = self.acquisition(f, h, X)
                best = X[int(np.argmin(vals))]
                try:
                    res = optimize(lambda u: self._acquisition_at(f, h, u),
                                   np.zeros(self.policy.dim), np.ones(self.policy.dim), constraints=cfun,
                                   n_constraints=m, starts=self.starts, rng=r_opt, x0=best[None, :],
                                   batch_fun=lambda U: self.acquisition(f, h, U)[0])
                    u = res.x if res.feasible and res.f <= float(vals.min()) else best
                except NoFeasiblePoint:
                    u = best
                theta = to_feasible_theta(self.policy, u)
        if theta is None:
            theta = random_proposals(self.policy, 1, r_rand)[0].theta
        return [Proposal(theta=theta.copy(), criterion=phase.criterion, info={"group": group, "rep": i})
                for i in range(min(n, self.repeats))]

    def finalize(self, history: History, rng: np.random.Generator) -> list[dict[str, Any]]:
        """The evaluated θ with the lowest posterior mean + α·exp(log-variance mean)."""
        fitted = self.fit(history, rng)
        if fitted is None:
            return []
        f, h, X, _ = fitted
        mf, mh = f.moments(X), h.moments(X)
        score = mf.a + self.alpha * np.exp(mh.a)
        i = int(np.argmin(score))
        return [{"label": "mvbo-best", "theta": to_feasible_theta(self.policy, X[i]), "criterion": "mv",
                 "kappa": float("nan"), "pred_mean": float(mf.a[i]), "pred_sd": float(np.exp(0.5 * mh.a[i])),
                 "score": float(score[i])}]
