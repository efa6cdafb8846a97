"""Identify the LQR's wheel-weight scale against the impact facts *and* the heavy lift's (README).

The impact facts of `varisk_cli.sim.calibration.TARGETS` barely depend on ``lqr_wheel_scale`` (the
scale of the LQR's wheel position/velocity weights, Q = (200, 5, 20 s, 10 s)); the heavy lift
(thesis 5.3) does: the fixed LQR must keep the robot up while it holds the 1 kg bottle in the lift's
poses (the thesis' LQR "has proved to be very robust throughout five years of frequent usage", 3.3.1,
and its lifts fell 3 of 30 times, 5.3.1; `varisk_cli.sim.lift_hold`). For each scale this prints
every fact the calibration measures, with its own sample sizes and seeds (`measure`), the lift
fact among them (the fraction of the 11 slow-held poses the loaded robot stands in). The other
identified values stay at their defaults.

    python experiments/ubot_calibration/lqr_scale.py --scales 0.104,0.25,0.5,0.75,1.0   # ~8 min
"""

from __future__ import annotations

import argparse
import json
import time

from varisk_cli.sim.calibration import TARGETS, apply, measure
from varisk_cli.sim.params import UbotParams


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scales", default="0.104,0.25,0.5,0.75,1.0")
    ap.add_argument("--n-fixed", type=int, default=16)
    ap.add_argument("--n-policy", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0, help="the calibration run's seed")
    args = ap.parse_args()
    base = UbotParams()
    facts = list(TARGETS)
    print("| lqr_wheel_scale | " + " | ".join(facts) + " | loss |")
    print("|---|" + "---|" * (len(facts) + 1))
    for s in (float(x) for x in args.scales.split(",")):
        t0 = time.time()
        m = measure(apply(base, {"lqr_wheel_scale": s}), n_fixed=args.n_fixed, n_policy=args.n_policy, seed=args.seed)
        print(f"| {s:g} | " + " | ".join(f"{m[k]:.2f}" for k in facts) + f" | {m['loss']:.2f} |", flush=True)
        print(json.dumps({"scale": s, "facts": m, "wall_s": round(time.time() - t0, 1)}), flush=True)


if __name__ == "__main__":
    main()
