"""Elbow cable loads of the arm motions the thesis ran without hardware damage (chs. 3 and 4.4.3).

The thesis' only hardware failures were elbow cables broken while bracing (6.3). Its impact
recovery experiments drove the same arms hard without a reported failure: 4.4.3 starts every
trial at full motor power (τ_i(0) = 1), 45 learning and 40 evaluation trials; ch. 3's spline motions
ran 10 + 20-25 learning and 2 × 10 evaluation trials per impact. A cable strength model must let
those motions survive. This script measures the peak link-side elbow cable load
(`varisk_cli.sim.damage.cable_load`, at the 1 kHz physics rate, as `BraceArms` measures it) of
``--policies`` random policies of each experiment (uniform in the configs' bounds, as their random
phases draw them), one episode each, and the damage probability p(damage | L) of each episode under
the shipped `DamageParams` and under the first pass' (1200 N × 0.8 × 12 mm, cv 0.15).

    python experiments/ubot_bracing/cable_loads.py --policies 40
    python experiments/ubot_bracing/cable_loads.py --policies 40 --cable-stiffness 323.904   # the elastic cable

(`load_paths.py` puts these loads beside the braces' under each cable and contact model.)
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from varisk_cli.config import load_config
from varisk_cli.errors import InfeasibleTheta
from varisk_cli.factory import build_task, task_spec
from varisk_cli.seeding import rng_from_seed
from varisk_cli.sim.arms import ArmController, ArmObs
from varisk_cli.sim.brace import elbow_cable_loads
from varisk_cli.sim.damage import DamageParams, damage_probability
from varisk_cli.sim.engine import simulate_batch
from varisk_cli.sim.model import UbotIndex
from varisk_cli.sim.params import UbotParams

REPO = Path(__file__).resolve().parents[2]
#: The first pass' cable: 3/64" 7x7 (1200 N), crimped (0.8), 12 mm pulley, cv 0.15: 11.5 ± 1.7 N·m.
FIRST_PASS = DamageParams(cable_breaking_force=1200.0, termination_efficiency=0.8, pulley_radius=0.012,
                          strength_cv=0.15)


class CableMeter:
    """Wraps an arm controller; keeps each episode's peak |cable load| of both elbows (B, 2)."""

    def __init__(self, inner: ArmController, p: UbotParams) -> None:
        self.inner, self.p, self.mode = inner, p, inner.mode
        self.peak: np.ndarray | None = None
        self._prev: np.ndarray | None = None

    def __call__(self, obs: ArmObs) -> np.ndarray:
        return np.asarray(self.inner(obs))

    def observe_steps(self, tick: int, states: np.ndarray, sens: np.ndarray, ix: UbotIndex) -> None:
        load, self._prev = elbow_cable_loads(states, sens, ix, self.p, self._prev)
        peak = load.max(axis=1)
        self.peak = peak if self.peak is None else np.maximum(self.peak, peak)


def measure(config: str, n: int, seed: int, cable_stiffness: float = 0.0) -> dict:
    """Peak elbow cable loads (n, 2) of n random policies of ``config``, one episode each; with
    ``cable_stiffness`` > 0 through the elastic cable of that stiffness (N·m/rad), else a rigid one."""
    cfg = load_config(REPO / config, [])
    task = build_task(task_spec(cfg))
    rng = np.random.default_rng(seed)
    lo, hi = task.policy.lower, task.policy.upper
    thetas = []
    while len(thetas) < n:  # rejection-sample the feasible ones, as the random phase does
        th = lo + (hi - lo) * rng.random(len(lo))
        try:
            task.policy.check(th)
        except InfeasibleTheta:  # the ordering or joint-speed constraints
            continue
        thetas.append(th)
    th = np.array(thetas)
    sim = dataclasses.replace(task.sim_params, elbow_cable_stiffness=cable_stiffness)
    meter = CableMeter(task.arm_controller(th), sim)
    simulate_batch(sim, meter, task.params.momentum, [rng_from_seed(seed * 7919 + i) for i in range(n)],
                   task.sim_horizon, record_hz=task.params.record_hz)
    assert meter.peak is not None
    return {"config": config, "momentum": task.params.momentum, "peak": meter.peak}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policies", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cable-stiffness", type=float, default=0.0,
                    help="elastic elbow cable (N·m/rad; the sourced one is varisk_cli.sim.params.ELBOW_CABLE_STIFFNESS); "
                         "0: rigid (default)")
    a = ap.parse_args()
    shipped = DamageParams()
    print(f"strength, shipped: {shipped.strength_mean:.1f} ± {shipped.strength_sd:.1f} N·m; "
          f"first pass: {FIRST_PASS.strength_mean:.1f} ± {FIRST_PASS.strength_sd:.1f} N·m")
    print("| experiment | momentum (Ns) | peak load, median / 90 % / max (N·m) | mean p(damage), first pass | shipped |")
    print("|---|---|---|---|---|")
    for config in ("configs/ubot_variable_risk.yaml", "configs/ubot_impact_high.yaml", "configs/ubot_impact_low.yaml"):
        t0 = time.time()
        r = measure(config, a.policies, a.seed, a.cable_stiffness)
        worst = r["peak"].max(axis=1)
        p_old = damage_probability(r["peak"], FIRST_PASS).mean()
        p_new = damage_probability(r["peak"], dataclasses.replace(shipped)).mean()
        print(f"| {config} | {r['momentum']:g} | {np.median(worst):.1f} / {np.quantile(worst, 0.9):.1f} / "
              f"{worst.max():.1f} | {p_old:.2f} | {p_new:.3f} |  ({time.time() - t0:.0f} s)")


if __name__ == "__main__":
    main()
