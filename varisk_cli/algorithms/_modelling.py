"""Helpers shared by the model-based algorithms and offline selection.

Projection onto the feasible set, the unit box, model fitting with warm starts, and multi-start
optimisation of a selection criterion over the unit box under the policy's constraints.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize as sopt

from varisk_cli.policies.base import Policy

Array = np.ndarray


def project_feasible(policy: Policy, theta: Array) -> Array:
    """The feasible θ closest to ``theta`` in unit-scaled distance.

    Solves min_θ Σ_d ((θ_d − θ0_d)/(u_d − l_d))² s.t. l <= θ <= u, c(θ) <= 0 with SLSQP
    (box-only policies: a clip). Returns ``theta`` itself when it is already feasible.

    Args:
        theta: shape (D,), physical units.

    Returns:
        shape (D,), feasible (raises ``RuntimeError`` if SLSQP finds no feasible point).
    """
    theta0 = np.clip(np.asarray(theta, dtype=float), policy.lower, policy.upper)
    if policy.n_constraints == 0 or not policy.violation(theta0):
        return theta0
    span = policy.upper - policy.lower

    def obj(t: Array) -> tuple[float, Array]:
        r = (t - theta0) / span
        return float(r @ r), 2.0 * r / span

    cons = {"type": "ineq", "fun": lambda t: -policy.constraints(t)[0],
            "jac": lambda t: -policy.constraints(t)[1]}
    best = None
    for start in (theta0, 0.5 * (policy.lower + policy.upper)):
        res = sopt.minimize(obj, start, jac=True, method="SLSQP", constraints=[cons],
                            bounds=list(zip(policy.lower, policy.upper, strict=True)),
                            options={"maxiter": 200, "ftol": 1e-12})
        cand = np.clip(res.x, policy.lower, policy.upper)
        if not policy.violation(cand, tol=1e-9) and (best is None or obj(cand)[0] < obj(best)[0]):
            best = cand
    if best is None:
        raise RuntimeError(f"could not project {theta0} onto the feasible set of the policy")
    return best
