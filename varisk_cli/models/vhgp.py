r"""Variational heteroscedastic GP (VHGP) cost model (section 4.2.1, eqs. 4.5-4.10, priors 4.40).

Model (Lázaro-Gredilla & Titsias 2011), in standardised costs z and unit-scaled θ:

    z_i = f(θ_i) + ε_i,   ε_i ~ N(0, e^{g(θ_i)}),   f ~ GP(0, k_f),   g ~ GP(μ0, k_g),  (4.1-4.3)

with SE kernels (2.11) k_f (σ_f, ℓ_f) and k_g (σ_g, ℓ_g). The variational density q(g) = N(μ, Σ) is
parameterised by N positive numbers Λ = diag(λ) (eqs. 4.6-4.7):

    μ = K_g b + μ0 1,   b = (Λ - ½I) 1,        Σ = (K_g⁻¹ + Λ)⁻¹ = K_g - K_g P K_g,
    P = Λ^½ B⁻¹ Λ^½ = (K_g + Λ⁻¹)⁻¹,            B = I + Λ^½ K_g Λ^½  (B ⪰ I: always factorisable).

The marginal variational bound (eq. 4.5), with R = diag(r), r_i = exp(μ_i - Σ_ii/2), A = K_f + R
(here r_i = R_FLOOR + exp(μ_i - Σ_ii/2): a documented noise floor, see `R_FLOOR`, that keeps A well
conditioned when the data show no noise at all; the paper's model is R_FLOOR = 0):

    F = log N(z | 0, A) - ¼ tr Σ - KL(N(μ, Σ) ‖ N(μ0 1, K_g)),
    KL = ½ [tr(K_g⁻¹Σ) + (μ - μ0 1)ᵀK_g⁻¹(μ - μ0 1) - N + log|K_g| - log|Σ|]
       = ½ [tr B⁻¹ + bᵀK_g b - N + log|B|]        (using K_g⁻¹Σ = (I + ΛK_g)⁻¹, K_g Σ⁻¹ = I + K_gΛ),

so F needs no inverse of K_g. The objective is F̂ = F + Σ_k log N(log ψ_k | m_k, s_k²) (eq. 4.40)
over x = (log λ (N), log σ_f, log ℓ_f (D), log σ_g, log ℓ_g (D), μ0); μ0 is itself a log
variance, so its normal prior is the log-normal prior on the mean noise variance e^{μ0}.

Gradient (derived here, following the supplement of Lázaro-Gredilla & Titsias; O(N³)). Treat F as a
function of (μ, Σ) and of the prior parameters (K_g, μ0) that the KL holds explicitly. With
α = A⁻¹z, W = ααᵀ - A⁻¹, w_i r_i = W_ii r_i, and ∂ log N(z|0,A)/∂A = ½W:

    ∂F/∂μ = ½ w∘r - K_g⁻¹(μ - μ0 1) = ½(1 + w∘r) - λ = -2s,   (with the floor, w∘r reads w∘(r - R_FLOOR))
    ∂F/∂Σ = diag(-¼ w∘r - ¼) - ½K_g⁻¹ + ½Σ⁻¹ = diag(s),      s = ½λ - ¼(1 + w∘r),

(∂F/∂Σ is diagonal because Σ⁻¹ - K_g⁻¹ = Λ; s = 0 is the fixed point λ = ½(1 + w∘r) of the paper).
Chain rule through μ = K_g b + μ0 1 and Σ = (K_g⁻¹ + Λ)⁻¹ (dΣ = -Σ dΛ Σ, dΣ = C dK_g Cᵀ with
C = ΣK_g⁻¹ = I - K_g P):

    ∂F/∂λ    = -2 K_g s - (Σ∘Σ) s                       (diag(Σ diag(s) Σ) = (Σ∘Σ)s),
    ∂F/∂μ0   = -2·1ᵀs + 1ᵀb = ½ Σ_i w_i r_i,
    ∂F/∂K_f  = ½ W,
    ∂F/∂K_g  = G = Cᵀ diag(s) C - (b sᵀ + s bᵀ) + ½ b bᵀ - ½ P,

where the last two terms of G are the explicit KL partial ½[K_g⁻¹ΣK_g⁻¹ + K_g⁻¹(μ-μ0)(μ-μ0)ᵀK_g⁻¹
- K_g⁻¹] = ½[b bᵀ - P] (again free of K_g⁻¹). Kernel hyperparameter gradients are then
tr(½W ∂K_f/∂ψ) and tr(G ∂K_g/∂ψ) (`kernels.se_trace_grad`), and ∂/∂log λ = λ ∘ ∂F/∂λ. Written
as here (`vhgp_bound_reference`) an evaluation is two Cholesky factorisations, one triangular inverse
L_B⁻¹ (P = VᵀV, V = L_B⁻¹Λ^½), A⁻¹ (which W needs whole; α itself is a Cholesky solve) and four N×N
products; `vhgp_bound` expresses Σ, C and Cᵀ diag(s) C through B⁻¹ instead (two inverses from the
factors and one N×N product, about 4N³ flops against 9.7N³).

Prediction at θ* (section 4.2.1):

    a* = k_f*ᵀ A⁻¹ z,   c*² = k_f** - k_f*ᵀ A⁻¹ k_f*,   μ* = k_g*ᵀ b + μ0,   σ*² = k_g** - k_g*ᵀ P k_g*,
    E[Ĵ*] = a* (4.9),   V[Ĵ*] = c*² + exp(μ* + σ*²/2) (4.10).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.linalg import cho_solve, lapack, solve_triangular

from varisk_cli.errors import ModelError
from varisk_cli.models._numerics import (
    MAXCOR,
    OPTIMIZERS,
    ModelWarning,
    as_query,
    cho_inverse,
    cholesky_jitter,
    data_seed,
    degenerate_costs,
    make_rng,
    minimize_bounded,
    tri_inverse,
    validate_xy,
)
from varisk_cli.models.base import Moments
from varisk_cli.models.kernels import se, se_input_grad, se_trace_grad
from varisk_cli.models.priors import LogNormalPrior, log_prior, prior_from_array, prior_to_array
from varisk_cli.scaling import Standardizer

Array = np.ndarray
Prior = LogNormalPrior | tuple[float, float] | None
Priors = tuple[LogNormalPrior | None, ...]

#: Boxes for the optimised variables (standardised units).
LOG_LAMBDA_BOUNDS = (-10.0, 8.0)
LOG_SF_BOUNDS = (math.log(1e-2), math.log(1e2))
LOG_LS_BOUNDS = (math.log(1e-3), math.log(1e3))
LOG_SG_BOUNDS = (math.log(1e-3), math.log(1e2))
#: Noise floor: every noise variance is r_i = R_FLOOR + exp(log r_i), in standardised units (the
#: data's variance is 1), i.e. a noise sd of at least 0.1 % of the costs' sd. Without it repeated
#: identical costs, constant costs or one huge outlier drive μ0 and log r to their bounds, A = K_f + R
#: reaches condition numbers of 1e17-1e20, its Cholesky still "succeeds" and the bound is inflated by
#: up to hundreds of nats (issue 13). With it, cond(A) ≤ 1 + λ_max(K_f)/R_FLOOR.
R_FLOOR = 1e-6
#: μ0 box: its lower end lies 2 below log R_FLOOR (the floor dominates there, so going lower gains
#: nothing); the upper end is a mean noise variance of e^5 ≈ 150 times the data's.
MU0_BOUNDS = (math.log(R_FLOOR) - 2.0, 5.0)
#: Overflow guard: log r_i above this is held there (value and gradient both constant in it).
LOG_R_MAX = 60.0
#: Fixed-point steps λ = ½(1 + w∘r) that build Λ of the informed start.
FIXED_POINT_ITERS = 5
#: A large-data cold fit's full-data solve runs at a tolerance tightened by (N / FULL_SOLVE_N)²
#: below this many points, and with an evaluation cap shrinking as N⁻³ above (`VHGP._cold_large`).
FULL_SOLVE_N = 1000
#: A large-data cold fit solves its subset optimum again on √(mN) points first when N is at least
#: this many times the subset's m (`VHGP._continue`).
CONTINUATION_RATIO = 2.5
#: L-BFGS-B memory of those two solves (scipy's default, `_numerics.MAXCOR`, is 10): on N + 2D + 3
#: variables with the N λ's coupled through K_g, a longer memory converged in 100-170 evaluations
#: where 10 pairs took 200-300 (the 300-evaluation cap) on the 500-point benchmark data.
LARGE_MAXCOR = 40
#: Restarts (fresh L-BFGS-B memory, RESTART_FTOL times the tolerance, at most RESTART_EVALS
#: evaluations each, within the solve's budget) of a large cold fit's full-data solve, made while
#: the previous one gained more than RESTART_GAIN nats (`VHGP._cold_large`); they count as that one
#: solve in ``n_restarts_run_``; only below FULL_SOLVE_N points.
FULL_RESTARTS = 3
RESTART_FTOL = 0.1
RESTART_EVALS = 30
RESTART_GAIN = 0.05


def _slices(N: int, D: int) -> dict[str, slice]:
    """Positions of the blocks of x = (log λ, log σ_f, log ℓ_f, log σ_g, log ℓ_g, μ0)."""
    return {
        "log_lambda": slice(0, N),
        "log_sf": slice(N, N + 1),
        "log_ls_f": slice(N + 1, N + 1 + D),
        "log_sg": slice(N + 1 + D, N + 2 + D),
        "log_ls_g": slice(N + 2 + D, N + 2 + 2 * D),
        "mu0": slice(N + 2 + 2 * D, N + 3 + 2 * D),
    }


def vhgp_bound(
    params: Array, X: Array, z: Array, priors: Priors, jitter: float | None = None
) -> tuple[float, Array, dict[str, Any]]:
    """F̂ = F + log priors (eqs. 4.5, 4.40) and its analytic gradient (module docstring).

    Everything is written through B⁻¹ (one potri after the Cholesky of B) instead of Σ = K_g - K_g P
    K_g and C = I - K_g P (`vhgp_bound_reference`): with S = Λ^½ K_g Λ^½ = B - I,

        Σ = Λ^-½ (I - B⁻¹) Λ^-½,   C = Λ^-½ B⁻¹ Λ^½,   Cᵀ diag(s) C = Λ^½ B⁻¹ diag(s/λ) B⁻¹ Λ^½,
        (Σ∘Σ) s = Λ⁻¹ [(B⁻¹∘B⁻¹) u + (1 - 2 diag B⁻¹)∘u],  u = s/λ,

    (Σ = (K_g⁻¹ + Λ)⁻¹ = Λ^-½ S (I + S)⁻¹ Λ^-½, and K_g P = Λ^-½ (I - B⁻¹) Λ^½), so an evaluation is
    two Cholesky factorisations, two inverses from them (B⁻¹, A⁻¹: 2N³/3 flops each) and one N×N
    product B⁻¹ diag(u) B⁻¹ (2N³): about 4N³ flops against 9.7N³. The factors Λ^∓½ are at most
    e^5 within `LOG_LAMBDA_BOUNDS`, and each term of B⁻¹ diag(u) B⁻¹, rescaled by Λ^½ on both sides,
    is the matching term of Cᵀ diag(s) C, so the products round as the reference's do.

    The noise variances are r_i = R_FLOOR + exp(log r_i) (the floor of the module docstring), so
    A = K_f + R has its smallest eigenvalue ≥ R_FLOOR and every solve with it stays accurate; the
    gradient uses ∂r_i/∂ log r_i = exp(log r_i), which is 0 where the overflow guard `LOG_R_MAX`
    binds, so value and gradient agree everywhere. α = A⁻¹z is a Cholesky solve; A⁻¹ itself is
    formed once because tr(A⁻¹ ∂K_f/∂ψ) needs it whole.

    Args:
        params: x = (log λ (N), log σ_f, log ℓ_f (D), log σ_g, log ℓ_g (D), μ0), shape (N + 2D + 3,).
        X: unit-scaled inputs, shape (N, D).
        z: standardised costs, shape (N,).
        priors: priors on (log σ_f, log ℓ_f, log σ_g, log ℓ_g, μ0); None entries are flat.
        jitter: fixed jitter on A = K_f + R, or None to add one only if its Cholesky fails.

    Returns:
        (F̂, dF̂/dx (N + 2D + 3,), factors {"F", "LA", "alpha", "LB", "sqrt_lam", "b", "jitter", "wr"}).
    """
    N, D = X.shape
    sl = _slices(N, D)
    lam = np.exp(params[sl["log_lambda"]])
    log_sf, log_ls_f = float(params[sl["log_sf"]][0]), params[sl["log_ls_f"]]
    log_sg, log_ls_g = float(params[sl["log_sg"]][0]), params[sl["log_ls_g"]]
    mu0 = float(params[sl["mu0"]][0])
    sqrt_lam = np.sqrt(lam)
    b = lam - 0.5
    diag = np.diag_indices(N)
    Kf = se(X, None, log_sf, log_ls_f)
    Kg = se(X, None, log_sg, log_ls_g)

    # B = I + Λ^½ K_g Λ^½ = L_B L_Bᵀ; B⁻¹ from the factor gives tr B⁻¹, Σ and C (docstring).
    B = Kg * sqrt_lam[:, None]
    B *= sqrt_lam[None, :]
    B[diag] += 1.0
    LB, _ = cholesky_jitter(B, 0.0)
    Binv = cho_inverse(LB)
    dBinv = Binv[diag]
    sigma_diag = (1.0 - dBinv) / lam  # diag Σ
    Kg_b = Kg @ b
    log_r = Kg_b + mu0 - 0.5 * sigma_diag
    rho = np.exp(np.minimum(log_r, LOG_R_MAX))
    r = R_FLOOR + rho
    A = Kf.copy()
    A[diag] += r
    LA, jit = cholesky_jitter(A, jitter)
    alpha = _potrs(LA, z)
    Ainv = cho_inverse(LA)

    kl = 0.5 * (float(dBinv.sum()) + float(b @ Kg_b) - N + 2.0 * float(np.log(LB[diag]).sum()))
    F = (
        -0.5 * float(z @ alpha)
        - float(np.log(LA[diag]).sum())
        - 0.5 * N * math.log(2.0 * math.pi)
        - 0.25 * float(sigma_diag.sum())
        - kl
    )

    # ∂F/∂ log r_i = ½ W_ii ∂r_i/∂ log r_i, with ∂r/∂ log r = ρ (0 where the overflow guard binds).
    wr = (alpha * alpha - Ainv[diag]) * np.where(log_r > LOG_R_MAX, 0.0, rho)
    s = 0.5 * lam - 0.25 * (1.0 + wr)
    u = s / lam
    grad = np.empty_like(params, dtype=float)
    sigma2_s = ((Binv * Binv) @ u + (1.0 - 2.0 * dBinv) * u) / lam  # (Σ∘Σ) s
    grad[sl["log_lambda"]] = lam * (-2.0 * (Kg @ s) - sigma2_s)
    grad[sl["mu0"]] = 0.5 * float(wr.sum())
    W = Ainv
    W *= -0.5
    W += np.multiply.outer(0.5 * alpha, alpha)  # one N×N temporary, not two
    g_sf, g_ls_f = se_trace_grad(X, Kf, W, log_ls_f)
    # G = Λ^½ [B⁻¹ diag(u) B⁻¹ - ½ B⁻¹] Λ^½ - (b tᵀ + t bᵀ), t = s - ¼b  (Cᵀ diag(s) C - ½P + ...)
    G = (Binv * u[None, :]) @ Binv
    G -= 0.5 * Binv
    G *= sqrt_lam[:, None]
    G *= sqrt_lam[None, :]
    bt = np.multiply.outer(b, s - 0.25 * b)
    G -= bt
    G -= bt.T
    g_sg, g_ls_g = se_trace_grad(X, Kg, G, log_ls_g)
    grad[sl["log_sf"]] = g_sf
    grad[sl["log_ls_f"]] = g_ls_f
    grad[sl["log_sg"]] = g_sg
    grad[sl["log_ls_g"]] = g_ls_g

    # eq. 4.40 in one vectorised step (five `log_prior` calls cost a tenth of a small evaluation)
    pos, mean, sd, const = _prior_terms(priors, D)
    u_psi = (params[N + pos] - mean) / sd
    value = F - 0.5 * float(u_psi @ u_psi) - const
    grad[N + pos] -= u_psi / sd
    factors = {"F": F, "LA": LA, "alpha": alpha, "LB": LB, "sqrt_lam": sqrt_lam, "b": b, "jitter": jit,
               "wr": wr}
    return value, grad, factors


def _potrs(L: Array, z: Array) -> Array:
    """A⁻¹z from the lower Cholesky factor L (N, N) of A, z (N,): LAPACK potrs, what
    ``cho_solve((L, True), z)`` calls, without its per-call argument checks."""
    x, info = lapack.dpotrs(L, z, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dpotrs failed with info={info}")
    return np.asarray(x)


#: `_prior_terms` of the last (priors, D), one tuple replaced whole (so a fit in another thread reads
#: either the old or the new entry, never a mix): a local solve passes the same tuple at every
#: evaluation, and hashing five dataclasses per call would cost more than the terms themselves.
_PRIOR_CACHE: tuple[Any, int, Any] = (None, -1, None)


def _prior_terms(priors: Priors, D: int) -> tuple[Array, Array, Array, float]:
    """The non-flat priors of ``priors`` (log σ_f, log ℓ_f, log σ_g, log ℓ_g, μ0) laid out on
    x[N:] (shape (2D + 3,)): (positions, means, sds, Σ (log sd + ½ log 2π)) — the same log
    density as `priors.log_prior`, summed."""
    global _PRIOR_CACHE
    last = _PRIOR_CACHE
    if last[0] is priors and last[1] == D:
        cached: tuple[Array, Array, Array, float] = last[2]
        return cached
    pos: list[int] = []
    mean: list[float] = []
    sd: list[float] = []
    start = 0
    for prior, size in zip(priors, (1, D, 1, D, 1), strict=True):
        if prior is not None:
            pos += range(start, start + size)
            mean += [prior.mean] * size
            sd += [prior.sd] * size
        start += size
    const = float(sum(math.log(v) + 0.5 * math.log(2.0 * math.pi) for v in sd))
    terms = (np.asarray(pos, dtype=np.intp), np.asarray(mean, dtype=float), np.asarray(sd, dtype=float), const)
    _PRIOR_CACHE = (priors, D, terms)
    return terms


def vhgp_bound_reference(
    params: Array, X: Array, z: Array, priors: Priors, jitter: float | None = None
) -> tuple[float, Array, dict[str, Any]]:
    """Reference form of `vhgp_bound` (the one this module used first): Σ = K_g - K_g P K_g and
    C = I - K_g P built explicitly, about 9.7 N³ flops per evaluation. Tests check the fast form
    against it; the fits do not call it.

    The noise variances are r_i = R_FLOOR + exp(log r_i) (the floor of the module docstring), so
    A = K_f + R has its smallest eigenvalue ≥ R_FLOOR and every solve with it stays accurate; the
    gradient uses ∂r_i/∂ log r_i = exp(log r_i), which is 0 where the overflow guard `LOG_R_MAX`
    binds, so value and gradient agree everywhere. α = A⁻¹z is a Cholesky solve; A⁻¹ itself is
    formed once because tr(A⁻¹ ∂K_f/∂ψ) needs it whole.

    Args:
        params: x = (log λ (N), log σ_f, log ℓ_f (D), log σ_g, log ℓ_g (D), μ0), shape (N + 2D + 3,).
        X: unit-scaled inputs, shape (N, D).
        z: standardised costs, shape (N,).
        priors: priors on (log σ_f, log ℓ_f, log σ_g, log ℓ_g, μ0); None entries are flat.
        jitter: fixed jitter on A = K_f + R, or None to add one only if its Cholesky fails.

    Returns:
        (F̂, dF̂/dx (N + 2D + 3,), factors {"F", "LA", "alpha", "LB", "sqrt_lam", "b", "jitter", "wr"}).
    """
    N, D = X.shape
    sl = _slices(N, D)
    lam = np.exp(params[sl["log_lambda"]])
    log_sf, log_ls_f = float(params[sl["log_sf"]][0]), params[sl["log_ls_f"]]
    log_sg, log_ls_g = float(params[sl["log_sg"]][0]), params[sl["log_ls_g"]]
    mu0 = float(params[sl["mu0"]][0])
    sqrt_lam = np.sqrt(lam)
    b = lam - 0.5
    Kf = se(X, None, log_sf, log_ls_f)
    Kg = se(X, None, log_sg, log_ls_g)

    # B = I + Λ^½ K_g Λ^½ = L_B L_Bᵀ; V = L_B⁻¹ Λ^½ gives P = VᵀV and tr B⁻¹ = ‖L_B⁻¹‖²_F.
    B = Kg * sqrt_lam[:, None]
    B *= sqrt_lam[None, :]
    B[np.diag_indices(N)] += 1.0
    LB, _ = cholesky_jitter(B, 0.0)
    LBinv = tri_inverse(LB)
    tr_Binv = float(np.einsum("ij,ij->", LBinv, LBinv))
    V = LBinv
    V *= sqrt_lam[None, :]
    P = V.T @ V
    Q = Kg @ P  # K_g P; C = I − Q, Σ = C K_g
    Sigma = Kg - Q @ Kg
    Kg_b = Kg @ b
    log_r = Kg_b + mu0 - 0.5 * np.diag(Sigma)
    rho = np.exp(np.minimum(log_r, LOG_R_MAX))
    rho[log_r > LOG_R_MAX] = math.exp(LOG_R_MAX)
    r = R_FLOOR + rho
    A = Kf.copy()
    A[np.diag_indices(N)] += r
    LA, jit = cholesky_jitter(A, jitter)
    alpha = cho_solve((LA, True), z, check_finite=False)
    Ainv = cho_inverse(LA)

    kl = 0.5 * (tr_Binv + float(b @ Kg_b) - N + 2.0 * float(np.sum(np.log(np.diag(LB)))))
    F = (
        -0.5 * float(z @ alpha)
        - float(np.sum(np.log(np.diag(LA))))
        - 0.5 * N * math.log(2.0 * math.pi)
        - 0.25 * float(np.trace(Sigma))
        - kl
    )

    # ∂F/∂ log r_i = ½ W_ii ∂r_i/∂ log r_i, with ∂r/∂ log r = ρ (0 where the overflow guard binds).
    wr = (alpha * alpha - np.diag(Ainv)) * np.where(log_r > LOG_R_MAX, 0.0, rho)
    s = 0.5 * lam - 0.25 * (1.0 + wr)
    grad = np.empty_like(params, dtype=float)
    grad[sl["log_lambda"]] = lam * (-2.0 * (Kg @ s) - (Sigma * Sigma) @ s)
    grad[sl["mu0"]] = 0.5 * float(np.sum(wr))
    W = Ainv
    W *= -0.5
    W += 0.5 * alpha[:, None] * alpha[None, :]
    g_sf, g_ls_f = se_trace_grad(X, Kf, W, log_ls_f)
    C = Q
    C *= -1.0
    C[np.diag_indices(N)] += 1.0
    G = C.T @ (s[:, None] * C)
    t = s - 0.25 * b
    G -= b[:, None] * t[None, :]
    G -= t[:, None] * b[None, :]
    G -= 0.5 * P
    g_sg, g_ls_g = se_trace_grad(X, Kg, G, log_ls_g)
    grad[sl["log_sf"]] = g_sf
    grad[sl["log_ls_f"]] = g_ls_f
    grad[sl["log_sg"]] = g_sg
    grad[sl["log_ls_g"]] = g_ls_g

    value = F
    for prior, key in zip(priors, ("log_sf", "log_ls_f", "log_sg", "log_ls_g", "mu0"), strict=True):
        pv, pg = log_prior(prior, params[sl[key]])
        value += pv
        grad[sl[key]] += pg
    factors = {"F": F, "LA": LA, "alpha": alpha, "LB": LB, "sqrt_lam": sqrt_lam, "b": b, "jitter": jit,
               "wr": wr}
    return value, grad, factors


class VHGP:
    """Heteroscedastic GP regression of cost on unit-scaled θ (eqs. 4.5-4.10, priors 4.40).

    Args:
        restarts: random restarts of a cold fit (no warm start), default 10, on top of the
            informed and the default start (see `fit`). When N exceeds ``restart_subset``, every
            start is screened and the best solved on one random subset of that many points, and only
            that optimum meets the full data (from N ≥ 2.5 × ``restart_subset`` after one more solve
            on √(N·restart_subset) points, `_continue`; its Λ on the points solved, then fixed-point
            steps for all N), in one solve: an evaluation costs O(N³), so a 10-restart fit spends
            about 100 of them on all the data (N = 1000: 10.4 s CPU instead of 77 s; N = 2000: 44 s).
        log_ls_prior: (mean, sd) of log ℓ_f (length-scales of the cost) in unit-scaled θ.
        log_ls_g_prior: (mean, sd) of log ℓ_g (length-scales of the log noise variance).
        log_sf_prior: (mean, sd) of log σ_f, standardised cost units.
        log_sg_prior: (mean, sd) of log σ_g (g is a log variance: unit-free).
        mu0_prior: (mean, sd) of μ0 = mean log noise variance, standardised cost units; default
            (-4, 6) matches the GP's log σ_n ~ N(-2, 3²).
        random_state: seed or Generator for restarts and subsets (never global state).
        max_evals: evaluation cap of each local solve (bounded L-BFGS-B on all N + 2D + 3 variables,
            see `_numerics.minimize_bounded`).
        ftol_rel: relative tolerance on F̂ of each local solve.
        optimizer: local solver: "lbfgsb" (scipy, default), or nlopt's "mma" / "slsqp" (slower or
            less stable on the VHGP bound here, see `_numerics.minimize_bounded`).
        restart_subset: subset size for the restarts of a cold fit on large data (see ``restarts``),
            and the N above which a warm refit caps its solves at ``refine_evals``.
        screen_evals: when N <= ``restart_subset``, each random restart first runs this many
            evaluations; only the best screened start is then solved to convergence (with the warm
            start). Most restarts end in the same few optima, so screening keeps the multi-start
            search while 10 restarts at N = 50 cost about a third of full solves.
        warm_restarts: screened random restarts of a warm-started refit (default 0, see `fit`).
        warm_evals: evaluation cap of the warm start's solve in a warm-started refit (see `fit`).
        refine_evals: evaluation cap of the full-data solves of a warm refit when N >
            ``restart_subset``, and of a cold fit's full-data solve with ``polish`` off. On the
            benchmark data at N = 500 the predictive mean and sd after 30-60 refinement evaluations
            differ from the converged fit by under 3%, while each evaluation costs O(N³).
        polish: on large data, run a cold fit's one full-data solve on to ``max_evals`` (default
            on) instead of stopping at ``refine_evals``. The cap can stop a solve short of its
            optimum (issue 13: N = 200, D = 4, seed 1 of the optimum benchmark ended 0.44 nats below
            the best of 30 full solves capped). Warm refits stay capped.

    Fitted attributes: X_, y_, Lambda_ (N,), lengthscales_ (D,), lengthscales_g_ (D,), signal_sd_
    (cost units), signal_sd_g_, mu0_ (cost units, log variance), bound_ (F of eq. 4.5 in cost units),
    objective_ (F̂ of eq. 4.40, cost units), jitter_, n_restarts_run_.
    """

    kind = "vhgp"

    def __init__(
        self,
        *,
        restarts: int = 10,
        log_ls_prior: Prior = (0.0, 3.0),
        log_ls_g_prior: Prior = (0.0, 3.0),
        log_sf_prior: Prior = (0.0, 3.0),
        log_sg_prior: Prior = (0.0, 3.0),
        mu0_prior: Prior = (-4.0, 6.0),
        random_state: int | np.random.Generator | None = None,
        max_evals: int = 300,
        ftol_rel: float = 1e-6,
        restart_subset: int = 100,
        refine_evals: int = 60,
        screen_evals: int = 40,
        optimizer: str = "lbfgsb",
        warm_restarts: int = 0,
        warm_evals: int = 15,
        screen_keep: int = 1,
        polish: bool = True,
    ) -> None:
        self.restarts = restarts
        self.log_ls_prior = log_ls_prior
        self.log_ls_g_prior = log_ls_g_prior
        self.log_sf_prior = log_sf_prior
        self.log_sg_prior = log_sg_prior
        self.mu0_prior = mu0_prior
        self.random_state = random_state
        self.max_evals = max_evals
        self.ftol_rel = ftol_rel
        self.restart_subset = restart_subset
        self.refine_evals = refine_evals
        self.screen_evals = screen_evals
        self.optimizer = optimizer
        self.warm_restarts = warm_restarts
        self.warm_evals = warm_evals
        self.screen_keep = screen_keep
        self.polish = polish
        if optimizer not in OPTIMIZERS:
            raise ModelError(f"optimizer must be one of {OPTIMIZERS}, got {optimizer!r}")

    _PRIOR_NAMES = ("log_sf_prior", "log_ls_prior", "log_sg_prior", "log_ls_g_prior", "mu0_prior")

    def _priors(self) -> Priors:
        return tuple(LogNormalPrior.coerce(getattr(self, name)) for name in self._PRIOR_NAMES)

    @staticmethod
    def _bounds(N: int, D: int) -> tuple[Array, Array]:
        sl = _slices(N, D)
        lo, hi = np.empty(N + 2 * D + 3), np.empty(N + 2 * D + 3)
        for key, (a, b) in (
            ("log_lambda", LOG_LAMBDA_BOUNDS),
            ("log_sf", LOG_SF_BOUNDS),
            ("log_ls_f", LOG_LS_BOUNDS),
            ("log_sg", LOG_SG_BOUNDS),
            ("log_ls_g", LOG_LS_BOUNDS),
            ("mu0", MU0_BOUNDS),
        ):
            lo[sl[key]], hi[sl[key]] = a, b
        return lo, hi

    @staticmethod
    def _pack(
        log_lambda: Array, log_sf: float, log_ls_f: Array, log_sg: float, log_ls_g: Array, mu0: float
    ) -> Array:
        return np.concatenate([log_lambda, [log_sf], log_ls_f, [log_sg], log_ls_g, [mu0]])

    def _random_start(self, rng: np.random.Generator, N: int, D: int) -> Array:
        """λ = ½ (so μ = μ0 1), σ_f ∈ [0.3, 3], ℓ_f ∈ [0.05, 2], σ_g ∈ [0.1, 1.5], ℓ_g ∈ [0.1, 2]
        log-uniformly, μ0 ∈ [log 0.01², 0] uniformly (standardised units)."""
        return self._pack(
            np.full(N, math.log(0.5)),
            rng.uniform(math.log(0.3), math.log(3.0)),
            rng.uniform(math.log(0.05), math.log(2.0), D),
            rng.uniform(math.log(0.1), math.log(1.5)),
            rng.uniform(math.log(0.1), math.log(2.0), D),
            rng.uniform(2.0 * math.log(0.01), 0.0),
        )

    def _default_start(self, N: int, D: int) -> Array:
        """λ = ½, σ_f = 1, ℓ_f = 0.3, σ_g = 0.5, ℓ_g = 0.5, μ0 = log 0.1² (standardised units)."""
        return self._pack(
            np.full(N, math.log(0.5)),
            0.0,
            np.full(D, math.log(0.3)),
            math.log(0.5),
            np.full(D, math.log(0.5)),
            2.0 * math.log(0.1),
        )

    def _solve(self, x0: Array, X: Array, z: Array, max_evals: int,
               ftol_rel: float | None = None, maxcor: int = MAXCOR) -> tuple[Array, float]:
        """One local solve of -F̂ from x0: (best x, its -F̂) (`_solve_counted`)."""
        x, f, _ = self._solve_counted(x0, X, z, max_evals, ftol_rel, maxcor)
        return x, f

    def _solve_counted(self, x0: Array, X: Array, z: Array, max_evals: int,
                       ftol_rel: float | None = None, maxcor: int = MAXCOR) -> tuple[Array, float, int]:
        """One local solve of -F̂ from x0 (N + 2D + 3,): (best x, its -F̂, evaluations used)."""
        priors = self._priors()
        lo, hi = self._bounds(*X.shape)

        def negative(x: Array) -> tuple[float, Array]:
            v, g, _ = vhgp_bound(x, X, z, priors)
            return -v, -g

        return minimize_bounded(negative, x0, lo, hi, max_evals=max_evals,
                                ftol_rel=self.ftol_rel if ftol_rel is None else ftol_rel,
                                method=self.optimizer, maxcor=maxcor)

    def fit(self, X: Array, y: Array, *, warm_start: Mapping[str, Any] | None = None) -> VHGP:
        """Maximise F̂ jointly over (Λ, Ψ_f, Ψ_g, μ0) on X (N, D) in [0, 1]^D and y (N,). Returns self.

        The restart schedule (seeded: ``random_state``, or with None a seed derived from the data,
        so the same data always give the same fit):

        * cold fit (no ``warm_start``), N ≤ ``restart_subset``: the *informed* starts
          (`_informed_starts`: a homoscedastic GP's σ_f, ℓ_f and noise level in three shapes, Λ by
          the fixed point λ = ½(1 + w∘r)) and the default start are solved in full; then
          ``restarts`` random starts are screened and the best screened one is solved in full (see
          the class docstring);
        * cold fit on large data (N > ``restart_subset``, `_cold_large`): the same starts (the GP
          and Λ fitted on the subset) are all screened for ``screen_evals`` on one random subset of
          ``restart_subset`` points, the best ``screen_keep`` solved there in full, and only the
          best subset optimum goes on, from N ≥ `CONTINUATION_RATIO` × ``restart_subset`` first to
          √(N·restart_subset) points (`_continue`), then to all the data: its Λ there, fixed-point steps for
          every λ, then one solve (to ``max_evals`` with ``polish``; tolerance and cap scaled with
          N, see `_cold_large`). On the optimum benchmark's N = 200 problems it reaches the best of
          30 full solves (less 0.1 nats) in 9 of 9, where the old schedule (five capped full-data
          solves and a polish) reached 8, in 5.9 s for the nine against 20.3 s; at N = 1000 it
          spends ~100 full-data evaluations where the old one spent ~400 (10.6 s against 77 s);
        * warm-started refit: the warm start (a previous `state()`: its hyperparameters, and Λ of
          the points it shares with X; new points get λ = ½) and, up to ``restart_subset``
          points, the three informed starts (their GP from its default start only) are solved for
          at most ``warm_evals`` evaluations each, plus ``warm_restarts`` screened random starts
          (default none). The informed starts keep a refit from staying in an earlier fit's
          optimum (on the fig43 study's final data, 10/20 seeds resolve the two noise levels with
          them, 7/20 from the warm start alone). The warm start carries the optimum of earlier
          fits, and each refit continues that solve:
          on the benchmark data (experiments/bench_models.py) the held-out NLPD after 10, 20, 60
          or 300 warm evaluations agreed within 0.003 nats/point at N = 200 and 500, and a full
          warm solve reached a higher F̂ than every screened restart.

        The largest F̂ wins. Constant costs or a single point carry no information about the noise:
        they raise a `ModelWarning` and keep the default hyperparameters (finite, non-tiny sd).
        """
        X, y = validate_xy(X, y)
        N, D = X.shape
        std = Standardizer().fit(y)
        z = std.transform(y)
        reason = degenerate_costs(y)
        if reason is not None:
            warnings.warn(ModelWarning(
                f"VHGP: {reason}, so the cost's spread cannot be learnt; the model keeps its default "
                "hyperparameters (signal sd 1, noise sd 0.1, in cost units when the costs are constant) "
                "and its sd is a guess. Evaluate more, and more different, policies before trusting its risk estimates"),
                stacklevel=2)
            self._fit_params(X, y, std, self._default_start(N, D), 0)
            return self
        rng = make_rng(self.random_state if self.random_state is not None else data_seed(X, y))
        large = N > self.restart_subset
        if warm_start is None and large:
            best, n_solves = self._cold_large(X, y, z, std, rng)
            self._fit_params(X, y, std, best, n_solves)
            return self
        full_evals = min(self.max_evals, self.refine_evals) if large else self.max_evals
        n_solves = 0
        if warm_start is None:
            full_starts = [*self._informed_starts(X, y, z, std, rng), self._default_start(N, D)]
            n_random = int(self.restarts)
        else:
            full_starts = [self._warm_params(warm_start, X, std)]
            n_random = int(self.warm_restarts)
            full_evals = min(full_evals, int(self.warm_evals))
            if not large:
                # cheap here, and a warm start alone stays in the previous fit's optimum (a GP
                # from its default start only, for speed)
                full_starts += self._informed_starts(X, y, z, std, rng, gp_restarts=0)
        if large and n_random > 0:  # warm refits with warm_restarts only (cold: `_cold_large`)
            best_sub: tuple[float, Array, Array] | None = None
            for _ in range(n_random):
                idx = np.sort(rng.choice(N, size=self.restart_subset, replace=False))
                x, f = self._solve(self._random_start(rng, idx.size, D), X[idx], z[idx], self.max_evals)
                n_solves += 1
                if best_sub is None or f < best_sub[0]:
                    best_sub = (f, x, idx)
            assert best_sub is not None
            _, x_sub, idx = best_sub
            expanded = np.full(N + 2 * D + 3, math.log(0.5))
            expanded[idx] = x_sub[: idx.size]
            expanded[N:] = x_sub[idx.size :]
            full_starts.append(expanded)
        elif n_random > 0:
            screened: list[tuple[float, Array]] = []
            for _ in range(n_random):
                x0 = self._random_start(rng, N, D)
                if self.screen_evals >= self.max_evals:
                    full_starts.append(x0)
                    continue
                x, f = self._solve(x0, X, z, self.screen_evals)
                n_solves += 1
                screened.append((f, x))
            screened.sort(key=lambda c: c[0])
            full_starts += [x for _, x in screened[: int(self.screen_keep)]]
        candidates: list[tuple[float, Array]] = []
        for x0 in full_starts:
            x, f = self._solve(x0, X, z, full_evals)
            candidates.append((f, x))
            n_solves += 1
        _, best = min(candidates, key=lambda c: c[0])
        self._fit_params(X, y, std, best, n_solves)
        return self

    def _cold_large(self, X: Array, y: Array, z: Array, std: Standardizer,
                    rng: np.random.Generator) -> tuple[Array, int]:
        """Cold fit above ``restart_subset`` points: every start is screened, and the best solved, on
        one random subset; only the winner goes on, from N ≥ `CONTINUATION_RATIO` × the subset
        first to √(mN) points (`_continue`), then to the full data (fixed-point Λ, then one capped
        solve).

        Returns (x on all N points (N + 2D + 3,), local solves run)."""
        N, D = X.shape
        m = int(self.restart_subset)
        idx = np.sort(rng.choice(N, size=m, replace=False))
        Xs, zs = X[idx], z[idx]
        starts = [*self._informed_starts(Xs, y[idx], zs, std, rng), self._default_start(m, D)]
        starts += [self._random_start(rng, m, D) for _ in range(int(self.restarts))]
        screened = sorted((self._solve(x0, Xs, zs, self.screen_evals)[::-1] for x0 in starts),
                          key=lambda c: c[0])
        n_solves = len(starts)
        best_f, best_sub = math.inf, starts[0]
        for _, x0 in screened[: max(1, int(self.screen_keep))]:
            x, f = self._solve(x0, Xs, zs, self.max_evals)
            n_solves += 1
            if f < best_f:
                best_f, best_sub = f, x
        # One continuation level between the subset and all the data: the subset optimum's
        # hyperparameters are those of 100 points (on the 500-trial pendulum data σ_g e^-2.4 against
        # e^-0.7 on all 500), and from them the full-data solve spent 40-60 of its ~200 evaluations
        # on a plateau 9 nats short. Solved first on ~√(mN) points (a superset of the subset; an
        # evaluation there costs (m/N)^1.5 of a full one), the full-data solve starts within a few
        # nats and converges in about half the evaluations.
        idx, best_sub = self._continue(X, z, idx, best_sub, rng)
        n_solves += int(idx.size > m)
        x = np.full(N + 2 * D + 3, math.log(0.5))
        x[idx] = best_sub[: idx.size]
        x[N:] = best_sub[idx.size :]
        x = self._fixed_point(x, X, z)
        # The bound has flat ridges (σ_g against μ0) along which L-BFGS-B's relative-reduction test
        # stops 0.1-0.3 nats short (3 of 9 N = 200 optimum problems at ftol_rel = 1e-6, none at
        # 1e-7); the tolerance is tightened by (N / FULL_SOLVE_N)², so where an evaluation is cheap
        # the solve goes on, and at N ≥ FULL_SOLVE_N (0.4 nats, 4e-4 per point, at N = 1000) it does
        # not. Above FULL_SOLVE_N the evaluation cap shrinks as N⁻³ (a fixed CPU budget, an
        # evaluation costing O(N³)), to no less than ``refine_evals``.
        ftol = self.ftol_rel * min(1.0, (N / FULL_SOLVE_N) ** 2)
        cap = max(int(self.refine_evals), int(self.max_evals * min(1.0, (FULL_SOLVE_N / N) ** 3)))
        budget = min(self.max_evals, cap if self.polish else self.refine_evals)
        x, f, used = self._solve_counted(x, X, z, budget, ftol, LARGE_MAXCOR)
        # The same test also ends a solve after a short step on a flat stretch: on the optimum
        # study's generator (fit seed 0) at N = 500, D = 1 after 16 evaluations, 0.86 nats below where
        # a restart from that point (a fresh L-BFGS-B memory) went on to (0.68 of it in 30
        # evaluations), and at N = 300, D = 2 0.35 nats below (0.24 in 30 at a tenth of the
        # tolerance). Where the solve had converged such a restart stops within 6-16 evaluations or
        # creeps (+0.02 nats in 100 on the 500-trial pendulum data), so a restart gets at most
        # `RESTART_EVALS`, and another follows (up to `FULL_RESTARTS`, within the solve's budget)
        # only while the last gained more than `RESTART_GAIN`. From FULL_SOLVE_N points on, where the
        # solve runs on a fixed CPU budget at the untightened tolerance, there are none.
        for _ in range(FULL_RESTARTS if N < FULL_SOLVE_N else 0):
            if used >= budget:
                break
            x_r, f_r, n = self._solve_counted(x, X, z, min(RESTART_EVALS, budget - used), ftol * RESTART_FTOL,
                                              LARGE_MAXCOR)
            used += n
            gain = f - f_r
            if f_r < f:
                x, f = x_r, f_r
            if not gain > RESTART_GAIN:
                break
        return x, n_solves + 1

    def _continue(self, X: Array, z: Array, idx: Array, x_sub: Array,
                  rng: np.random.Generator) -> tuple[Array, Array]:
        """The subset optimum x_sub (on the points ``idx``) solved again on ``round(√(mN))`` points,
        ``idx`` and random others, when N ≥ `CONTINUATION_RATIO`·m (else returned as it is): Λ of
        the new points by fixed-point steps from λ = ½, then one solve to ``max_evals`` at the
        full-data solve's tolerance rule. Returns (points (n,), x on them (n + 2D + 3,))."""
        N, D = X.shape
        m = idx.size
        if N < CONTINUATION_RATIO * m:
            return idx, x_sub
        n = round(math.sqrt(m * N))
        others = np.setdiff1d(np.arange(N), idx)
        mid = np.sort(np.concatenate([idx, rng.choice(others, size=n - m, replace=False)]))
        x = np.full(n + 2 * D + 3, math.log(0.5))
        x[np.searchsorted(mid, idx)] = x_sub[:m]
        x[n:] = x_sub[m:]
        Xm, zm = X[mid], z[mid]
        x = self._fixed_point(x, Xm, zm)
        x, _ = self._solve(x, Xm, zm, self.max_evals, self.ftol_rel * min(1.0, (n / FULL_SOLVE_N) ** 2),
                           LARGE_MAXCOR)
        return mid, x

    def _fixed_point(self, x: Array, X: Array, z: Array) -> Array:
        """Up to `FIXED_POINT_ITERS` steps λ = ½(1 + w∘r) on Λ of x, each kept only if it raises F̂."""
        N = X.shape[0]
        priors = self._priors()
        lo, hi = self._bounds(*X.shape)
        x = np.clip(x, lo, hi)
        try:
            value, _, fac = vhgp_bound(x, X, z, priors)
            for _ in range(FIXED_POINT_ITERS):
                step = x.copy()
                step[:N] = np.log(np.clip(0.5 * (1.0 + fac["wr"]), *np.exp(LOG_LAMBDA_BOUNDS)))
                v, _, f = vhgp_bound(step, X, z, priors)
                if not v > value:
                    break
                x, value, fac = step, v, f
        except np.linalg.LinAlgError:
            pass
        return x

    def _fit_params(self, X: Array, y: Array, std: Standardizer, params: Array, n_solves: int) -> None:
        N, D = X.shape
        lo, hi = self._bounds(N, D)
        params = np.clip(params, lo, hi)
        try:
            value, _, fac = vhgp_bound(params, X, std.transform(y), self._priors())
        except np.linalg.LinAlgError as err:
            raise ModelError(f"VHGP fit failed: {err}; check X and y for degenerate data") from err
        self._set_fitted(X, y, std, params, fac, value, n_solves)

    def _informed_starts(self, X: Array, y: Array, z: Array, std: Standardizer,
                         rng: np.random.Generator, gp_restarts: int = 2) -> list[Array]:
        """Starts from the data: σ_f, ℓ_f and μ0 = log σ_n² of a homoscedastic GP (MAP, 2 random
        restarts, the same priors on σ_f and ℓ_f), combined with three shapes of the noise and
        mean, because the bound has distinct optima for a smooth mean with wiggly noise and a
        wiggly mean with smooth noise (a GP explains heteroscedastic noise by short ℓ_f):
        (ℓ_f, ℓ_g = ℓ_f clipped to [0.1, 2], σ_g = 0.5), (ℓ_f = 1 box width, ℓ_g = 0.5, σ_g = 1)
        and (ℓ_f, ℓ_g = 0.15, σ_g = 1). Λ of each by up to `FIXED_POINT_ITERS` steps of the fixed point
        λ = ½(1 + w∘r) of ∂F/∂Σ = 0 (module docstring), each kept only if it raises F̂.
        ``gp_restarts``: random restarts of that GP (0: its default start only)."""
        from varisk_cli.models.gp import GP

        N, D = X.shape
        lo, hi = self._bounds(N, D)
        gp = GP(restarts=gp_restarts, random_state=rng, log_ls_prior=self.log_ls_prior,
                log_sf_prior=self.log_sf_prior).fit(X, y)
        log_sf, mu0 = math.log(gp.signal_sd_ / std.sd_), 2.0 * math.log(gp.noise_sd_ / std.sd_)
        log_ls = np.asarray(gp.log_ls_, dtype=float)
        shapes = (
            (log_ls, math.log(0.5), np.clip(log_ls, math.log(0.1), math.log(2.0))),
            (np.full(D, 0.0), 0.0, np.full(D, math.log(0.5))),
            (log_ls, 0.0, np.full(D, math.log(0.15))),
        )
        priors = self._priors()
        sl = _slices(N, D)["log_lambda"]
        starts = []
        for log_ls_f, log_sg, log_ls_g in shapes:
            x = np.clip(self._pack(np.full(N, math.log(0.5)), log_sf, log_ls_f, log_sg, log_ls_g, mu0),
                        lo, hi)
            try:
                value, _, fac = vhgp_bound(x, X, z, priors)
                for _ in range(FIXED_POINT_ITERS):
                    step = x.copy()
                    step[sl] = np.log(np.clip(0.5 * (1.0 + fac["wr"]), *np.exp(LOG_LAMBDA_BOUNDS)))
                    v, _, f = vhgp_bound(step, X, z, priors)
                    if not v > value:
                        break
                    x, value, fac = step, v, f
            except np.linalg.LinAlgError:
                pass
            starts.append(x)
        return starts

    @staticmethod
    def _warm_params(state: Mapping[str, Any], X: Array, std: Standardizer) -> Array:
        """x of a previous fit in the new standardisation; Λ matched row by row on identical θ."""
        N, D = X.shape
        log_ls_f = np.atleast_1d(np.asarray(state["log_lengthscales"], dtype=float))
        if log_ls_f.shape != (D,):
            raise ModelError(f"warm start has {log_ls_f.size} length-scales but the data have D={D}")
        old_X = np.asarray(state["X"], dtype=float).reshape(-1, D)
        old_log_lambda = np.asarray(state["log_lambda"], dtype=float)
        pool: dict[bytes, list[float]] = {}
        for row, ll in zip(old_X, old_log_lambda, strict=True):
            pool.setdefault(row.tobytes(), []).append(float(ll))
        log_lambda = np.full(N, math.log(0.5))
        for i, row in enumerate(X):
            matches = pool.get(row.tobytes())
            if matches:
                log_lambda[i] = matches.pop(0)
        return VHGP._pack(
            log_lambda,
            math.log(float(state["signal_sd"]) / std.sd_),
            log_ls_f,
            float(state["log_sg"]),
            np.atleast_1d(np.asarray(state["log_lengthscales_g"], dtype=float)),
            float(state["mu0_cost"]) - 2.0 * math.log(std.sd_),
        )

    def _set_fitted(
        self,
        X: Array,
        y: Array,
        std: Standardizer,
        params: Array,
        fac: dict[str, Any],
        value: float,
        n_solves: int,
    ) -> None:
        N, D = X.shape
        sl = _slices(N, D)
        self.X_, self.y_, self.std_, self.params_ = X, y, std, params
        self.log_lambda_ = params[sl["log_lambda"]]
        self.log_sf_ = float(params[sl["log_sf"]][0])
        self.log_ls_f_ = params[sl["log_ls_f"]]
        self.log_sg_ = float(params[sl["log_sg"]][0])
        self.log_ls_g_ = params[sl["log_ls_g"]]
        self.mu0_s_ = float(params[sl["mu0"]][0])
        self.LA_, self.alpha_, self.LB_ = fac["LA"], fac["alpha"], fac["LB"]
        self.sqrt_lam_, self.b_, self.jitter_ = fac["sqrt_lam"], fac["b"], fac["jitter"]
        log_sd = math.log(std.sd_)
        self.Lambda_ = np.exp(self.log_lambda_)
        self.lengthscales_ = np.exp(self.log_ls_f_)
        self.lengthscales_g_ = np.exp(self.log_ls_g_)
        self.signal_sd_ = math.exp(self.log_sf_) * std.sd_
        self.signal_sd_g_ = math.exp(self.log_sg_)
        self.mu0_ = self.mu0_s_ + 2.0 * log_sd
        # Densities of y in cost units: the standardisation z = (y - m)/sd has Jacobian sd^{-N}.
        self.bound_ = float(fac["F"]) - N * log_sd
        self.objective_ = float(value) - N * log_sd
        self.n_restarts_run_ = int(n_solves)

    def moments(self, X: Array, grad: bool = False) -> Moments:
        """Predictive moments at X (M, D) in cost units (section 4.2.1).

        a = sd·a*_s + mean, c2 = sd²·c*²_s, mu = μ*_s + 2 log sd, s2 = σ*²; with ``grad``:
        da = sd·Σ α_i ∂k_f,i, dc2 = -2 sd²·Σ (A⁻¹k_f*)_i ∂k_f,i, dmu = Σ b_i ∂k_g,i (4.25),
        ds2 = -2 Σ (P k_g*)_i ∂k_g,i (cf. 4.24), each (M, D) w.r.t. unit-scaled x*.
        """
        X = as_query(X, self.X_.shape[1])
        sd = self.std_.sd_
        Kfs = se(X, self.X_, self.log_sf_, self.log_ls_f_)
        Kgs = se(X, self.X_, self.log_sg_, self.log_ls_g_)
        V = solve_triangular(self.LA_, Kfs.T, lower=True, check_finite=False)
        U = solve_triangular(self.LB_, self.sqrt_lam_[:, None] * Kgs.T, lower=True, check_finite=False)
        a = (Kfs @ self.alpha_) * sd + self.std_.mean_
        c2 = np.maximum(math.exp(2.0 * self.log_sf_) - np.sum(V * V, axis=0), 0.0) * sd**2
        mu = Kgs @ self.b_ + self.mu0_s_ + 2.0 * math.log(sd)
        s2 = np.maximum(math.exp(2.0 * self.log_sg_) - np.sum(U * U, axis=0), 0.0)
        if not grad:
            return Moments(a, c2, mu, s2)
        beta_f = cho_solve((self.LA_, True), Kfs.T, check_finite=False).T
        beta_g = (self.sqrt_lam_[:, None] * cho_solve((self.LB_, True), self.sqrt_lam_[:, None] * Kgs.T)).T
        da = se_input_grad(X, self.X_, Kfs, self.alpha_, self.log_ls_f_) * sd
        dc2 = -2.0 * se_input_grad(X, self.X_, Kfs, beta_f, self.log_ls_f_) * sd**2
        dmu = se_input_grad(X, self.X_, Kgs, self.b_, self.log_ls_g_)
        ds2 = -2.0 * se_input_grad(X, self.X_, Kgs, beta_g, self.log_ls_g_)
        return Moments(a, c2, mu, s2, da, dc2, dmu, ds2)

    def predict(self, X: Array) -> tuple[Array, Array]:
        """(mean (M,), variance (M,)) of the cost at X (M, D): eqs. 4.9 and 4.10, cost units."""
        m = self.moments(X)
        return m.mean, m.var

    def state(self) -> dict[str, Any]:
        """Flat dict (arrays, floats, ints, strings) that rebuilds this fit without refitting."""
        st: dict[str, Any] = {
            "kind": self.kind,
            "X": self.X_.copy(),
            "y": self.y_.copy(),
            "y_mean": self.std_.mean_,
            "y_sd": self.std_.sd_,
            "log_lambda": self.log_lambda_.copy(),
            "log_sf": self.log_sf_,
            "log_lengthscales": self.log_ls_f_.copy(),
            "log_sg": self.log_sg_,
            "log_lengthscales_g": self.log_ls_g_.copy(),
            "mu0": self.mu0_s_,
            "mu0_cost": self.mu0_,
            "signal_sd": self.signal_sd_,
            "jitter": self.jitter_,
            "bound": self.bound_,
            "objective": self.objective_,
            "n_restarts_run": self.n_restarts_run_,
            "restarts": int(self.restarts),
            "max_evals": int(self.max_evals),
            "ftol_rel": float(self.ftol_rel),
            "restart_subset": int(self.restart_subset),
            "refine_evals": int(self.refine_evals),
            "screen_evals": int(self.screen_evals),
            "optimizer": str(self.optimizer),
            "warm_restarts": int(self.warm_restarts),
            "warm_evals": int(self.warm_evals),
            "screen_keep": int(self.screen_keep),
            "polish": int(self.polish),
        }
        for name in self._PRIOR_NAMES:
            st[name] = prior_to_array(getattr(self, name))
        return st

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> VHGP:
        """Rebuild a fitted VHGP from `state()` without refitting (same factors, same moments)."""
        if str(state.get("kind")) != cls.kind:
            raise ModelError(f"state is of kind {state.get('kind')!r}, not {cls.kind!r}")
        model = cls(
            restarts=int(state["restarts"]),
            max_evals=int(state["max_evals"]),
            ftol_rel=float(state["ftol_rel"]),
            restart_subset=int(state["restart_subset"]),
            refine_evals=int(state["refine_evals"]),
            screen_evals=int(state.get("screen_evals", 40)),
            optimizer=str(state.get("optimizer", "lbfgsb")),
            warm_restarts=int(state.get("warm_restarts", 0)),
            warm_evals=int(state.get("warm_evals", 15)),
            screen_keep=int(state.get("screen_keep", 1)),
            polish=bool(state.get("polish", 1)),
            log_ls_prior=prior_from_array(state["log_ls_prior"]),
            log_ls_g_prior=prior_from_array(state["log_ls_g_prior"]),
            log_sf_prior=prior_from_array(state["log_sf_prior"]),
            log_sg_prior=prior_from_array(state["log_sg_prior"]),
            mu0_prior=prior_from_array(state["mu0_prior"]),
        )
        X = np.asarray(state["X"], dtype=float)
        y = np.asarray(state["y"], dtype=float)
        std = Standardizer()
        std.mean_, std.sd_ = float(state["y_mean"]), float(state["y_sd"])
        params = cls._pack(
            np.asarray(state["log_lambda"], dtype=float),
            float(state["log_sf"]),
            np.atleast_1d(np.asarray(state["log_lengthscales"], dtype=float)),
            float(state["log_sg"]),
            np.atleast_1d(np.asarray(state["log_lengthscales_g"], dtype=float)),
            float(state["mu0"]),
        )
        value, _, fac = vhgp_bound(
            params, X, std.transform(y), model._priors(), jitter=float(state["jitter"])
        )
        model._set_fitted(X, y, std, params, fac, value, int(state["n_restarts_run"]))
        return model
