"""The right arm executing the lifting spline of `varisk_cli.policies.lift_spline` (thesis 5.3).

`LiftArms` is a "pd" `ArmController`: the right shoulder pitch and elbow follow the spline's
(angle, velocity) references, tracked by the fixed joint PD drivers; every other arm joint holds
`UbotParams.arm_initial`. The spline's coefficients are solved once per θ, and every episode of a
batch is evaluated at the same time since the start (all lifts start at t = 0), so an episode's
commands do not depend on its batch.
"""

from __future__ import annotations

import numpy as np

from varisk_cli.policies.lift_spline import LiftSpline, evaluate, segments
from varisk_cli.sim.arms import ArmObs
from varisk_cli.sim.model import ArmMode
from varisk_cli.sim.params import UbotParams

Array = np.ndarray
#: Columns of the right shoulder pitch and right elbow in `ARM_JOINTS` order.
R_SHOULDER, R_ELBOW = 4, 7


class LiftArms:
    """PD references (B, 2, 8) from lifting splines θ (B, 7)."""

    mode: ArmMode = "pd"

    def __init__(self, thetas: Array, params: UbotParams, policy: LiftSpline) -> None:
        self.thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        self.params, self.policy = params, policy
        self.times, self.coef = segments(self.thetas, policy.start, policy.end)
        self.hold = np.asarray(params.arm_initial, dtype=float)

    def take(self, idx: Array) -> LiftArms:
        out = object.__new__(LiftArms)
        out.thetas, out.params, out.policy, out.hold = self.thetas[idx], self.params, self.policy, self.hold
        out.times, out.coef = self.times[idx], self.coef[idx]
        return out

    def __call__(self, obs: ArmObs) -> Array:
        b = obs.q.shape[0]
        ref = np.zeros((b, 2, 8))
        ref[:, 0] = self.hold
        if b:
            q, v = evaluate(self.times, self.coef, self.policy.start, self.policy.end, float(obs.t[0]))
            ref[:, 0, R_SHOULDER], ref[:, 0, R_ELBOW] = q[:, 0], q[:, 1]
            ref[:, 1, R_SHOULDER], ref[:, 1, R_ELBOW] = v[:, 0], v[:, 1]
        return ref
