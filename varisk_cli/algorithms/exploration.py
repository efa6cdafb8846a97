"""Exploration of the cost *distribution* for risk-seeking selection (issue 28): three phase rules.

The thesis' EI (eq. 4.20) samples where the *mean* is low, so a run's data rarely contain the
high-variance policies a risk-seeking user (κ < 0) wants, and CB(κ < 0) on such data picks where
the model extrapolates. These rules spend trials where a policy might be the best for *some*
attitude to risk. Each works on a finite candidate set (`candidate_set`: a scrambled Sobol set of
the unit box plus points around the data, infeasible ones dropped) and returns a unit-space θ:

* ``vrts`` — variable-risk Thompson sampling: per trial κ ~ N(kappa_mean, kappa_sd²) and one joint
  posterior draw (f, g) of the latent cost and log noise variance on the candidates
  (`varisk_cli.models.posterior.joint_sample`), θ = argmin f + κ·e^{g/2}. The draw's f and g are
  the model's beliefs about the mean and the spread, so a θ is proposed with the posterior
  probability that it is the CB(κ) optimum for the drawn κ (Thompson 1933; Russo & Van Roy 2014).
* ``noise_info`` — information about the noise: among candidates whose CB(κ) could still be
  optimal for some κ in [kappa_min, kappa_max] (`plausible`), the one whose log noise variance
  is most uncertain (largest σ*², eq. 4.10's g-variance).
* ``replicate`` — the same rule restricted to the evaluated θ: a new rollout of a promising θ
  where the spread is least known (MV-BO's replicates, only where they pay).

Batches (``batch: q``): ``vrts`` members take independent draws of κ and (f, g) (batch Thompson
sampling, Kandasamy et al. 2018); ``noise_info`` members skip candidates within `PENDING_RADIUS`
of the batch's earlier members (a pending trial says nothing about g until it is told, so the
same θ would win again); ``replicate`` members may repeat a θ (that is what a replicate is).

Pure numpy/scipy: no mujoco, h5py, typer, rich or pydantic.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from varisk_cli.models.posterior import joint_sample, noise_sd
from varisk_cli.policies.base import Policy
from varisk_cli.scaling import UnitBox

Array = np.ndarray

#: The phase criteria this module proposes for.
EXPLORERS = ("vrts", "noise_info", "replicate")
#: Points drawn around each data point for the candidate set, and their sd (unit box).
LOCAL_PER_POINT = 4
LOCAL_SD = 0.05
#: κ values on [kappa_min, kappa_max] at which `plausible` tests optimality.
KAPPA_GRID = 9
#: Unit distance within which a ``noise_info`` batch member skips a pending candidate.
PENDING_RADIUS = 0.05


def candidate_set(policy: Policy, X_data: Array, n_sobol: int, rng: np.random.Generator) -> Array:
    """Unit-space candidates (K, D): ``n_sobol`` scrambled Sobol points, the data points, and
    `LOCAL_PER_POINT` Gaussian perturbations (sd `LOCAL_SD`) of each, clipped to the box; rows
    violating the policy's constraints are dropped (data points are feasible already)."""
    D = policy.dim
    from scipy.stats import qmc  # ~0.5 s of imports: only where a phase draws Thompson samples

    sobol = qmc.Sobol(d=D, scramble=True, seed=rng).random(int(n_sobol))
    X_data = np.atleast_2d(np.asarray(X_data, dtype=float)).reshape(-1, D)
    local = np.repeat(X_data, LOCAL_PER_POINT, axis=0)
    local = np.clip(local + LOCAL_SD * rng.standard_normal(local.shape), 0.0, 1.0)
    extra = np.vstack([sobol, local])
    if policy.n_constraints:
        box = UnitBox(policy.lower, policy.upper)
        ok = np.array([not policy.violation(box.from_unit(u)) for u in extra], dtype=bool)
        extra = extra[ok]
    return np.vstack([X_data, extra])


def thompson(model: Any, C: Array, kappa: float, rng: np.random.Generator) -> tuple[int, dict[str, float]]:
    """Index into C (K, D) of argmin f + κ·e^{g/2} for one joint draw (f, g), and the drawn values."""
    f, g = joint_sample(model, C, rng, 1)
    score = f[0] + float(kappa) * noise_sd(g[0])
    i = int(np.argmin(score))
    return i, {"sample_f": float(f[0, i]), "sample_noise_sd": float(noise_sd(g[0, i])),
               "sample_cb": float(score[i])}


def plausible(model: Any, C: Array, kappa_min: float, kappa_max: float, beta: float) -> Array:
    """Mask (K,): candidates whose CB(κ) = E + κ·sd_noise could be optimal for some κ on a grid of
    [kappa_min, kappa_max]: the optimistic bound (f at a* − β c*, g at μ* ∓ β σ* on κ's side) lies
    at or below the smallest pessimistic bound over C."""
    m = model.moments(C)
    c, s = np.sqrt(np.maximum(m.c2, 0.0)), np.sqrt(np.maximum(m.s2, 0.0))
    lo_sd, hi_sd = noise_sd(m.mu - beta * s), noise_sd(m.mu + beta * s)
    ok = np.zeros(len(C), dtype=bool)
    for k in np.linspace(float(kappa_min), float(kappa_max), KAPPA_GRID):
        opt = m.a - beta * c + k * (hi_sd if k < 0 else lo_sd)
        pes = m.a + beta * c + k * (lo_sd if k < 0 else hi_sd)
        ok |= opt <= np.min(pes)
    return ok


def propose_unit(criterion: str, model: Any, X_data: Array, policy: Policy, settings: Mapping[str, Any],
                 kappa: float, rng: np.random.Generator, pending: Array | None = None) -> tuple[Array, dict[str, Any]]:
    """One unit-space θ (D,) by ``criterion`` (one of `EXPLORERS`, module docstring) and its record.

    Args:
        model: fitted GP/VHGP on X_data (N, D) unit-scaled. kappa: the drawn κ (``vrts`` only).
        settings: the phase's settings (``candidates``, ``kappa_min``, ``kappa_max``, ``beta``).
        pending: unit-space earlier members of the batch (k, D), or None.
    """
    r_cand, r_draw = rng.spawn(2)
    if criterion == "replicate":
        C = np.atleast_2d(np.asarray(X_data, dtype=float))
    else:
        C = candidate_set(policy, X_data, int(settings.get("candidates", 512)), r_cand)
    if criterion == "vrts":
        i, info = thompson(model, C, kappa, r_draw)
        return C[i].copy(), {**info, "n_candidates": len(C)}
    mask = plausible(model, C, float(settings.get("kappa_min", -2.0)), float(settings.get("kappa_max", 2.0)),
                     float(settings.get("beta", 2.0)))
    if criterion == "noise_info" and pending is not None and len(pending):
        near = np.min(np.linalg.norm(C[:, None, :] - np.atleast_2d(pending)[None], axis=2), axis=1)
        mask &= near > PENDING_RADIUS
    if not mask.any():  # nothing plausible left: the most uncertain of all candidates
        mask = np.ones(len(C), dtype=bool)
    s2 = np.asarray(model.moments(C).s2, dtype=float)
    i = int(np.flatnonzero(mask)[np.argmax(s2[mask])])
    return C[i].copy(), {"g_var": float(s2[i]), "n_plausible": int(mask.sum()), "n_candidates": len(C)}
