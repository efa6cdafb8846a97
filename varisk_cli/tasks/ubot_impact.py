"""Impact recovery of the uBot-5 with cubic-spline arm motions (thesis ch. 3, sec. 3.3-3.4).

The simulated robot (`varisk_cli.sim`) is struck in the back by the 3.3 kg pendulum bob with a
momentum drawn around ``momentum`` (thesis: 5.6 Ns low, 6.7 ± 1.0 Ns high, which
`configs/ubot_impact_high.yaml` runs at 7.7 Ns, the model's fixed-arm 50 % point; normal trial-to-trial variation
of s.d. 0.1 Ns, see `varisk_cli.tasks._ubot`). About 50 ms after the IMU detects the impact both arms follow the symmetric cubic spline of
θ = [alpha_shoulder, alpha_elbow, t_wp, t_f] (`varisk_cli.policies.spline`, eqs. 3.1-3.5, zero
waypoint velocities), tracked by the fixed joint PD drivers; the constraints 3.6-3.9 are checked
before anything is simulated. The fixed-arm control policy of sec. 3.4 is any θ whose waypoint is
the nominal pose, [0, 0, t_wp, t_f] (the waypoint angles are offsets from the robot's arm pose,
`UbotParams.arm_initial`; the reference then never moves), or ``fixed_arms: true``.

Cost (eq. 3.10), over the T = 3.5 s window after the impact sampled at 100 Hz (`_ubot`)::

    J = ∫ x_wheel² + ẋ_wheel² + g(x(t))·I(t)·V dt,   g = 0.001, or 0.005 from the failure on,

reported as named terms so that J = Σ_k w_k·term_k with the default weights:

    wheel          ∫ x_wheel² + ẋ_wheel² dt         (x in cm, ẋ in cm/s) weight 1
    energy         ∫ I·V dt                          (J)                  weight 0.001
    energy_failed  ∫ I·V dt from the failure on      (J; 0 if none)       weight 0.004 (0.001 + 0.004 = 0.005)
    diverged       1 if the simulation diverged      (-)                  weight 100 (a finite penalty)

Unit convention: the wheel term is in centimetres (cm²·s + cm²/s, `WHEEL_UNIT` × the SI value) and the
energy in joules, integrated by the rectangle rule over the 100 Hz samples. That is the convention
that reproduces the thesis' magnitudes: its fixed-arm cost at 5.6 Ns is 1554.59 of which the energy
term is 0.001 × 194.03 J = 0.19 (sec. 3.4, Table 3.1); in SI units the energy would instead be about
a third of the cost and the learning would trade off something else.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.policies.spline import CubicSpline
from varisk_cli.sim.arms import ArmController
from varisk_cli.sim.engine import BatchResult
from varisk_cli.sim.model import ArmMode
from varisk_cli.sim.policy_controllers import ELBOW, SHOULDER_PITCH, SplineArms
from varisk_cli.tasks._ubot import UbotTask, UbotTaskParams, Window
from varisk_cli.tasks.registry import register_task

Array = np.ndarray

#: m² → cm²: the wheel term of eq. 3.10 in the thesis' magnitudes (module docstring).
WHEEL_UNIT = 1.0e4


@dataclass(frozen=True)
class ImpactParams(UbotTaskParams):
    """Parameters of `ubot_impact` (see `UbotTaskParams`; momentum default: the low impact)."""

    momentum: float = field(default=5.6, metadata={
        "doc": "target impact momentum of the pendulum bob (Ns); thesis: 5.6 (low impact), 6.7 (high impact)"})


@register_task
class UbotImpact(UbotTask):
    """uBot-5 impact recovery with a symmetric cubic-spline arm response (thesis 3.3-3.4, eq. 3.10)."""

    name = "ubot_impact"
    summary = "uBot-5 recovers from a pendulum impact with cubic-spline arm motions (thesis ch. 3, eq. 3.10)"
    cost_terms: ClassVar[dict[str, str]] = {
        "wheel": "∫ x_wheel² + ẋ_wheel² dt over the 3.5 s after the impact, x in cm and ẋ in cm/s (cm²·s + cm²/s)",
        "energy": "∫ I(t)·V dt, all 11 motors' total absolute current at the 13.1 V system voltage, over the window (J)",
        "energy_failed": "∫ I(t)·V dt from the latched failure to the window's end (J); 0 without failure",
        "diverged": "1 if the simulation diverged (numerically unstable), else 0",
    }
    #: eq. 3.10: g = 0.001 before, 0.001 + 0.004 = 0.005 after a failure; a diverged episode costs 100.
    default_weights: ClassVar[dict[str, float]] = {"wheel": 1.0, "energy": 0.001, "energy_failed": 0.004,
                                                  "diverged": 100.0}
    policy_kinds = ("spline",)
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = dict(CubicSpline.default_bounds)
    Params = ImpactParams
    arm_mode: ArmMode = "pd"

    def __init__(self, params: Any, policy: Policy) -> None:
        super().__init__(params, policy)
        assert isinstance(policy, CubicSpline)
        for name, j in (("nominal_shoulder", 0), ("nominal_elbow", 1)):
            if policy.nominal[j] != 0.0:
                raise UserError(f"policy.settings.{name}",
                                "the uBot-5 spline's angles are offsets from the robot's arm pose "
                                "(UbotParams.arm_initial), so its nominal pose is 0",
                                "leave nominal_shoulder and nominal_elbow out; move the pose with "
                                "task.params.sim.arm_initial", value=float(policy.nominal[j]))
        initial = np.asarray(self.sim_params.arm_initial)
        self.nominal = initial[[SHOULDER_PITCH[0], ELBOW[0]]]
        if not (np.all(initial[SHOULDER_PITCH] == self.nominal[0]) and np.all(initial[ELBOW] == self.nominal[1])):
            raise UserError("task.params.sim.arm_initial", "the spline moves both arms alike, so both need the "
                            "same shoulder and elbow pitch", "give both arms the same pose", list(initial))

    def controller(self, thetas: Array) -> ArmController:
        return SplineArms(thetas, self.sim_params, self.nominal)

    def terms(self, w: Window, res: BatchResult, i: int) -> dict[str, float]:
        return {"wheel": WHEEL_UNIT * float(w.wheel[i]), "energy": float(w.energy[i]),
                "energy_failed": float(w.energy_failed[i]), "diverged": float(res.diverged[i])}
