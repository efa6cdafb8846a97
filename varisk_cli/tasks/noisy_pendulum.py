"""The noisy pendulum swing-up of thesis 4.4.2.

A point mass m on a massless rod of length l starts hanging down at rest. The actuator applies a
bang-bang torque (`varisk_cli.policies.bang_bang`) whose magnitude τ_max ~ N(4, 0.3²) Nm is drawn
once per episode and never observed. The equation of motion, with φ the raw angle from hanging
down (φ = π is upright), is::

    m l² φ̈ = u(t) − m g l sin φ

The episode ends at T = 3.5 s, or as soon as the angle from upright α = |((φ mod 2π) − π)| ∈ [0, π]
drops below 0.1 rad; after that the episode is over and no more cost accrues. Cost (eq. 4.42)::

    J = ∫_0^{t_end} 0.01·α(t) + 0.0001·u(t)² dt,

reported as the two terms ``angle`` = ∫α dt and ``effort`` = ∫u² dt. Not reaching the goal is not
a failure, only a higher cost. Since u(t) = ±τ_max, ``effort`` = τ_max²·t_end exactly.

Integration: velocity Verlet (symplectic, second order) with step ``dt``. The torque enters each
step as its exact mean over the step, (F(t_{k+1}) − F(t_k))/dt with F = ∫u (`bang_bang.impulse`),
so a switch inside a step keeps the method second order. ``angle`` is the trapezoid rule on the
integration grid; the step in which α crosses the goal tolerance is cut at the linearly
interpolated crossing time t_goal. Every episode of a batch is stepped together in numpy, and each
episode only ever sees its own entries, so `rollout_batch` returns what `rollout` returns one by one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from scipy.special import ndtri

from varisk_cli.errors import UserError
from varisk_cli.policies import bang_bang
from varisk_cli.policies.base import Policy
from varisk_cli.tasks.base import Rollout, Task
from varisk_cli.tasks.registry import register_task

Array = np.ndarray

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class PendulumParams:
    """Physical and numerical parameters of the noisy pendulum (defaults: thesis 4.4.2)."""

    tau_mean: float = field(default=4.0, metadata={"doc": "mean of the maximum actuator torque τ_max (Nm)"})
    tau_sd: float = field(default=0.3, metadata={"doc": "standard deviation of τ_max across episodes (Nm)"})
    length: float = field(default=1.0, metadata={"doc": "rod length l (m)"})
    mass: float = field(default=1.0, metadata={"doc": "point mass m at the rod's end (kg)"})
    gravity: float = field(default=9.81, metadata={"doc": "gravitational acceleration g (m/s²)"})
    horizon: float = field(default=3.5, metadata={"doc": "episode length T (s)"})
    dt: float = field(default=1e-3, metadata={
        "doc": "velocity-Verlet integration step (s); must divide 1/record_hz and the horizon"})
    goal_tol: float = field(default=0.1, metadata={
        "doc": "the episode ends when the angle from upright is below this (rad)"})
    record_hz: float = field(default=100.0, metadata={"doc": "sampling rate of the stored time series (Hz)"})
    truth_nodes: int = field(default=100, metadata={
        "doc": "equal-probability τ_max quantiles averaged over by `truth` (episodes per θ)"})


@dataclass
class Trajectories:
    """What `simulate` returns for B episodes.

    Attributes:
        angle: ∫_0^{t_end} α dt, shape (B,). t_end: end of each episode (s), shape (B,).
        reached: goal reached before the horizon, shape (B,) bool.
        t: sample times of the record, shape (R,). phi, omega: raw angle (rad) and angular velocity
            (rad/s) at those times, shape (R, B); empty (0, B) when not recorded.
        n_samples: number of samples taken before each episode ended, shape (B,) int.
    """

    angle: Array
    t_end: Array
    reached: Array
    t: Array
    phi: Array
    omega: Array
    n_samples: Array


def angle_from_upright(phi: Array) -> Array:
    """α = |((φ mod 2π) − π)| ∈ [0, π] for raw angles φ measured from hanging down (any shape)."""
    return np.abs(np.mod(phi, TWO_PI) - np.pi)


def _validate(p: PendulumParams) -> tuple[int, int]:
    """Check the parameters; return (integration steps per episode, steps per recorded sample)."""
    positive = {"length": p.length, "mass": p.mass, "gravity": p.gravity, "horizon": p.horizon,
                "dt": p.dt, "record_hz": p.record_hz, "truth_nodes": p.truth_nodes}
    for name, value in positive.items():
        if not value > 0:
            raise UserError(f"task.params.{name}", "must be positive", value=value)
    if not p.tau_sd >= 0:
        raise UserError("task.params.tau_sd", "must be >= 0", value=p.tau_sd)
    if not 0 < p.goal_tol < np.pi:
        raise UserError("task.params.goal_tol", "must lie in (0, π)", value=p.goal_tol)
    n_steps = round(p.horizon / p.dt)
    per_sample = round(1.0 / (p.record_hz * p.dt))
    if per_sample < 1 or abs(per_sample * p.record_hz * p.dt - 1.0) > 1e-9:
        raise UserError("task.params.dt", "1/record_hz must be a whole number of integration steps",
                        "choose dt such that 1/(record_hz·dt) is an integer", value=p.dt)
    if abs(n_steps * p.dt - p.horizon) > 1e-9 * p.horizon:
        raise UserError("task.params.dt", "the horizon must be a whole number of integration steps",
                        "choose dt dividing the horizon", value=p.dt)
    return n_steps, per_sample


def simulate(theta: Array, tau_max: Array, params: PendulumParams, *, record: bool = True,
             phi0: float = 0.0, omega0: float = 0.0) -> Trajectories:
    """Integrate B pendulum episodes together (velocity Verlet as kick-drift-kick, see the module docstring).

    Args:
        theta: bang-bang switching times [t1, t2], shape (B, 2).
        tau_max: maximum torque of each episode, shape (B,).
        params: the task parameters.
        record: keep φ and φ̇ at ``record_hz`` (costs memory R·B floats each).
        phi0, omega0: initial raw angle in (−π, π) and velocity (thesis: 0, 0; others test the physics).

    Returns:
        `Trajectories` of the B episodes.
    """
    theta = np.asarray(theta, dtype=float)
    tau_max = np.asarray(tau_max, dtype=float)
    n_steps, per_sample = _validate(params)
    batch = theta.shape[0]
    h = params.dt
    inertia = params.mass * params.length**2
    grav = params.gravity / params.length
    tol = params.goal_tol

    if not abs(phi0) < np.pi:
        raise ValueError(f"phi0 must lie in (-π, π), got {phi0}")
    kick = 0.5 * h * grav
    phi = np.full(batch, float(phi0))
    omega = np.full(batch, float(omega0))
    g_kick = np.sin(phi) * -kick  # ½h · gravity's angular acceleration −(g/l)·sin φ
    # Until an episode ends φ stays in (−π, π): it cannot pass upright without entering the goal
    # region, so α = π − |φ|. A step that jumps past upright gives α < 0 < tol and also ends it.
    alpha = np.pi - np.abs(phi)
    alpha_new = np.empty(batch)
    scratch = np.empty(batch)
    area = np.zeros(batch)
    half_h = np.full(batch, 0.5 * h)  # trapezoid weight: ½h while the episode runs, 0 after it ended
    goal = np.full(batch, tol)  # arrival threshold on α; −inf once the episode ended
    t_end = np.full(batch, params.horizon)
    reached = np.zeros(batch, dtype=bool)

    n_rec = n_steps // per_sample + 1 if record else 0
    rec_phi = np.full((n_rec, batch), np.nan)  # after an episode ends: NaN, never read
    rec_omega = np.full((n_rec, batch), np.nan)
    if record:
        rec_phi[0] = phi
        rec_omega[0] = omega

    # The torque kicks of a block of steps are computed at once (bounded memory), the state is
    # updated in place: the per-step numpy overhead dominates for the small batches of a run.
    block = max(16, min(1000, 2_000_000 // max(batch, 1)))
    running = True
    for k0 in range(0, n_steps, block):
        k1 = min(n_steps, k0 + block)
        impulse = bang_bang.impulse(theta, np.arange(k0, k1 + 1) * h, tau_max)
        u_kick = np.ascontiguousarray(np.diff(impulse, axis=1).T) / (2.0 * inertia)  # ½h · mean u/(m l²)
        for k in range(k0, k1):
            u = u_kick[k - k0]
            omega += u  # kick: ω_{k+½} = ω_k + ½h·(ū_k/(m l²) − (g/l)·sin φ_k)
            omega += g_kick
            np.multiply(omega, h, out=scratch)  # drift: φ_{k+1} = φ_k + h·ω_{k+½}
            phi += scratch
            np.sin(phi, out=g_kick)
            g_kick *= -kick
            omega += u  # kick: ω_{k+1} = ω_{k+½} + ½h·(ū_k/(m l²) − (g/l)·sin φ_{k+1})
            omega += g_kick
            np.abs(phi, out=alpha_new)  # α = π − |φ| while running (see above)
            np.subtract(np.pi, alpha_new, out=alpha_new)
            np.add(alpha, alpha_new, out=scratch)
            scratch *= half_h
            area += scratch
            if record and (k + 1) % per_sample == 0:
                rec_phi[(k + 1) // per_sample] = phi
                rec_omega[(k + 1) // per_sample] = omega
            arrived = np.less(alpha_new, goal)
            if arrived.any():
                i = np.flatnonzero(arrived)
                frac = (alpha[i] - tol) / (alpha[i] - alpha_new[i])
                # replace the full step's trapezoid by the one up to the crossing, where α = tol
                area[i] += 0.5 * h * (frac * (alpha[i] + tol) - (alpha[i] + alpha_new[i]))
                t_end[i] = (k + frac) * h
                reached[i] = True
                half_h[i] = 0.0
                goal[i] = -np.inf
                running = not reached.all()
                if not running:
                    break
            alpha, alpha_new = alpha_new, alpha
        if not running:
            break

    t = np.arange(n_rec) * (per_sample * h)
    n_samples = np.minimum(np.floor(t_end / (per_sample * h) + 1e-9).astype(int) + 1, n_rec)
    return Trajectories(area, t_end, reached, t, rec_phi, rec_omega, n_samples)


def count_swings(omega: Array) -> int:
    """Number of swings: direction reversals of the angular velocity samples (shape (R,)) + 1.

    Counted as the thesis does: a swing-up whose single reversal precedes the goal uses two swings.
    Zero samples (the start at rest) are skipped; an episode that never moves has 0 swings.
    """
    signs = np.sign(omega[omega != 0])
    if signs.size == 0:
        return 0
    return int(np.count_nonzero(signs[1:] != signs[:-1])) + 1


@register_task
class NoisyPendulum(Task):
    """Bang-bang swing-up of a pendulum whose maximum torque is unknown per episode (thesis 4.4.2).

    ``rollout`` series (at ``record_hz``, until the episode ends): ``t``, ``angle`` (α, from
    upright), ``theta`` (raw angle φ from hanging down), ``velocity`` (φ̇), ``torque`` (u).
    ``info``: ``tau_max`` drawn, ``reached`` (1/0), ``t_goal`` (time the goal was reached, NaN if
    not), ``swings`` (velocity direction reversals before the episode ended, plus one: the thesis'
    two-swing solution has swings = 2).

    ``truth`` averages the default-weighted cost over ``truth_nodes`` equal-probability quantiles
    of τ_max (the cost is a deterministic function of θ and τ_max): a deterministic, stratified
    estimate of the true mean and sd whose error shrinks like 1/truth_nodes. It costs
    truth_nodes episodes per θ.
    """

    name = "noisy_pendulum"
    summary = "swing a pendulum with an unknown maximum torque up with a bang-bang policy (thesis 4.4.2)"
    cost_terms: ClassVar[dict[str, str]] = {
        "angle": "∫ α(t) dt, α ∈ [0, π] the angle from upright (rad·s), until the episode ends",
        "effort": "∫ u(t)² dt, the squared torque (N²m²s), until the episode ends",
    }
    default_weights: ClassVar[dict[str, float]] = {"angle": 0.01, "effort": 0.0001}
    policy_kinds = ("bang_bang",)
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = dict(bang_bang.BangBang.default_bounds)
    Params = PendulumParams

    def __init__(self, params: Any, policy: Policy) -> None:
        super().__init__(params, policy)
        _validate(params)
        if not isinstance(policy, bang_bang.BangBang):
            raise UserError("policy.kind", "noisy_pendulum runs bang_bang policies only", value=policy.kind)

    def rollout(self, theta: Array, rng: np.random.Generator) -> Rollout:
        """One episode of θ = [t1, t2] (shape (2,)); τ_max is the one draw taken from ``rng``."""
        return self.rollout_batch(np.asarray(theta, dtype=float)[None, :], [rng])[0]

    def rollout_batch(self, thetas: Array, rngs: Sequence[np.random.Generator]) -> list[Rollout]:
        """B episodes stepped together; thetas shape (B, 2), one τ_max drawn from each rng."""
        thetas = np.asarray(thetas, dtype=float).reshape(len(rngs), 2)
        p = self.params
        tau = np.array([r.normal(p.tau_mean, p.tau_sd) for r in rngs])
        traj = simulate(thetas, tau, p, record=True)
        phi = np.ascontiguousarray(traj.phi.T)
        omega = np.ascontiguousarray(traj.omega.T)
        with np.errstate(invalid="ignore"):  # samples after an episode's end are NaN and cut below
            alpha = angle_from_upright(phi)
        u = np.asarray(bang_bang.torque(thetas, traj.t, tau))
        out = []
        for b in range(len(rngs)):
            n = int(traj.n_samples[b])
            terms = {"angle": float(traj.angle[b]), "effort": float(tau[b] ** 2 * traj.t_end[b])}
            series = {"t": traj.t[:n], "angle": alpha[b, :n], "theta": phi[b, :n],
                      "velocity": omega[b, :n], "torque": u[b, :n]}
            ok = bool(np.isfinite(list(terms.values())).all() and np.isfinite(phi[b, :n]).all()
                      and np.isfinite(omega[b, :n]).all())
            info = {"tau_max": float(tau[b]), "reached": float(traj.reached[b]),
                    "t_goal": float(traj.t_end[b]) if traj.reached[b] else float("nan"),
                    "swings": float(count_swings(omega[b, :n]))}
            out.append(Rollout(terms=terms, series=series, diverged=not ok,
                               error="" if ok else "non-finite pendulum state", info=info))
        return out

    def truth(self, theta: Array) -> tuple[Array, Array] | None:
        """Mean and sd of the default-weighted cost at θ, shape (M, 2) -> ((M,), (M,)).

        E[J] ≈ (1/K) Σ_k J(θ, τ_k) and sd² ≈ (1/K) Σ_k J(θ, τ_k)² − E[J]², with the K =
        ``truth_nodes`` quantiles τ_k = tau_mean + tau_sd·Φ⁻¹((k + ½)/K).
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        p = self.params
        nodes = p.tau_mean + p.tau_sd * ndtri((np.arange(p.truth_nodes) + 0.5) / p.truth_nodes)
        w = self.default_weights
        cost = np.empty((theta.shape[0], p.truth_nodes))
        rows = max(1, 20000 // p.truth_nodes)
        for s in range(0, theta.shape[0], rows):
            chunk = theta[s:s + rows]
            th = np.repeat(chunk, p.truth_nodes, axis=0)
            tau = np.tile(nodes, chunk.shape[0])
            traj = simulate(th, tau, p, record=False)
            j = w["angle"] * traj.angle + w["effort"] * tau**2 * traj.t_end
            cost[s:s + chunk.shape[0]] = j.reshape(chunk.shape[0], p.truth_nodes)
        return cost.mean(axis=1), cost.std(axis=1)
