"""Cubic-spline arm trajectories of the uBot-5 impact experiments (thesis 3.3.3, eqs 3.1-3.9).

θ = [alpha_shoulder, alpha_elbow, t_wp, t_f]: the shoulder- and elbow-pitch waypoint angles (rad,
relative to the same zero as the nominal pose), the time the waypoint is reached and the time the
arms are back at the nominal pose (s, both from the start of the response). Both arms move
symmetrically, so one trajectory per joint describes them. The motion has two cubic segments with
zero velocity at every knot::

    nominal (t = 0)  →  waypoint (t = t_wp)  →  nominal (t = t_f),   then hold the nominal pose.

The thesis defines d(α) of eqs 3.8-3.9 as "the minimum time required to move to the waypoint
positions given the uBot's maximum joint velocity", i.e. d = |Δα|/v for the slower joint; its
learned θ_low = [-0.681, 0.681, 0.174, 1.5] sits on exactly that boundary (0.681/(5π/4) = 0.173 s).
That is the default (``speed_factor`` k = 1). A cubic with zero end velocities moving by Δα in Δt
peaks at 1.5·|Δα|/Δt, so with k = 1 the *reference* may ask for up to 1.5 v and the motors (whose
back-EMF caps the speed) lag behind it; k = 1.5 makes every reference respect the limit. The
constraints are written per joint with |Δα| smoothed to sqrt(Δα² + δ²) so that they are
differentiable everywhere; this is conservative by at most k·δ/v seconds. The thesis reports its
θ to three decimals and its θ_high = [-0.562, -0.562, 0.143, 1.478] lies on the boundary rounded
down (0.562/(5π/4) = 0.1431 s), so the times are allowed a rounding tolerance ε (default 0.5 ms)::

    c_{wp,j} = k·sqrt(Δα_j² + δ²)/v − t_wp − ε          <= 0   (eq. 3.8), j ∈ {shoulder, elbow}
    c_{f,j}  = k·sqrt(Δα_j² + δ²)/v − (t_f − t_wp) − ε  <= 0   (eq. 3.9)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.policies.registry import register_policy

Array = np.ndarray

#: Peak speed of a zero-end-velocity cubic is PEAK_FACTOR·|Δα|/Δt.
PEAK_FACTOR = 1.5


def cubic_coefficients(alpha_i: ArrayLike, alpha_next: ArrayLike, vel_i: ArrayLike, vel_next: ArrayLike,
                       duration: ArrayLike) -> tuple[Array, Array, Array, Array]:
    """Solve eqs 3.1-3.4 for the segment from knot i to knot i+1 (all arguments broadcast).

    α_i = a, α_{i+1} = a + b·Δt + c·Δt² + d·Δt³, α̇_i = b, α̇_{i+1} = b + 2c·Δt + 3d·Δt², so::

        c = (3(α_{i+1} − α_i) − (2α̇_i + α̇_{i+1})·Δt) / Δt²
        d = (−2(α_{i+1} − α_i) + (α̇_i + α̇_{i+1})·Δt) / Δt³

    Returns:
        (a, b, c, d) of eq. 3.5, each of the broadcast shape.
    """
    a, end, b, vel_next, dt = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (alpha_i, alpha_next, vel_i, vel_next, duration)))
    delta = end - a
    c = (3.0 * delta - (2.0 * b + vel_next) * dt) / dt**2
    d = (-2.0 * delta + (b + vel_next) * dt) / dt**3
    return a.copy(), b.copy(), c, d


def _segment(a: Array, b: Array, c: Array, d: Array, s: Array) -> tuple[Array, Array]:
    """Eq. 3.5 and its derivative at local time s = t − t_i: (α, α̇)."""
    return a + s * (b + s * (c + s * d)), b + s * (2.0 * c + s * 3.0 * d)


def reference(theta: Array, t: Array | float, nominal: Array | Sequence[float] = (0.0, 0.0)) -> tuple[Array, Array]:
    """Desired shoulder- and elbow-pitch angles and velocities of both (symmetric) arms.

    Args:
        theta: [alpha_shoulder, alpha_elbow, t_wp, t_f], shape (4,) or (B, 4).
        t: time(s) since the start of the response, scalar or shape (T,); before 0 and after t_f
            the nominal pose is held.
        nominal: nominal [shoulder, elbow] angles, shape (2,).

    Returns:
        (angles, velocities), each of shape theta.shape[:-1] + t.shape + (2,), last axis
        [shoulder, elbow]: (B, 2) for a batch at a scalar t, (B, T, 2) for times of shape (T,).
    """
    theta = np.asarray(theta, dtype=float)
    t = np.asarray(t, dtype=float)
    shape = theta.shape[:-1] + (1,) * t.ndim
    waypoint = theta[..., 0:2].reshape((*shape, 2))
    t_wp = theta[..., 2].reshape((*shape, 1))
    t_f = theta[..., 3].reshape((*shape, 1))
    home = np.asarray(nominal, dtype=float)
    tt = t[..., None]
    zero = np.zeros(())
    out_c = cubic_coefficients(home, waypoint, zero, zero, t_wp)
    back_c = cubic_coefficients(waypoint, home, zero, zero, t_f - t_wp)
    out_pos, out_vel = _segment(*out_c, np.clip(tt, 0.0, t_wp))
    back_pos, back_vel = _segment(*back_c, np.clip(tt - t_wp, 0.0, t_f - t_wp))
    first = tt <= t_wp
    pos = np.where(first, out_pos, back_pos)
    vel = np.where(first, out_vel, back_vel)
    moving = (tt > 0.0) & (tt < t_f)
    return np.where(moving, pos, home), np.where(moving, vel, 0.0)


def min_times(theta: Array, nominal: Array | Sequence[float], max_speed: float, smoothing: float,
              factor: float = 1.0) -> tuple[Array, Array]:
    """Smoothed least time per joint to move between the nominal pose and the waypoint.

    d_j = k·sqrt(Δα_j² + δ²)/v with Δα_j = α_j − nominal_j (j = shoulder, elbow).

    Args:
        theta: shape (..., 4). nominal: shape (2,). max_speed: v (rad/s). smoothing: δ (rad).
        factor: k: 1 for the thesis' d = |Δα|/v, `PEAK_FACTOR` for a cubic whose peak respects v.

    Returns:
        (d, ∂d/∂α), both of shape (..., 2).
    """
    theta = np.asarray(theta, dtype=float)
    delta = theta[..., 0:2] - np.asarray(nominal, dtype=float)
    root = np.sqrt(delta**2 + smoothing**2)
    return factor * root / max_speed, factor * delta / (root * max_speed)


@register_policy
class CubicSpline(Policy):
    """θ = [alpha_shoulder, alpha_elbow, t_wp, t_f]: a symmetric two-segment arm spline (thesis 3.3.3).

    Four smooth constraints (see the module docstring): the shoulder and elbow speed limits on the
    way to the waypoint (eq. 3.8) and on the way back (eq. 3.9).
    """

    kind = "spline"
    required_names = ("alpha_shoulder", "alpha_elbow", "t_wp", "t_f")
    units: ClassVar[dict[str, str]] = {"alpha_shoulder": "rad", "alpha_elbow": "rad", "t_wp": "s", "t_f": "s"}
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {
        "nominal_shoulder": (0.0, "shoulder-pitch angle of the start and end pose (rad)"),
        "nominal_elbow": (0.0, "elbow-pitch angle of the start and end pose (rad)"),
        "max_speed": (5 * np.pi / 4, "joint speed limit v of eqs 3.8-3.9 (rad/s); uBot-5: 5π/4"),
        "smoothing": (0.01, "δ (rad) in the smoothed |Δα| ≈ sqrt(Δα² + δ²) of the speed constraints"),
        "speed_factor": (1.0, "k in d = k·|Δα|/v: 1 = the thesis' minimum time at full speed; 1.5 = the cubic's peak speed never exceeds v"),
        "tolerance": (0.0005, "ε (s) allowed on the time constraints: the rounding of θ reported to 3 decimals"),
    }
    #: Eqs 3.6-3.9 as a box; t_wp's lower limit d(α) is enforced by the constraints instead.
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = {
        "alpha_shoulder": (-1.5, 1.5), "alpha_elbow": (-1.0, 1.0), "t_wp": (0.05, 1.0), "t_f": (0.1, 1.5),
    }

    def __init__(self, bounds: Mapping[str, Sequence[float]], **settings: Any) -> None:
        super().__init__(bounds, **settings)
        if self.names != self.required_names:
            raise UserError("policy.bounds", f"spline needs parameters {list(self.required_names)} in this order",
                            "name the bounds alpha_shoulder, alpha_elbow, t_wp, t_f", value=list(self.names))
        merged = {k: self.settings.get(k, default) for k, (default, _) in self.settings_doc.items()}
        for key in ("max_speed", "smoothing", "speed_factor"):
            if not float(merged[key]) > 0:
                raise UserError(f"policy.settings.{key}", "must be positive", value=merged[key])
        if not 0.0 <= float(merged["tolerance"]) <= 0.01:
            raise UserError("policy.settings.tolerance", "must lie in [0, 0.01] s", value=merged["tolerance"])
        self.tolerance = float(merged["tolerance"])
        self.nominal = np.array([float(merged["nominal_shoulder"]), float(merged["nominal_elbow"])])
        self.max_speed = float(merged["max_speed"])
        self.smoothing = float(merged["smoothing"])
        self.speed_factor = float(merged["speed_factor"])

    @property
    def n_constraints(self) -> int:
        return 4

    def constraint_names(self) -> list[str]:
        return ["shoulder speed to waypoint (eq. 3.8)", "elbow speed to waypoint (eq. 3.8)",
                "shoulder speed back to nominal (eq. 3.9)", "elbow speed back to nominal (eq. 3.9)"]

    def constraints(self, theta: Array) -> tuple[Array, Array]:
        """c (4,) = [d_s − t_wp, d_e − t_wp, d_s − (t_f − t_wp), d_e − (t_f − t_wp)] − ε, dc (4, 4)."""
        theta = np.asarray(theta, dtype=float)
        d, dd = min_times(theta, self.nominal, self.max_speed, self.smoothing, self.speed_factor)
        t_wp, t_f = theta[2], theta[3]
        c = np.array([d[0] - t_wp, d[1] - t_wp, d[0] - (t_f - t_wp), d[1] - (t_f - t_wp)]) - self.tolerance
        dc = np.array([
            [dd[0], 0.0, -1.0, 0.0],
            [0.0, dd[1], -1.0, 0.0],
            [dd[0], 0.0, 1.0, -1.0],
            [0.0, dd[1], 1.0, -1.0],
        ])
        return c, dc

    def reference(self, theta: Array, t: Array | float) -> tuple[Array, Array]:
        """(angles, velocities) of shape theta.shape[:-1] + t.shape + (2,); see `reference`."""
        return reference(theta, t, self.nominal)
