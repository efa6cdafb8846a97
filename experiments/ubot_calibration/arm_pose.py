"""Does holding the arms forward give them more authority? (the calibration README's conflict)

For each arm pose (shoulder and elbow pitch of both arms, rad) the robot stands in its rest pose
(`varisk_cli.sim.model.rest_pose`: leaned back until its centre of mass is over the axle, arms sagged
against the PD drivers, LQR designed there), and is struck at a grid of momenta with no momentum
variation (the sway phase at impact is the only randomness). Printed per pose: the rest pitch, the
highest momentum at which fixed arms recover in at least half of the episodes, the same for the best
of the calibration's exponential-power policies (`varisk_cli.sim.calibration.EXPONENTIALS`), and
their ratio (the thesis needs ≥ 9.9 / 6.7 = 1.48).

    python experiments/ubot_calibration/arm_pose.py            # 4 poses, ~6 min on 2 cores
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from varisk_cli.sim.arms import HoldArms
from varisk_cli.sim.calibration import DORSAL_LATERAL, EXPONENTIALS
from varisk_cli.sim.engine import simulate_batch
from varisk_cli.sim.model import rest_pose
from varisk_cli.sim.params import UbotParams
from varisk_cli.sim.policy_controllers import ExponentialArms

POSES = ((0.0, 0.0), (0.5, 0.5), (0.9, 0.8), (1.2, 0.4))


def recovered(p: UbotParams, ctl: object, k: int, momentum: float, n: int, seed: int) -> np.ndarray:
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence([seed, int(momentum * 10)]).spawn(k * n)]
    r = simulate_batch(p, ctl, momentum, rngs, 4.1)  # type: ignore[arg-type]
    return (~r.failed & ~r.diverged).reshape(k, n).mean(axis=1)


def limit(momenta: list[float], rates: list[float]) -> str:
    ok = [m for m, r in zip(momenta, rates, strict=True) if r >= 0.5]
    return f"{max(ok):.1f}" if ok else f"< {momenta[0]:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3, help="sway phases per momentum and policy")
    ap.add_argument("--momenta", default="6.5:11.5:0.5", help="low:high:step (Ns)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    lo, hi, step = (float(x) for x in a.momenta.split(":"))
    momenta = [round(x, 6) for x in np.arange(lo, hi + step / 2, step)]
    th = np.repeat(np.asarray(EXPONENTIALS, dtype=float), a.episodes, axis=0)
    print("| arm pose (shoulder, elbow) | rest pitch | shoulder sag | fixed arms ≥ 50 % up to | best exponential "
          "≥ 50 % up to | ratio |")
    print("|---|---|---|---|---|---|")
    t0 = time.time()
    for sh, el in POSES:
        p = dataclasses.replace(UbotParams(), arm_initial=(sh, 0.0, 0.0, el, sh, 0.0, 0.0, el), momentum_sd=0.0)
        rp = rest_pose(p)
        fixed, best = [], []
        for mom in momenta:
            fixed.append(float(recovered(p, HoldArms(p), 1, mom, a.episodes, a.seed)[0]))
            best.append(float(recovered(p, ExponentialArms(th, p, DORSAL_LATERAL, 0.25), len(EXPONENTIALS), mom,
                                        a.episodes, a.seed).max()))
        f, b = limit(momenta, fixed), limit(momenta, best)
        ratio = f"{float(b) / float(f):.2f}" if "<" not in f + b else "—"
        print(f"| {sh:g}, {el:g} | {rp.pitch:+.3f} rad | {sh - rp.arm_q[0]:.3f} rad | {f} Ns | {b} Ns | {ratio} |",
              flush=True)
    print(f"\n{a.episodes} sway phases per momentum and policy, momenta {a.momenta} Ns, {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
