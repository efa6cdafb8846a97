"""The fixed balance LQR (sec. 3.3.1): designed once by linearising the full MuJoCo model about its rest pose.

The full model is linearised over one physics step with ``mujoco.mjd_transitionFD`` (tangent state
[dq, dv], 2·nv) and reduced to the sagittal balancing state

    s = [pitch θ (rad), pitch rate θ̇ (rad/s), wheel position x (m), wheel velocity ẋ (m/s)],

with x = r·(φ + θ), φ the wheel angle relative to the base (rolling without slip puts the base
over x). The reduction maps s into the full tangent space by a 2nv×4 matrix M (the pitch column
turns the base about the axle and counter-rotates the wheels, so x is unchanged; the x column
translates the base and rolls the wheels) and projects back with M⁺: A_s = M⁺ A M, B_s = M⁺ B_u,
where the input u is the motor-side torque applied to both wheels (N·m). The reduced map is then
held for a control period of k physics steps (zero-order hold): A_k = A_s^k,
B_k = Σ_{j<k} A_s^j B_s, and the discrete algebraic Riccati equation gives P and the gain
K = (R + B_kᵀ P B_k)⁻¹ B_kᵀ P A_k, so that u = −K s minimises Σ sᵀQs + uᵀRu = s₀ᵀ P s₀ for the
linear model.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np
import scipy.linalg

from varisk_cli.sim.model import build_model, model_index, upright_qpos, upright_unpowered_qpos
from varisk_cli.sim.params import UbotParams

Array = np.ndarray


@dataclass(frozen=True)
class BalanceLqr:
    """A discrete LQR on s = [θ, θ̇, x, ẋ] at the control period.

    Attributes:
        A: (4, 4) reduced state transition over one control period.
        B: (4, 1) input matrix (input: motor-side torque on each wheel, N·m).
        Q: (4, 4) state weight; R: (1, 1) input weight.
        P: (4, 4) solution of the discrete algebraic Riccati equation.
        K: (4,) gain, u = −K·s.
        dt: control period (s).
    """

    A: Array
    B: Array
    Q: Array
    R: Array
    P: Array
    K: Array
    dt: float


def sagittal_linearisation(m: mujoco.MjModel, p: UbotParams, qpos: Array | None = None) -> tuple[Array, Array]:
    """Reduced one-physics-step linear model (A_s (4, 4), B_s (4, 1)) about the rest pose
    (`varisk_cli.sim.model.rest_pose`, or ``qpos``), with the arm drivers holding
    `UbotParams.arm_initial` (``m`` built with ``arm_mode="pd"``)."""
    ix = model_index(m)
    d = mujoco.MjData(m)
    d.qpos[:] = upright_qpos(m, p) if qpos is None else qpos
    d.ctrl[ix.arm_ctrl[:, 0]] = np.asarray(p.arm_initial) * p.arm_gear
    mujoco.mj_forward(m, d)
    nv = m.nv
    a = np.zeros((2 * nv + m.na, 2 * nv + m.na))
    b = np.zeros((2 * nv + m.na, m.nu))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, a, b, None, None)
    r = p.wheel_radius
    wheels = ix.wheel_v - ix.qvel
    root = int(m.joint("root").dofadr[0])
    mmap = np.zeros((2 * nv + m.na, 4))
    for offset, (c_pitch, c_x) in ((0, (0, 2)), (nv, (1, 3))):
        mmap[offset + root + 4, c_pitch] = 1.0
        mmap[offset + wheels, c_pitch] = -1.0
        mmap[offset + root + 0, c_x] = 1.0
        mmap[offset + wheels, c_x] = 1.0 / r
    proj = np.linalg.pinv(mmap)
    a_s = proj @ a @ mmap
    b_s = proj @ b[:, ix.wheel_ctrl].sum(axis=1, keepdims=True)
    return a_s, b_s


def discrete_lqr(a: Array, b: Array, q: Array, r: Array) -> tuple[Array, Array]:
    """(P (n, n), K (m, n)) of the infinite-horizon discrete LQR, u = −K x."""
    pm = scipy.linalg.solve_discrete_are(a, b, q, r)
    k = np.linalg.solve(r + b.T @ pm @ b, b.T @ pm @ a)
    return pm, k


@functools.lru_cache(maxsize=16)
def design_lqr(p: UbotParams) -> BalanceLqr:
    """The fixed balance LQR for these parameters (cached), designed at the rest pose with the arms
    held and used unchanged whatever the arms do (sec. 3.3.1: "it remains fixed in the experiments")."""
    return _design(p, sagittal_linearisation(build_model(p, "pd"), p))


@functools.lru_cache(maxsize=16)
def design_lqr_upright(p: UbotParams) -> BalanceLqr:
    """The LQR designed about upright (pitch 0) with the arms at `UbotParams.arm_initial` and the
    motors unpowered (`varisk_cli.sim.model.upright_unpowered_qpos`): the heavy lift's (its start
    pose reaches down to the bottle, so upright is not an equilibrium; `varisk_cli.sim.lift`)."""
    m = build_model(p, "pd")
    return _design(p, sagittal_linearisation(m, p, upright_unpowered_qpos(m, p)))


def _design(p: UbotParams, linear: tuple[Array, Array]) -> BalanceLqr:
    a_s, b_s = linear
    k = p.control_substeps
    a_k = np.linalg.matrix_power(a_s, k)
    b_k = sum((np.linalg.matrix_power(a_s, j) @ b_s for j in range(k)), np.zeros_like(b_s))
    q = np.diag(np.asarray(p.lqr_q, dtype=float))
    r = np.array([[p.lqr_r]])
    pm, gain = discrete_lqr(a_k, b_k, q, r)
    return BalanceLqr(A=a_k, B=b_k, Q=q, R=r, P=pm, K=gain[0], dt=p.control_dt)
