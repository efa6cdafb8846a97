"""Calibration of the simulated uBot-5 against the thesis' fixed-arm facts (sec. 3.3.2, 4.4.3).

Fixed arms (LQR only), N seeded impacts per momentum; thesis targets: 5.6 Ns ≥ 95 % recover,
6.7 Ns 30-70 %, 9.9 Ns ≤ 5 %, 14 Ns 0 %. Then the phenomenon the learning exploits: arm motions
after the impact change recovery at 6.7 Ns. Also reports the bob-torso contact duration (thesis:
1/25-2/25 s). Prints a markdown table and one JSON line per row.

    python experiments/ubot_calibration/run.py --episodes 50 --seed 0
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import mujoco
import numpy as np

from varisk_cli.sim import HoldArms, UbotParams, simulate_batch
from varisk_cli.sim.arms import ArmObs
from varisk_cli.sim.model import ArmMode, build_model, initial_state, release_angle

TARGETS = {5.6: "≥ 95 %", 6.7: "30-70 %", 9.9: "≤ 5 %", 14.0: "0 %"}
HORIZON = 4.1  # release + ~0.6 s to impact + the thesis' T = 3.5 s


class ShoulderSwing:
    """Both shoulders (and optionally elbows) move to a waypoint at the joint speed limit after the
    response starts, hold for ``hold`` s, and return: a crude member of the ch. 3 spline family."""

    mode: ArmMode = "pd"

    def __init__(self, params: UbotParams, shoulder: float, elbow: float = 0.0, hold: float = 0.2) -> None:
        self.p, self.target, self.hold = params, np.array([shoulder, elbow]), hold

    def __call__(self, obs: ArmObs) -> np.ndarray:
        vmax = self.p.joint_speed_limit
        t_go = np.max(np.abs(self.target)) / vmax
        t = obs.t_response
        up = np.clip(t / t_go, 0.0, 1.0)
        down = np.clip((t - t_go - self.hold) / t_go, 0.0, 1.0)
        frac = up - down
        ref = np.zeros((obs.q.shape[0], 2, 8))
        rate = np.where((t >= 0) & (t < t_go), 1.0, 0.0) - np.where((t >= t_go + self.hold) & (t < 2 * t_go + self.hold),
                                                                     1.0, 0.0)
        for col, value in ((0, self.target[0]), (3, self.target[1])):
            for side in (0, 4):
                ref[:, 0, side + col] = value * frac
                ref[:, 1, side + col] = value / t_go * rate
        return ref


def contact_duration(p: UbotParams, momentum: float) -> float:
    """Duration (s) of the first bob-torso contact, robot unactuated (it barely moves in 0.1 s)."""
    m = build_model(p)
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, initial_state(m, p, release_angle(p, momentum)), mujoco.mjtState.mjSTATE_FULLPHYSICS)
    bob, torso = m.geom("bob").id, m.geom("torso").id
    start = None
    while d.time < 1.5:
        mujoco.mj_step(m, d)
        touching = any({c.geom1, c.geom2} == {bob, torso} for c in d.contact[: d.ncon])
        if touching and start is None:
            start = d.time
        if start is not None and not touching:
            return d.time - start
    return float("nan")


def recovery(p: UbotParams, controller: object, momentum: float, n: int, seed: int) -> dict[str, float]:
    seeds = np.random.SeedSequence([seed, int(momentum * 10)]).spawn(n)
    r = simulate_batch(p, controller, momentum, [np.random.default_rng(s) for s in seeds], HORIZON)  # type: ignore[arg-type]
    ok = ~r.failed & ~r.diverged
    fail_mom = r.momentum[r.failed]
    return {
        "momentum": momentum,
        "recovered": float(ok.mean()),
        "diverged": int(r.diverged.sum()),
        "peak_pitch_median": float(np.nanmedian(np.nanmax(np.abs(r.pitch), axis=1))),
        "min_failing_momentum": float(fail_mom.min()) if fail_mom.size else float("nan"),
        "max_recovered_momentum": float(r.momentum[ok].max()) if ok.any() else float("nan"),
        "energy_J_median": float(np.nanmedian(r.energy)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    p = UbotParams()
    t0 = time.time()
    print("| momentum (Ns) | thesis target | recovered | peak pitch (median, rad) | min failing / max recovered "
          "momentum drawn (Ns) | contact (ms) |")
    print("|---|---|---|---|---|---|")
    rows = []
    for mom, target in TARGETS.items():
        row = recovery(p, HoldArms(p), mom, args.episodes, args.seed)
        row["contact_ms"] = 1000.0 * contact_duration(p, mom)
        rows.append(row)
        print(f"| {mom} | {target} | {row['recovered']:.0%} | {row['peak_pitch_median']:.3f} | "
              f"{row['min_failing_momentum']:.2f} / {row['max_recovered_momentum']:.2f} | {row['contact_ms']:.0f} |")
    print()
    print("| arm response at 6.7 Ns | recovered | median energy (J) |")
    print("|---|---|---|")
    swings = {
        "fixed arms": HoldArms(p),
        "shoulders back 0.3 rad and return": ShoulderSwing(p, -0.3, 0.0, 0.0),
        "shoulders back 0.6 rad and return": ShoulderSwing(p, -0.6, 0.0, 0.0),
        "shoulders back 0.9 rad and return": ShoulderSwing(p, -0.9, 0.0, 0.0),
        "shoulders back 0.6 rad, hold 0.3 s, return": ShoulderSwing(p, -0.6, 0.0, 0.3),
        "shoulders back 0.6, elbows forward 1.0, return": ShoulderSwing(p, -0.6, 1.0, 0.0),
        "shoulders forward 0.6 rad and return": ShoulderSwing(p, 0.6, 0.0, 0.0),
    }
    for name, ctl in swings.items():
        row = recovery(p, ctl, 6.7, args.episodes, args.seed)
        row["arms"] = name  # type: ignore[assignment]
        rows.append(row)
        print(f"| {name} | {row['recovered']:.0%} | {row['energy_J_median']:.0f} |")
    print()
    exact = dataclasses.replace(p, momentum_spread=0.0)
    print("| momentum exactly 6.8 Ns (spread 0): only the sway phase and sensor noise vary | recovered |")
    print("|---|---|")
    for name in ("fixed arms", "shoulders back 0.6 rad and return"):
        ctl = HoldArms(exact) if name == "fixed arms" else ShoulderSwing(exact, -0.6, 0.0, 0.0)
        row = recovery(exact, ctl, 6.8, args.episodes, args.seed)
        row["arms"] = name + ", spread 0"  # type: ignore[assignment]
        rows.append(row)
        print(f"| {name} | {row['recovered']:.0%} |")
    print()
    for row in rows:
        print(json.dumps(row))
    print(json.dumps({"episodes_per_row": args.episodes, "seed": args.seed, "wall_s": round(time.time() - t0, 1)}))


if __name__ == "__main__":
    main()
