"""Identify the LQR's wheel-weight scale against the impact facts *and* the heavy lift's (README).

The impact facts of `varisk_cli.sim.calibration.TARGETS` barely depend on ``lqr_wheel_scale`` (the
scale of the LQR's wheel position/velocity weights, Q = (200, 5, 20 s, 10 s)); the heavy lift
(thesis 5.3) does: the fixed LQR must keep the robot up while it holds the 1 kg bottle in the lift's
poses (the thesis' LQR "has proved to be very robust throughout five years of frequent usage", 3.3.1,
and its lifts fell 3 of 30 times, 5.3.1). For each scale this prints the calibration's measured facts
(its own sample sizes and seeds, `measure`) and how many of the lift's slow-held poses
(`experiments/ubot_heavy_lifting/run.py: hold_poses`, 11 poses, noise-free) the robot stands in.
The other identified values stay at their defaults.

    python experiments/ubot_calibration/lqr_scale.py --scales 0.104,0.25,0.5,0.75,1.0   # ~6 min
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import time
from pathlib import Path

from varisk_cli.config import load_config
from varisk_cli.factory import build_task, task_spec
from varisk_cli.sim.calibration import TARGETS, apply, measure
from varisk_cli.sim.params import UbotParams

LIFT = Path(__file__).resolve().parents[1] / "ubot_heavy_lifting" / "run.py"


def lift_study():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("ubot_heavy_lifting_run", LIFT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scales", default="0.104,0.25,0.5,0.75,1.0")
    ap.add_argument("--n-fixed", type=int, default=16)
    ap.add_argument("--n-policy", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0, help="the calibration run's seed")
    args = ap.parse_args()
    lift = lift_study()
    base = UbotParams()
    facts = list(TARGETS)
    print("| lqr_wheel_scale | lift poses held (of 11) | " + " | ".join(facts) + " | loss |")
    print("|---|---|" + "---|" * (len(facts) + 1))
    for s in (float(x) for x in args.scales.split(",")):
        t0 = time.time()
        p = apply(base, {"lqr_wheel_scale": s})
        m = measure(p, n_fixed=args.n_fixed, n_policy=args.n_policy, seed=args.seed)
        task = build_task(task_spec(load_config(lift.CONFIG)))
        task.sim_params = apply(task.sim_params, {"lqr_wheel_scale": s})
        holds = lift.hold_poses(task)
        held = sum(not r["fell"] for r in holds)
        print(f"| {s:g} | {held} | " + " | ".join(f"{m[k]:.2f}" for k in facts) + f" | {m['loss']:.2f} |", flush=True)
        print(json.dumps({"scale": s, "held": held, "facts": m, "holds": holds, "wall_s": round(time.time() - t0, 1)}),
              flush=True)


if __name__ == "__main__":
    main()
