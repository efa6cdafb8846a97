"""Which load path could break an elbow cable in a brace but not in the thesis' 4.4.3 arm motions?

The thesis' only hardware failures were elbow cables broken while bracing (6.3); its full-power
4.4.3 motions (85 trials) broke none. So a model of the damage needs braces, and stiff braces most,
to load the cable beyond what those motions do. This script measures, for several transmission and
contact models, the peak elbow cable load of braces at three stiffnesses (``--episodes`` seeded
14 ± 2 Ns impacts each, the task's own draw) and of ``--policies`` random 4.4.3 policies at the config's impact (9.1 Ns),
and the mean damage probability under the shipped cable (`varisk_cli.sim.damage`):

- the cable rigid (the drive's torque minus its rotor inertia's share, `damage.cable_load`) or
  elastic (`UbotParams.elbow_cable_stiffness`: the sourced 2·E·A·r²/L = 324 N·m/rad, and the top of
  its range, 700), its load the spring-damper force of the stretch;
- the hands' floor contact as soft as MuJoCo's default (20 ms time constant) or hard (5 ms, 2 ms:
  a sphere on a lab floor), which sharpens the landing that back-drives the elbows.

    python experiments/ubot_bracing/load_paths.py --episodes 12 --policies 40     # ~1-2 min
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import cable_loads  # noqa: E402
import run as brace_study  # noqa: E402

from varisk_cli.sim.damage import DamageParams, damage_probability  # noqa: E402
from varisk_cli.sim.params import ELBOW_CABLE_STIFFNESS  # noqa: E402

#: (label, cable stiffness (0 = rigid), hand contact time constant (s))
VARIANTS = (
    ("rigid cable, soft hands (20 ms)", 0.0, 0.02),
    ("elastic cable 324 N·m/rad, soft hands", ELBOW_CABLE_STIFFNESS, 0.02),
    ("elastic 324, hard hands (5 ms)", ELBOW_CABLE_STIFFNESS, 0.005),
    ("elastic 324, hard hands (2 ms)", ELBOW_CABLE_STIFFNESS, 0.002),
    ("elastic 700 (top of range), hard hands (2 ms)", 700.0, 0.002),
)
STIFFNESSES = np.array([0.0, 0.5, 1.0])


def brace_loads(stiffness: float, hands: float, episodes: int) -> list[tuple[float, float, float]]:
    """Per θ of `STIFFNESSES`: (mean, max) of the braces' peak cable load (N·m) and mean p(damage)."""
    rows = brace_study.ground_truth(episodes, seed=7, grid=STIFFNESSES, overrides=(
        f"task.params.sim.elbow_cable_stiffness={stiffness}", f"task.params.sim.hand_contact_timeconst={hands}"))
    return [(r["peak_cable"], r["peak_cable_max"], r["damage_probability"]) for r in rows]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--policies", type=int, default=40)
    a = ap.parse_args()
    cable = DamageParams()
    print(f"cable strength {cable.strength_mean:.1f} ± {cable.strength_sd:.1f} N·m; braces: peak load mean / max "
          f"(N·m), p(damage); 4.4.3: peak load median / 90 % / max, p(damage)\n")
    head = " | ".join(f"brace θ = {t:g}" for t in STIFFNESSES)
    print(f"| model | {head} | 4.4.3 motions at 9.1 Ns |\n|---|{'---|' * len(STIFFNESSES)}---|")
    for label, k, hands in VARIANTS:
        t0 = time.time()
        braces = brace_loads(k, hands, a.episodes)
        r = cable_loads.measure("configs/ubot_variable_risk.yaml", a.policies, 0, cable_stiffness=k)
        worst = r["peak"].max(axis=1)
        p443 = float(damage_probability(r["peak"], dataclasses.replace(cable)).mean())
        cells = " | ".join(f"{m:.1f} / {x:.1f}, {p:.3f}" for m, x, p in braces)
        print(f"| {label} | {cells} | {np.median(worst):.1f} / {np.quantile(worst, 0.9):.1f} / {worst.max():.1f}, "
              f"{p443:.3f} |  ({time.time() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
