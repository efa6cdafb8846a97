"""Exponential power arm policies of the uBot-5 variable-risk experiments (thesis 4.4.3).

θ = [lam_left, lam_right, lam_lateral] ∈ [1, 15]³. Each arm joint group i is driven with the
commanded fraction of its DC motor power::

    τ_i(t) = e^{−λ_i t},   0 <= τ_i(t) <= 1,

with the shoulder/elbow pitch of the left arm (λ_left) and of the right arm (λ_right) specified
separately and the shoulder roll/yaw (lateral) motion mirrored between the arms (λ_lateral). Once
every τ_i(t) < r (``retract_below``, thesis: 0.25) the arms are retracted to their nominal pose,
i.e. from t_r = ln(1/r)/min_i λ_i on. Left and right pitch are symmetric with respect to cost, so
the ordering constraint λ_left >= λ_right (c = λ_right − λ_left <= 0) removes the mirror copy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.policies.registry import register_policy

Array = np.ndarray


def power(theta: Array, t: Array | float) -> Array:
    """Commanded power fractions τ_i(t) = e^{−λ_i t} (thesis 4.4.3).

    Args:
        theta: [lam_left, lam_right, lam_lateral], shape (3,) or (B, 3).
        t: time(s) >= 0, scalar or shape (T,).

    Returns:
        τ of shape theta.shape[:-1] + t.shape + (3,), last axis [left pitch, right pitch, lateral]:
        (B, 3) for a batch at a scalar t, (B, T, 3) for times of shape (T,).
    """
    theta = np.asarray(theta, dtype=float)
    t = np.asarray(t, dtype=float)
    lam = theta.reshape(theta.shape[:-1] + (1,) * t.ndim + (3,))
    exponent = np.asarray(-lam * t[..., None])
    # the C library's exp, element by element: numpy's SIMD exp differs from it in the last bit on
    # some CPUs, and the simulator's compiled episode loop (varisk_cli/sim/compiled.py) uses it, so
    # a trajectory is the same on every machine and in both engines
    return np.array(list(map(math.exp, exponent.ravel().tolist())), dtype=float).reshape(exponent.shape)


def retract_time(theta: Array, retract_below: float = 0.25) -> Array:
    """t_r = ln(1/r)/min_i λ_i: the time after which every τ_i(t) < r and the arms retract.

    Args:
        theta: shape (3,) or (B, 3). retract_below: r in (0, 1).

    Returns:
        t_r, shape theta.shape[:-1].
    """
    theta = np.asarray(theta, dtype=float)
    return np.asarray(np.log(1.0 / retract_below) / theta.min(axis=-1))


@register_policy
class ExponentialPower(Policy):
    """θ = [lam_left, lam_right, lam_lateral]: exponentially decaying arm power (thesis 4.4.3)."""

    kind = "exponential"
    required_names = ("lam_left", "lam_right", "lam_lateral")
    units: ClassVar[dict[str, str]] = {"lam_left": "1/s", "lam_right": "1/s", "lam_lateral": "1/s"}
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {
        "retract_below": (0.25, "retract the arms once every power fraction τ_i(t) is below this"),
    }
    #: The thesis' range 1 <= λ_i <= 15.
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = {
        "lam_left": (1.0, 15.0), "lam_right": (1.0, 15.0), "lam_lateral": (1.0, 15.0),
    }

    def __init__(self, bounds: Mapping[str, Sequence[float]], **settings: Any) -> None:
        super().__init__(bounds, **settings)
        if self.names != self.required_names:
            raise UserError("policy.bounds", f"exponential needs parameters {list(self.required_names)} in this order",
                            "name the bounds lam_left, lam_right, lam_lateral", value=list(self.names))
        self.retract_below = float(self.settings.get("retract_below", self.settings_doc["retract_below"][0]))
        if not 0.0 < self.retract_below < 1.0:
            raise UserError("policy.settings.retract_below", "must lie in (0, 1)", value=self.retract_below)

    @property
    def n_constraints(self) -> int:
        return 1

    def constraint_names(self) -> list[str]:
        return ["lam_left >= lam_right (ordering)"]

    def constraints(self, theta: Array) -> tuple[Array, Array]:
        """c (1,) = [λ_right − λ_left], dc (1, 3) = [[−1, 1, 0]]."""
        theta = np.asarray(theta, dtype=float)
        return np.array([theta[1] - theta[0]]), np.array([[-1.0, 1.0, 0.0]])

    def power(self, theta: Array, t: Array | float) -> Array:
        """τ_i(t), shape theta.shape[:-1] + t.shape + (3,); see the module function `power`."""
        return power(theta, t)

    def retract_time(self, theta: Array) -> Array:
        """When retraction starts, shape theta.shape[:-1]; see the module function `retract_time`."""
        return retract_time(theta, self.retract_below)
