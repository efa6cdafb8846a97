"""The simulated uBot-5 (MuJoCo): parameters, model, motors, balance LQR, batched impact rollouts.

Only this package (and the uBot tasks built on it) imports mujoco; the math layers never do.
"""

from varisk_cli.sim.arms import ArmController, ArmObs, HoldArms, retraction_power
from varisk_cli.sim.engine import BatchResult, simulate_batch, simulate_reference
from varisk_cli.sim.lqr import BalanceLqr, design_lqr
from varisk_cli.sim.model import ARM_JOINTS, MOTORS, build_model, release_angle
from varisk_cli.sim.params import UbotParams

__all__ = [
    "ARM_JOINTS",
    "MOTORS",
    "ArmController",
    "ArmObs",
    "BalanceLqr",
    "BatchResult",
    "HoldArms",
    "UbotParams",
    "build_model",
    "design_lqr",
    "release_angle",
    "retraction_power",
    "simulate_batch",
    "simulate_reference",
]
