"""Batch proposals for the model-based algorithms: the cost model conditioned on pending trials.

A batch of q proposals per decision (``algorithm.batch``) is built greedily, one member at a
time, by the *kriging believer* / *constant liar* heuristics of Ginsbourger, Le Riche & Carraro,
"Kriging is well-suited to parallelize optimization" (2010, in *Computational Intelligence in
Expensive Optimization Problems*, sections 3.1-3.2): the j-th member optimises the phase's
criterion on the model that *pretends* members 1..j−1 have already been observed, each with a
fantasy cost ("lie") L_i, with the hyperparameters of the one fit of that decision held fixed.

`Fantasised` is that model. Its latent cost f is the base model's posterior (GP eq. 2.13-2.14;
VHGP eq. 4.9, with A = K_f + R of section 4.2.1) further conditioned on the pending points F
(k, D), observed with noise variances r_F = E[e^{g(F)}] (the base model's expected noise there,
eq. 4.10; σ_n² for a GP). With C(x, x') = k(x, x') − k(x, X) A⁻¹ k(X, x') the base posterior
covariance and S = C(F, F) + diag(r_F), in standardised units,

    a_F(x)  = a(x) + C(x, F) S⁻¹ (L − a(F)),
    c²_F(x) = c²(x) − C(x, F) S⁻¹ C(F, x),

the usual Gaussian conditioning (Rasmussen & Williams 2006, eq. 2.19 applied to the posterior).
The lie is ``max`` (default) — L = the largest observed cost, Ginsbourger's CL-max: the mean
also rises near pending points, which pushes the next member away — or ``mean`` — L = a(F), the
kriging believer: the mean is unchanged and only the latent variance c*² shrinks near pending
points. The log-noise posterior (μ*, σ*²) is left as it is: a lie says nothing about the noise.

What this means per criterion (documented in the README): EI and ERI lose improvement near
pending points under ``max``; under ``mean`` only through c*², which a noisy model's
v*² = c*² + e^g (eqs. 4.20-4.30) barely feels, so EI proposed the pending θ again (measured:
37-39 of 54 q = 4 EI members repeated an earlier member, experiments/batch_proposals/README.md);
CB(κ) with κ >= 0 rewards a smaller c*², so under ``mean`` it proposes the same θ again;
``rcb`` draws a new κ for every member. Neither lie guarantees distinct members (``max`` too
repeated an earlier member's θ in 2 of 54 members on the 1-D two-minima problem), so whatever the lie a member within `MIN_SEPARATION` of a pending point is rejected and the best
distinct optimum taken instead (`varisk_cli.algorithms.vbo.ModelBased`). Gradients (for the
criterion optimiser) follow from ∂C(x, F)/∂x = ∂k(x, F)/∂x − ∂k(x, X)/∂x · A⁻¹ k(X, F) with
`se_input_grad` (eqs. 4.29-4.30).

Pure numpy/scipy: no mujoco, h5py, typer, rich or pydantic.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import cho_solve, solve_triangular

from varisk_cli.models.base import Moments
from varisk_cli.models.kernels import se, se_input_grad

Array = np.ndarray

#: The lies a batch can tell about its pending trials (``algorithm.batch_lie``); the first is the default.
LIES = ("max", "mean")
#: Default lie: the constant liar (CL-max), which moves the mean as well as c*² (module docstring).
DEFAULT_LIE = LIES[0]
#: Unit-space (Euclidean) distance within which a batch member counts as a repeat of a pending
#: point (an earlier member or an outstanding trial) and is replaced by a distinct optimum.
MIN_SEPARATION = 0.01


def nearest_pending(u: Array, F: Array) -> float:
    """Unit-space distance from u (D,) to the nearest pending point of F (k, D); inf when k = 0."""
    F = np.atleast_2d(np.asarray(F, dtype=float))
    return float(np.min(np.linalg.norm(F - np.asarray(u, dtype=float)[None], axis=1))) if len(F) else float("inf")


def _latent_kernel(model: Any) -> tuple[Array, float, Array]:
    """(Cholesky factor of A = K_f + R, log σ_f, log ℓ_f) of a fitted GP or VHGP, standardised units."""
    if hasattr(model, "LA_"):  # VHGP: A = K_f + R, section 4.2.1
        return model.LA_, float(model.log_sf_), np.asarray(model.log_ls_f_, dtype=float)
    return model.L_, float(model.log_sf_), np.asarray(model.log_ls_, dtype=float)  # GP: K + σ_n² I


class Fantasised:
    """A fitted GP/VHGP conditioned on pending points F with fantasy costs (see the module docstring).

    Exposes what the criteria and `varisk_cli.modelling` use of a model: ``moments(X, grad)``,
    ``signal_sd_`` and ``lengthscales_``.

    Args:
        model: a fitted `GP` or `VHGP`.
        pending_unit: unit-scaled pending points F, shape (k, D), k >= 1.
        lie: ``max`` (constant liar at the largest observed cost, default) or ``mean`` (kriging believer).
    """

    def __init__(self, model: Any, pending_unit: Array, lie: str = DEFAULT_LIE) -> None:
        if lie not in LIES:
            raise ValueError(f"unknown lie {lie!r}; choose one of {LIES}")
        self.base = model
        self.signal_sd_ = model.signal_sd_
        self.lengthscales_ = model.lengthscales_
        self.F = np.atleast_2d(np.asarray(pending_unit, dtype=float))
        self.L, self.log_sf, self.log_ls = _latent_kernel(model)
        self.X = np.asarray(model.X_, dtype=float)
        self.sd = float(model.std_.sd_)
        mF = model.moments(self.F)
        r_F = np.maximum(mF.noise_var / self.sd**2, 1e-12)
        K_XF = se(self.X, self.F, self.log_sf, self.log_ls)
        self.V_F = solve_triangular(self.L, K_XF, lower=True, check_finite=False)
        self.B = cho_solve((self.L, True), K_XF, check_finite=False)  # A⁻¹ k(X, F), (N, k)
        S = se(self.F, None, self.log_sf, self.log_ls) - self.V_F.T @ self.V_F + np.diag(r_F)
        S = 0.5 * (S + S.T)
        self.L_S = np.linalg.cholesky(S + 1e-10 * np.trace(S) / len(S) * np.eye(len(S)))
        lie_cost = mF.a if lie == "mean" else np.full(len(self.F), float(np.max(model.y_)))
        self.w_lie = cho_solve((self.L_S, True), (lie_cost - mF.a) / self.sd, check_finite=False)  # S⁻¹ δ

    def _input_grad(self, Xq: Array, K_qF: Array, K_qX: Array, W: Array) -> Array:
        """Σ_j W_mj ∂C(x_m, F_j)/∂x_m, W (M, k) or (k,) -> (M, D)."""
        BW = W @ self.B.T  # (M, N) or (N,)
        return (se_input_grad(Xq, self.F, K_qF, W, self.log_ls)
                - se_input_grad(Xq, self.X, K_qX, BW, self.log_ls))

    def moments(self, X: Array, grad: bool = False) -> Moments:
        """The base moments with the latent mean and variance conditioned on the pending points."""
        Xq = np.atleast_2d(np.asarray(X, dtype=float))
        m = self.base.moments(Xq, grad=grad)
        K_qF = se(Xq, self.F, self.log_sf, self.log_ls)
        K_qX = se(Xq, self.X, self.log_sf, self.log_ls)
        V_q = solve_triangular(self.L, K_qX.T, lower=True, check_finite=False)
        C_qF = K_qF - V_q.T @ self.V_F  # (M, k)
        W = cho_solve((self.L_S, True), C_qF.T, check_finite=False).T  # C(x, F) S⁻¹, (M, k)
        a = m.a + self.sd * (C_qF @ self.w_lie)
        c2 = np.maximum(m.c2 - self.sd**2 * np.sum(W * C_qF, axis=1), 0.0)
        if not grad:
            return Moments(a, c2, m.mu, m.s2)
        assert m.da is not None and m.dc2 is not None
        da = m.da + self.sd * self._input_grad(Xq, K_qF, K_qX, self.w_lie)
        dc2 = m.dc2 - 2.0 * self.sd**2 * self._input_grad(Xq, K_qF, K_qX, W)
        return Moments(a, c2, m.mu, m.s2, da, dc2, m.dmu, m.ds2)
