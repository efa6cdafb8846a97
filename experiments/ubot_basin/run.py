"""Basin of attraction of the balancing posture, the counterpart of thesis Fig. 6.2.

(a) LQR responses of the simulated uBot-5 (fixed arms) to impacts of increasing momentum, as phase
plots of torso pitch vs pitch rate from the impact on; at the largest impact the robot leaves the
basin and falls. (b) At that impact, fixed arms against an optimised arm response: the exponential
arm-power policy (sec. 4.4.3) with the lowest peak pitch among a grid of λ, which brings the robot
back to the fixed point.

The episodes are noise-free (no sensor noise, no sway, no momentum variation) so that each curve is
the deterministic response to its impact. Writes ``basin.png`` and prints a markdown table.

    python experiments/ubot_basin/run.py [--out experiments/ubot_basin]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import time
from pathlib import Path

import numpy as np

from varisk_cli.sim import HoldArms, UbotParams, simulate_batch
from varisk_cli.sim.calibration import DORSAL_LATERAL, HIGH_IMPACT, VR_IMPACT
from varisk_cli.sim.policy_controllers import ExponentialArms

#: Fixed-arm impacts: the thesis' low 5.6 and high 6.7 Ns, the model's high impact (its fixed-arm
#: 50 % point, 7.7 Ns), 8.5 Ns (past it) and the default 4.4.3 impact (9.1 Ns), the last one also
#: the arm response's (panel b).
MOMENTA = (4.0, 5.6, 6.7, HIGH_IMPACT, 8.5, VR_IMPACT)
HORIZON = 3.6


def quiet_params() -> UbotParams:
    return dataclasses.replace(UbotParams(), pitch_noise=0.0, gyro_noise=0.0, accel_noise=0.0, sway_amplitude=0.0,
                               momentum_sd=0.0, momentum_spread=0.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    args = ap.parse_args()
    t0 = time.time()
    p = quiet_params()
    rng = [np.random.default_rng(0) for _ in MOMENTA]
    fixed = simulate_batch(p, HoldArms(p), list(MOMENTA), rng, HORIZON)
    grid = np.array([(a, a, c) for a, c in itertools.product((1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0),
                                                           (1.0, 2.0, 4.0, 15.0))])
    big = MOMENTA[-1]
    arms = simulate_batch(p, ExponentialArms(grid, p, DORSAL_LATERAL, 0.25), big,
                          [np.random.default_rng(0) for _ in grid], HORIZON)
    peak = np.where(arms.failed, np.inf, np.nanmax(np.abs(arms.pitch), axis=1))
    best = int(np.argmin(peak))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), sharex=True, sharey=True)
    rows = []

    def curve(ax: object, res: object, i: int, label: str, **kw: object) -> None:
        t = res.t  # type: ignore[attr-defined]
        after = t >= res.impact_time[i] - 0.01  # type: ignore[attr-defined]
        pitch, rate = res.pitch[i][after], res.pitch_rate[i][after]  # type: ignore[attr-defined]
        ok = np.isfinite(pitch) & (np.abs(pitch) < 1.0)
        ax.plot(pitch[ok], rate[ok], label=label, **kw)  # type: ignore[attr-defined]

    colors = plt.cm.viridis(np.linspace(0.0, 0.9, len(MOMENTA)))
    for i, mom in enumerate(MOMENTA):
        out = "falls" if fixed.failed[i] else "recovers"
        curve(axes[0], fixed, i, f"{mom:g} Ns ({out})", color=colors[i])
        rows.append({"arms": "fixed", "momentum": mom, "recovered": not bool(fixed.failed[i]),
                     "peak_pitch": float(np.nanmax(np.abs(fixed.pitch[i])))})
    curve(axes[1], fixed, len(MOMENTA) - 1, f"fixed arms, {big:g} Ns ({'falls' if fixed.failed[-1] else 'recovers'})",
          color="tab:red")
    lam = grid[best]
    curve(axes[1], arms, best, f"arm response λ = ({lam[0]:g}, {lam[1]:g}, {lam[2]:g}), {big:g} Ns "
          f"({'falls' if arms.failed[best] else 'recovers'})", color="tab:blue")
    rows.append({"arms": f"exponential λ={lam.tolist()}", "momentum": big, "recovered": not bool(arms.failed[best]),
                 "peak_pitch": float(np.nanmax(np.abs(arms.pitch[best]))),
                 "grid_recovered": int((~arms.failed).sum()), "grid_size": len(grid)})
    for ax, title in zip(axes, ("(a) LQR responses, fixed arms", f"(b) {big:g} Ns: fixed arms vs an optimised arm response"),
                         strict=True):
        ax.axhline(0, color="0.8", lw=0.8)
        ax.axvline(0, color="0.8", lw=0.8)
        ax.plot([0], [0], "k*", ms=10)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("torso pitch (rad, + forward)")
        ax.legend(fontsize=8, loc="upper left")
    axes[0].set_ylabel("pitch rate (rad/s)")
    axes[0].set_xlim(-0.3, 1.0)
    fig.suptitle("Basin of attraction of the balancing posture (simulated uBot-5; thesis Fig. 6.2 counterpart)",
                 fontsize=11)
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "basin.png", dpi=120)
    print("| arms | impact (Ns) | recovered | peak |pitch| (rad) |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['arms']} | {r['momentum']:g} | {'yes' if r['recovered'] else 'no'} | {r['peak_pitch']:.2f} |")
    print(json.dumps({"rows": rows, "wall_s": round(time.time() - t0, 1)}))


if __name__ == "__main__":
    main()
