"""Right-arm joint-space cubic spline of the heavy-lifting experiment (thesis 5.3).

"The policy was represented as a cubic spline trajectory in the right arm joint space with 7 open
parameters [...] 4 shoulder and elbow waypoint positions and 3 time parameters. The start and end
configurations were fixed. Joint velocities at the waypoints were computed using the tangent
method [24]." Here

    θ = [wp1_shoulder, wp1_elbow, wp2_shoulder, wp2_elbow, t1, t2, t3]

with the waypoint angles in rad and the time parameters the durations (s) of the three segments,
so the knots are at 0, t1, t1 + t2 and t1 + t2 + t3 (positive durations need no ordering
constraint). Knots: the fixed start pose (``start_shoulder``, ``start_elbow``), the two waypoints,
the fixed end pose; after the last knot the end pose is held.

**The tangent method** (the thesis' [24], whose entry is not in our copy of the text; the rule is
Craig's, *Introduction to Robotics*, sec. 7.3, "cubic polynomials for a path with via points"): at
each via point k, with the straight-line slopes s_k = (q_k − q_{k−1}) / Δt_k of the segments on
either side, the velocity is

    q̇_k = (s_k + s_{k+1}) / 2   if s_k and s_{k+1} have the same sign,   0 otherwise,

and the start and end velocities are 0. Each segment is then the cubic through its end positions
and velocities (`varisk_cli.policies.spline.cubic_coefficients`, eqs. 3.1-3.4).

No constraints: the thesis' lifting spline states none, and what a fast spline cannot do (the arm
motors' torque and speed limits, the balance) is what the task measures. The parameters are scaled
to [0, 1] by the algorithm (RSSGD works in the unit box), so σ = 0.075 is 7.5 % of each range.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.policies.registry import register_policy
from varisk_cli.policies.spline import cubic_coefficients

Array = np.ndarray

NAMES = ("wp1_shoulder", "wp1_elbow", "wp2_shoulder", "wp2_elbow", "t1", "t2", "t3")


def tangent_velocities(knots: Array, times: Array) -> Array:
    """Via-point velocities by the tangent method (module docstring).

    Args:
        knots: (..., K, J) joint positions at K knots; times: (..., K) increasing knot times.

    Returns:
        (..., K, J) velocities: 0 at the first and last knot.
    """
    knots = np.asarray(knots, dtype=float)
    times = np.asarray(times, dtype=float)
    slopes = np.diff(knots, axis=-2) / np.diff(times, axis=-1)[..., None]
    left, right = slopes[..., :-1, :], slopes[..., 1:, :]
    via = np.where(np.sign(left) == np.sign(right), 0.5 * (left + right), 0.0)
    zero = np.zeros_like(knots[..., :1, :])
    return np.concatenate([zero, via, zero], axis=-2)


def knots_of(theta: Array, start: Array, end: Array) -> tuple[Array, Array]:
    """(positions (..., 4, 2), times (..., 4)) of the spline's knots for θ (..., 7)."""
    theta = np.asarray(theta, dtype=float)
    lead = theta.shape[:-1]
    pos = np.empty((*lead, 4, 2))
    pos[..., 0, :] = start
    pos[..., 1, :] = theta[..., 0:2]
    pos[..., 2, :] = theta[..., 2:4]
    pos[..., 3, :] = end
    times = np.concatenate([np.zeros((*lead, 1)), np.cumsum(theta[..., 4:7], axis=-1)], axis=-1)
    return pos, times


def segments(theta: Array, start: Array, end: Array) -> tuple[Array, Array]:
    """Knot times (B, 4) and cubic coefficients (B, 3, 4, 2) [segment, (a, b, c, d), joint] of θ (B, 7)."""
    pos, times = knots_of(np.atleast_2d(theta), np.asarray(start, float), np.asarray(end, float))
    vel = tangent_velocities(pos, times)
    dt = np.diff(times, axis=-1)[..., None]
    coef = cubic_coefficients(pos[:, :-1], pos[:, 1:], vel[:, :-1], vel[:, 1:], dt)
    return times, np.stack(coef, axis=2)


def evaluate(times: Array, coef: Array, start: Array, end: Array, t: float) -> tuple[Array, Array]:
    """(angles, velocities), each (B, 2) [shoulder, elbow], at time t (s) of the splines `segments`
    returned. Before 0 the start pose is held, after the last knot the end pose."""
    b = times.shape[0]
    k = np.clip(np.sum(t >= times[:, 1:3], axis=1), 0, 2)
    rows = np.arange(b)
    a, vb, c, d = (coef[rows, k, j] for j in range(4))
    s = (t - times[rows, k])[:, None]
    q = a + s * (vb + s * (c + s * d))
    v = vb + s * (2.0 * c + s * 3.0 * d)
    if t <= 0.0:
        return np.broadcast_to(np.asarray(start, float), (b, 2)).copy(), np.zeros((b, 2))
    done = (t >= times[:, 3])[:, None]
    return np.where(done, np.asarray(end, float), q), np.where(done, 0.0, v)


def reference(theta: Array, t: float, start: Array, end: Array) -> tuple[Array, Array]:
    """Reference (angles, velocities), each (B, 2) [shoulder, elbow], at time t (s) for θ (B, 7)."""
    times, coef = segments(theta, start, end)
    return evaluate(times, coef, start, end, t)


@register_policy
class LiftSpline(Policy):
    """θ = [wp1_shoulder, wp1_elbow, wp2_shoulder, wp2_elbow, t1, t2, t3]: the right arm's lifting
    spline, start and end poses fixed, via velocities by the tangent method (module docstring)."""

    kind = "lift_spline"
    required_names = NAMES
    units: ClassVar[dict[str, str]] = {n: ("s" if n.startswith("t") else "rad") for n in NAMES}
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {
        "start_shoulder": (-0.19, "right shoulder-pitch angle of the fixed start pose (rad): bottle on the floor"),
        "start_elbow": (1.78, "right elbow angle of the fixed start pose (rad)"),
        "end_shoulder": (2.95, "right shoulder-pitch angle of the fixed end (goal) pose (rad): bottle above the head"),
        "end_elbow": (0.35, "right elbow angle of the fixed end pose (rad)"),
    }
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = {
        "wp1_shoulder": (-0.2, 2.0), "wp1_elbow": (-0.5, 2.4), "wp2_shoulder": (0.5, 3.0),
        "wp2_elbow": (-0.5, 2.4), "t1": (0.1, 1.5), "t2": (0.1, 1.5), "t3": (0.1, 1.5),
    }

    def __init__(self, bounds: Mapping[str, Sequence[float]], **settings: Any) -> None:
        super().__init__(bounds, **settings)
        if self.names != self.required_names:
            raise UserError("policy.bounds", f"lift_spline needs parameters {list(NAMES)} in this order",
                            "name the bounds " + ", ".join(NAMES), value=list(self.names))
        for i, n in enumerate(self.names):
            if n.startswith("t") and not self.lower[i] > 0:
                raise UserError(f"policy.bounds.{n}", "a segment duration's lower bound must be positive",
                                "e.g. [0.1, 1.5]", value=[float(self.lower[i]), float(self.upper[i])])
        merged = {k: float(self.settings.get(k, default)) for k, (default, _) in self.settings_doc.items()}
        self.start = np.array([merged["start_shoulder"], merged["start_elbow"]])
        self.end = np.array([merged["end_shoulder"], merged["end_elbow"]])

    def duration(self, theta: Array) -> Array:
        """Time of the last knot, t1 + t2 + t3 (s), shape theta.shape[:-1]."""
        return np.sum(np.asarray(theta, dtype=float)[..., 4:7], axis=-1)

    def reference(self, theta: Array, t: float) -> tuple[Array, Array]:
        """(angles, velocities), each (B, 2), at time t for θ (B, 7) or (7,); see `reference`."""
        return reference(theta, t, self.start, self.end)
