"""Bang-bang torque policies of the noisy pendulum (thesis 4.4.2).

θ = [t1, t2] are switching times in seconds. The actuator applies its (unknown) maximum torque
τ_max in the positive direction, then in the negative one, then positive again::

    u(t) = +τ_max   for 0 <= t <= t1
    u(t) = -τ_max   for t1 < t <= t1 + t2
    u(t) = +τ_max   for t1 + t2 < t

`torque` evaluates u(t); `impulse` gives its exact integral ∫_0^t u(s) ds, which an integrator
uses to apply a switch that falls inside a step without losing accuracy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.policies.registry import register_policy

Array = np.ndarray


def _broadcast(theta: Array, t: Array | float, tau_max: Array | float) -> tuple[Array, Array, Array, Array]:
    """Switch times s1 = t1, s2 = t1 + t2, τ_max and t, shaped to broadcast to theta.shape[:-1] + t.shape."""
    theta = np.asarray(theta, dtype=float)
    t = np.asarray(t, dtype=float)
    expand = (slice(None),) * (theta.ndim - 1) + (None,) * t.ndim
    s1 = theta[..., 0][expand]
    s2 = (theta[..., 0] + theta[..., 1])[expand]
    tau = np.broadcast_to(np.asarray(tau_max, dtype=float), theta.shape[:-1])[expand]
    return s1, s2, tau, t


def torque(theta: Array, t: Array | float, tau_max: Array | float) -> Array:
    """The bang-bang torque u(t) of thesis 4.4.2.

    Args:
        theta: [t1, t2], shape (2,) or batched (B, 2).
        t: time(s) >= 0, scalar or shape (T,).
        tau_max: maximum torque, scalar or shape (B,) (one per episode).

    Returns:
        u, shape theta.shape[:-1] + t.shape: (T,) or (B, T), () or (B,) for a scalar t.
    """
    s1, s2, tau, t = _broadcast(theta, t, tau_max)
    sign = np.where((t > s1) & (t <= s2), -1.0, 1.0)
    return np.asarray(sign * tau)


def impulse(theta: Array, t: Array | float, tau_max: Array | float) -> Array:
    """Exact torque integral F(t) = ∫_0^t u(s) ds = τ_max · (t − 2·clip(t − t1, 0, t2)).

    Args and returns as `torque`.
    """
    s1, s2, tau, t = _broadcast(theta, t, tau_max)
    negative = np.minimum(np.maximum(t - s1, 0.0), s2 - s1)  # time spent at −τ_max so far
    return np.asarray(tau * (t - 2.0 * negative))


@register_policy
class BangBang(Policy):
    """θ = [t1, t2]: switching times (s) of a ±τ_max bang-bang torque (thesis 4.4.2)."""

    kind = "bang_bang"
    required_names = ("t1", "t2")
    units: ClassVar[dict[str, str]] = {"t1": "s", "t2": "s"}
    #: The thesis' policy space, 0 <= t1, t2 <= 1.5 s.
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = {"t1": (0.0, 1.5), "t2": (0.0, 1.5)}

    def __init__(self, bounds: Mapping[str, Sequence[float]], **settings: Any) -> None:
        super().__init__(bounds, **settings)
        if self.names != self.required_names:
            raise UserError("policy.bounds", f"bang_bang needs parameters {list(self.required_names)} in this order",
                            "name the bounds t1 then t2", value=list(self.names))

    def torque(self, theta: Array, t: Array | float, tau_max: Array | float) -> Array:
        """u(t) for θ of shape (2,) or (B, 2); see the module function `torque`."""
        return torque(theta, t, tau_max)

    def impulse(self, theta: Array, t: Array | float, tau_max: Array | float) -> Array:
        """∫_0^t u(s) ds for θ of shape (2,) or (B, 2); see the module function `impulse`."""
        return impulse(theta, t, tau_max)
