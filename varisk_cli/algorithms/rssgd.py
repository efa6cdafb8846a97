"""Risk-sensitive stochastic gradient descent (thesis Alg. 3, section 5.2).

Everything happens in the unit-scaled box u ∈ [0, 1]^D (5.3: "each policy parameter range was
scaled to [0, 1]"). Trial t executes u_t = u_c + z_t, z_t ~ N(0, Σ), from the current policy u_c.
Before the next trial the policy moves by (Alg. 3 steps c-e, eq. 5.14 with the 1/r̃ scaling)

    Δu = −(η / r̃_θ) (Ĵ_{θ+z} − J̃_θ + κ (r̃_{θ+z} − r̃_θ)) z,   η/r̃_θ clamped to ``step_range``,

where the local critic (J̃, r̃² = predictive mean and variance, eq. 4.9-4.10) is a VHGP (or GP)
fitted on the usable trials within unit distance ε = epsilon_factor·σ of u_c (ε-ball via
`scipy.spatial.cKDTree`). With fewer than ``min_neighbors`` trials in the ball (the first
trials) the critic falls back to a global baseline: J̃ = mean and r̃_θ = r̃_{θ+z} = sd (ddof 0)
of all usable costs, so the κ term vanishes and the update is plain weight perturbation
(eq. 5.4) with the sample mean as baseline. A trial without a finite cost leaves u_c unchanged.

z is the realised perturbation u_t − u_c: candidates u_c + z that leave the box or violate the
constraints are projected back onto the feasible set before they are executed, and so is every
updated policy. Perturbation covariance Σ = diag(sd²):

* ``isotropic``: sd_d = σ (Alg. 3);
* ``diagonal``: sd_d = ``sigma_diag[d]`` (Roberts & Tedrake per-parameter variances, 5.2.1);
* ``lengthscale``: sd_d = σ ℓ_d / (Π_k ℓ_k)^{1/D} with ℓ the local critic's length-scales, the
  ratio clipped to [0.2, 5] (thesis 7.1; isotropic while the critic is the global baseline).

Batches (``batch: q > 1``, issue 15): an update draws q perturbations z_1..z_q around the same
u_c, the runner evaluates them together, and the next update averages their terms,

    Δu = −(η / r̃_θ) (1/q') Σ_j (Ĵ_{θ+z_j} − J̃_θ + κ (r̃_{θ+z_j} − r̃_θ)) z_j,

over the q' members with a finite cost: the multi-sample weight-perturbation estimate with the
critic as the shared baseline (eq. 5.4 with a baseline, Williams 1992; 5.2.2), whose variance
falls as 1/q for the same step. The members record the decision (``info.batch``) that identifies
them. ``batch: 1`` is Alg. 3 as before, draw for draw.

State: the policy u_c used for a trial is stored, in physical units, in ``Proposal.info["center"]``
and read back from ``history.info`` of the phase's last trial; the critic's ``state()`` is the
snapshot (warm start of the next critic fit). `finalize` returns the final policy.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from scipy.spatial import cKDTree

from varisk_cli.algorithms.base import Algorithm, History, PhaseSpec, Proposal, check_batch
from varisk_cli.algorithms.random import random_proposals
from varisk_cli.algorithms.registry import register_algorithm
from varisk_cli.errors import UserError
from varisk_cli.modelling import (
    build_model,
    fit_model,
    predictive,
    project_feasible,
    unit_box,
    usable_data,
)
from varisk_cli.policies.base import Policy

Array = np.ndarray
PERTURBATIONS = ("isotropic", "diagonal", "lengthscale")


@dataclass
class CriticStep:
    """One Alg. 3 update: the new policy (unit space, (D,)) and the critic values it used."""

    center: Array
    j_tilde: float
    r_tilde: float
    r_tilde_z: float
    step: float
    critic: str
    n_local: int
    lengthscales: Array | None


@register_algorithm
class RSSGD(Algorithm):
    """Risk-sensitive stochastic gradient descent, thesis Alg. 3 (see the module docstring)."""

    name = "rssgd"
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {
        "model": ({"kind": "vhgp", "restarts": 10}, "local critic: kind (vhgp | gp), restarts, log_ls_prior"),
        "eta": (0.5, "step size η (5.3)"),
        "sigma": (0.075, "perturbation sd σ in the unit-scaled box (5.3)"),
        "epsilon_factor": (3.5, "neighbour radius ε = epsilon_factor·σ, unit-scaled distance (5.3)"),
        "step_range": ([0.01, 0.5], "clamp [lo, hi] of the scaled step η/r̃_θ (5.2.2, 5.3)"),
        "kappa": (0.0, "risk factor κ of F = J + κ r (κ > 0 risk-averse), eq. 5.3"),
        "theta0": ([], "initial policy, physical units; empty: the centre of the box"),
        "perturbation": ("isotropic", "isotropic | diagonal | lengthscale (see the module docstring)"),
        "sigma_diag": ([], "per-parameter perturbation sds (unit-scaled) for perturbation=diagonal"),
        "min_neighbors": (5, "fewest trials in the ε-ball for a local critic; fewer: global baseline"),
        "batch": (1, "q: perturbations per update, dispatched together and averaged in the update "
                     "(module docstring); 1: Alg. 3 as in the thesis"),
    }
    phase_doc: ClassVar[dict[str, dict[str, tuple[Any, str]]]] = {"rssgd": {}, "random": {}}

    def __init__(self, policy: Policy, settings: Mapping[str, Any], phases: list[PhaseSpec]) -> None:
        super().__init__(policy, settings, phases)
        s = self.settings
        self.model_settings = {"kind": "vhgp", "restarts": 10, **dict(s.get("model") or {})}
        build_model(self.model_settings)
        self.eta = float(s.get("eta", 0.5))
        self.sigma = float(s.get("sigma", 0.075))
        self.epsilon = float(s.get("epsilon_factor", 3.5)) * self.sigma
        lo, hi = (float(v) for v in s.get("step_range", [0.01, 0.5]))
        if not 0 < lo <= hi:
            raise UserError("algorithm.step_range", "needs 0 < lo <= hi", "e.g. [0.01, 0.5]", [lo, hi])
        self.step_range = (lo, hi)
        self.kappa = float(s.get("kappa", 0.0))
        self.min_neighbors = int(s.get("min_neighbors", 5))
        self.batch = check_batch(self.name, s.get("batch", 1), phases)
        self.perturbation = str(s.get("perturbation", "isotropic"))
        if self.perturbation not in PERTURBATIONS:
            raise UserError("algorithm.perturbation", f"unknown perturbation {self.perturbation!r}",
                            f"choose one of {list(PERTURBATIONS)}", self.perturbation)
        self.sigma_diag = np.asarray(s.get("sigma_diag") or [], dtype=float)
        if self.perturbation == "diagonal" and self.sigma_diag.shape != (policy.dim,):
            raise UserError("algorithm.sigma_diag", f"perturbation=diagonal needs {policy.dim} sds",
                            "give one unit-scaled sd per policy parameter", list(self.sigma_diag))
        self.box = unit_box(policy)
        theta0 = s.get("theta0") or []
        t0 = 0.5 * (policy.lower + policy.upper) if len(theta0) == 0 else np.asarray(theta0, dtype=float)
        if t0.shape != (policy.dim,):
            raise UserError("algorithm.theta0", f"needs {policy.dim} values", "give one value per "
                            "policy parameter, or leave it empty for the centre of the box", list(t0))
        self.theta0 = project_feasible(policy, t0)
        self._state: dict[str, Any] | None = None

    def snapshot(self) -> dict[str, Any] | None:
        """``state()`` of the local critic fitted for the last proposal (None while it is global)."""
        return None if self._state is None else dict(self._state)

    def restore(self, snapshot: Mapping[str, Any]) -> None:
        """The stored critic state becomes the warm start of the next critic fit."""
        self._state = dict(snapshot)

    def _feasible_unit(self, u: Array) -> Array:
        theta = project_feasible(self.policy, self.box.from_unit(np.clip(u, 0.0, 1.0)))
        return self.box.to_unit(theta)

    def critic(self, history: History, center_u: Array, rng: np.random.Generator
               ) -> tuple[Any | None, int]:
        """The local critic around ``center_u``: a model fitted on the ε-ball, or None (global)."""
        theta, y, _ = usable_data(history)
        if y.size == 0:
            return None, 0
        X = self.box.to_unit(theta)
        near = np.asarray(cKDTree(X).query_ball_point(center_u, r=self.epsilon), dtype=int)
        if near.size < self.min_neighbors:
            return None, int(near.size)
        near.sort()
        model = fit_model(X[near], y[near], self.model_settings, rng=rng, warm_start=self._state)
        self._state = model.state()
        return model, int(near.size)

    def update(self, history: History, phase_index: int, rng: np.random.Generator) -> CriticStep:
        """The policy after the phase's last trial (Alg. 3 steps c-e); θ0 before the first one."""
        rows = np.flatnonzero(history.phase == phase_index)
        if rows.size == 0:
            return CriticStep(self.box.to_unit(self.theta0), np.nan, np.nan, np.nan, 0.0, "none", 0, None)
        last = int(rows[-1])
        if "batch" in history.info[last]:  # the members of the last batch (same decision)
            members = [int(i) for i in rows if history.info[int(i)].get("batch") == history.info[last]["batch"]]
        else:
            members = [last]
        center = self.box.to_unit(np.asarray(history.info[last]["center"], dtype=float))
        Z = np.array([self.box.to_unit(history.theta[i]) - center for i in members])
        j_hat = history.cost[members].astype(float)
        model, n_local = self.critic(history, center, rng)
        if model is None:
            y = history.cost[np.isfinite(history.cost)]
            j_tilde = float(np.mean(y)) if y.size else np.nan
            r_tilde = float(np.std(y)) if y.size else np.nan
            r_z = np.full(len(members), r_tilde)
            kind, ls = "global", None
        else:
            mean, sd = predictive(model, np.vstack([center, center + Z]))
            j_tilde, r_tilde, r_z = float(mean[0]), float(sd[0]), sd[1:]
            kind, ls = "local", np.asarray(model.lengthscales_, dtype=float)
        r_tilde_z = float(r_z[0]) if len(members) == 1 else float(np.mean(r_z))
        lo, hi = self.step_range
        step = hi if not r_tilde > 0 else float(np.clip(self.eta / r_tilde, lo, hi))
        ok = np.isfinite(j_hat)
        if not ok.any():
            return CriticStep(center, j_tilde, r_tilde, r_tilde_z, 0.0, kind, n_local, ls)
        if len(members) == 1:  # Alg. 3 (eq. 5.14), exactly as before batches existed
            delta = -step * (float(j_hat[0]) - j_tilde + self.kappa * (float(r_z[0]) - r_tilde)) * Z[0]
        else:  # the average over the batch's finite members (module docstring)
            terms = (j_hat[ok] - j_tilde + self.kappa * (r_z[ok] - r_tilde))[:, None] * Z[ok]
            delta = -step * terms.mean(axis=0)
        return CriticStep(self._feasible_unit(center + delta), j_tilde, r_tilde, r_tilde_z, step, kind,
                          n_local, ls)

    def perturbation_sd(self, lengthscales: Array | None) -> Array:
        """Per-dimension sd of z (D,) for the configured perturbation."""
        if self.perturbation == "diagonal":
            return self.sigma_diag.copy()
        if self.perturbation == "lengthscale" and lengthscales is not None:
            log_ls = np.log(lengthscales)
            return self.sigma * np.clip(np.exp(log_ls - log_ls.mean()), 0.2, 5.0)
        return np.full(self.policy.dim, self.sigma)

    def propose(self, history: History, phase: PhaseSpec, n_max: int,
                rng: np.random.Generator) -> list[Proposal]:
        """``min(batch, n_max)`` perturbed trials θ + z_j around the updated policy (``random``
        phases: ``n_max`` uniform); z_j is row j of one (q, D) standard-normal draw."""
        r_fit, r_z, r_rand = rng.spawn(3)
        if phase.criterion == "random":
            return random_proposals(self.policy, max(1, n_max), r_rand)
        st = self.update(history, phase.index, r_fit)
        n = max(1, min(self.batch, n_max))
        sd = self.perturbation_sd(st.lengthscales)
        zs = [r_z.standard_normal(self.policy.dim) * sd] if n == 1 else list(
            r_z.standard_normal((n, self.policy.dim)) * sd)
        center = [float(v) for v in self.box.from_unit(st.center)]
        props = []
        for j, z in enumerate(zs):
            theta = self.box.from_unit(self._feasible_unit(st.center + z))
            info: dict[str, Any] = {"center": center, "critic": st.critic, "n_local": st.n_local,
                                    "j_tilde": st.j_tilde, "r_tilde": st.r_tilde, "r_tilde_z": st.r_tilde_z,
                                    "step": st.step}
            if n > 1:
                info.update({"batch": len(history), "batch_member": j})
            props.append(Proposal(theta=theta, criterion="rssgd", kappa=self.kappa, info=info))
        return props

    def finalize(self, history: History, rng: np.random.Generator) -> list[dict[str, Any]]:
        """The learned policy: the update after the last trial of the last ``rssgd`` phase."""
        phases = [p for p in self.phases if p.criterion == "rssgd"]
        if not phases or not np.any(history.phase == phases[-1].index):
            return []
        st = self.update(history, phases[-1].index, rng)
        return [{"label": "rssgd-policy", "theta": self.box.from_unit(st.center), "criterion": "rssgd",
                 "kappa": self.kappa, "pred_mean": st.j_tilde, "pred_sd": st.r_tilde}]
