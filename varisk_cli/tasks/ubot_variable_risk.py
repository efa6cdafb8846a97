"""Variable-risk impact recovery of the uBot-5 with exponential arm power (thesis sec. 4.4.3).

The simulated robot is struck by the pendulum with ``momentum`` (default 9.1 Ns, as
`configs/ubot_variable_risk.yaml`: the lower bound of the thesis' 9.9 ± 0.8 Ns, whose ± is the video
estimate's measurement error, where the simulated arms have the authority the experiment needs
(issue 24, experiments/ubot_variable_risk); the thesis' 9.9 Ns by ``momentum: 9.9``; trial to trial
the momentum varies with s.d. 0.1 Ns), which the wheel LQR alone cannot absorb. About 50 ms after
the IMU detects the impact every arm joint is driven with the commanded motor power τ_i(t) =
e^{−λ_i t} (`varisk_cli.policies.exponential`) as a terminal-voltage fraction: θ = [lam_left,
lam_right, lam_lateral] ∈ [1, 15]³ sets the left and right shoulder/elbow pitch (dorsal) and the
mirrored shoulder roll/yaw (lateral) motions, each joint in the direction ``power_direction`` gives
it; once every τ_i < 0.25 (``policy.settings.retract_below``) the arms are retracted to the nominal
pose (`UbotParams.arm_initial`) by the fixed low-gain controller. The ordering constraint λ_left >=
λ_right is checked before anything is simulated. ``fixed_arms: true`` instead holds the arms with
the PD drivers (the baseline of Fig. 4.6).

Cost (eq. 4.43), over the T = 3.5 s window after the impact sampled at 100 Hz (`_ubot`)::

    J = h(x(T)) + ∫ (1/10)·I(t)·V(t) dt,   h = 5 if the robot failed, else 0,

as named terms (J = Σ_k w_k·term_k with the default weights):

    energy     ∫ Σ_motors |V_j(t)|·|I_j(t)| dt, each motor's terminal voltage   (J)   weight 0.1
    failure    1 if the failure detector latched   weight 5
    diverged   1 if the simulation diverged        weight 100 (a finite penalty)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy
from varisk_cli.policies.exponential import ExponentialPower
from varisk_cli.sim.arms import ArmController
from varisk_cli.sim.engine import BatchResult
from varisk_cli.sim.model import ArmMode
from varisk_cli.sim.policy_controllers import ExponentialArms
from varisk_cli.tasks._ubot import UbotTask, UbotTaskParams, Window
from varisk_cli.tasks.registry import register_task

Array = np.ndarray

#: Dorsal pitch (negative shoulder pitch and elbow: backwards) and outward/upward lateral motion
#: (positive shoulder roll and yaw, mirrored by the joint axes), in `ARM_JOINTS` order.
DORSAL_LATERAL = (-1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0)


@dataclass(frozen=True)
class VariableRiskParams(UbotTaskParams):
    """Parameters of `ubot_variable_risk` (see `UbotTaskParams`; momentum default: 9.1 Ns, the study's)."""

    momentum: float = field(default=9.1, metadata={
        "doc": "target impact momentum of the pendulum bob (Ns); thesis 4.4.3: 9.9 ± 0.8 (a measurement error); "
               "9.1, its lower bound, is where the simulated arms' authority gives 4.4.3's picture (issue 24)"})
    power_direction: tuple[float, ...] = field(default=DORSAL_LATERAL, metadata={
        "doc": "voltage sign (or scale in [-1, 1]) per arm joint, ARM_JOINTS order (l/r shoulder pitch, roll, "
               "yaw, elbow); assumed: dorsal pitch (-1) and outward lateral (+1) motion"})


@register_task
class UbotVariableRisk(UbotTask):
    """uBot-5 recovery from a 9.1 Ns impact with exponential arm power profiles (thesis 4.4.3, eq. 4.43)."""

    name = "ubot_variable_risk"
    summary = ("uBot-5 recovers from a 9.1 Ns impact (the thesis' 9.9 ± 0.8 at its lower bound) with exponential "
               "arm power (thesis 4.4.3, eq. 4.43)")
    cost_terms: ClassVar[dict[str, str]] = {
        "energy": "∫ Σ|V_j(t)|·|I_j(t)| dt over the 11 motors, each at its own terminal voltage, in the 3.5 s after the impact (J)",
        "failure": "h: 1 if the latched failure detector fired (the robot did not recover), else 0",
        "diverged": "1 if the simulation diverged (numerically unstable), else 0",
    }
    #: eq. 4.43: 1/10 on the energy, h = 5 on failure; a diverged episode costs 100.
    default_weights: ClassVar[dict[str, float]] = {"energy": 0.1, "failure": 5.0, "diverged": 100.0}
    policy_kinds = ("exponential",)
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = dict(ExponentialPower.default_bounds)
    Params = VariableRiskParams
    arm_mode: ArmMode = "power"

    def __init__(self, params: Any, policy: Policy) -> None:
        super().__init__(params, policy)
        assert isinstance(policy, ExponentialPower)
        self.retract_below = policy.retract_below
        direction = np.asarray(params.power_direction, dtype=float)
        if direction.shape != (8,) or not np.all(np.abs(direction) <= 1.0):
            raise UserError("task.params.power_direction", "needs 8 values in [-1, 1], one per arm joint",
                            "e.g. [-1, 1, 1, -1, -1, 1, 1, -1]", value=list(params.power_direction))
        self.direction = direction

    def controller(self, thetas: Array) -> ArmController:
        return ExponentialArms(thetas, self.sim_params, self.direction, self.retract_below)

    def terms(self, w: Window, res: BatchResult, i: int) -> dict[str, float]:
        return {"energy": float(w.energy_terminal[i]), "failure": float(w.failed[i]), "diverged": float(res.diverged[i])}
