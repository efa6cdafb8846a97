"""How far do the arms move the impact the robot survives? Fixed-arm and exponential-policy recovery
counts over a momentum grid, on the calibrated model or a variant of it.

The thesis needs the arms to move the 50 %-survival momentum from ≈ 6.7 Ns (fixed arms, 3.4.2)
past 9.9 Ns (4.4.3): a factor ≥ 1.5. This script measures the factor of a variant, for the
calibration README's table of what does and does not change it. Each cell: episodes recovered of
``--episodes`` seeded impacts (the task's own sway and 0.1 Ns momentum variation), 4.1 s each.

    python experiments/ubot_calibration/authority.py                                  # the defaults, ~30 s
    python experiments/ubot_calibration/authority.py --set head_mass=1.6 --set base_mass=2.5 --set torso_mass=7.68
    python experiments/ubot_calibration/authority.py task.params.power_direction=[-1,1,1,1,-1,1,1,1]
    python experiments/ubot_calibration/authority.py --window 9.9 --episodes 6   # where the arms recover, ~40 s

``--set NAME=VALUE`` replaces a `UbotParams` field (keep the total at 19 kg through torso_mass) as
the override ``task.params.sim.NAME=VALUE``, so the engine and the policies' controller (its hold
before the response, its retraction and nominal pose) see the same variant; other arguments are
config overrides of `configs/ubot_variable_risk.yaml`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from varisk_cli.config import load_config
from varisk_cli.factory import build_task, task_spec
from varisk_cli.seeding import rng_from_seed
from varisk_cli.sim.arms import HoldArms
from varisk_cli.sim.calibration import WINDOW_DORSAL, WINDOW_LATERAL, forward_falls
from varisk_cli.sim.engine import simulate_batch
from varisk_cli.sim.params import UbotParams

REPO = Path(__file__).resolve().parents[2]
FIXED_MOMENTA = (6.0, 6.7, 7.5, 8.0, 8.5)
ARM_MOMENTA = (8.5, 9.9, 10.5, 11.0)
POLICIES = ((2.0, 2.0, 2.0), (2.0, 2.0, 15.0), (1.0, 1.0, 15.0), (3.0, 3.0, 3.0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("overrides", nargs="*", help="config overrides, e.g. task.params.power_direction=[...]")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a UbotParams field")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--window", type=float, default=None, metavar="NS",
                    help="instead: the recovering window of the policy space at this momentum (a λ grid)")
    a = ap.parse_args()
    changes = {}
    for item in a.set:
        name, raw = item.split("=", 1)
        changes[name] = yaml.safe_load(raw)
    # through the task's own `sim` overrides, so that the policies' controller (its hold, retraction
    # and nominal pose) and the engine see the same variant
    sim = [f"task.params.sim.{name}={yaml.safe_dump(value, default_flow_style=True).strip()}"
           for name, value in changes.items()]
    task = build_task(task_spec(load_config(REPO / "configs" / "ubot_variable_risk.yaml", [*a.overrides, *sim])))
    p = task.sim_params
    n = a.episodes
    t0 = time.time()

    def row(theta: tuple[float, ...] | None, momenta: tuple[float, ...]) -> str:
        cells = []
        for mom in momenta:
            ctl = HoldArms(p) if theta is None else task.controller(np.array([theta] * n))
            r = simulate_batch(p, ctl, mom, [rng_from_seed(1000 + i) for i in range(n)], 4.1, record_hz=100)
            cells.append(f"{int((~r.failed).sum())}/{n}")
        return " | ".join(cells)

    print(f"variant: {changes or 'defaults'} {a.overrides or ''}")
    if a.window is not None:
        print(window(task, p, a.window, n))
        print(f"({time.time() - t0:.0f} s)")
        return
    print("| policy | " + " | ".join(f"{m:g} Ns" for m in FIXED_MOMENTA) + " |")
    print("|---|" + "---|" * len(FIXED_MOMENTA))
    print(f"| fixed arms | {row(None, FIXED_MOMENTA)} |")
    print("| policy | " + " | ".join(f"{m:g} Ns" for m in ARM_MOMENTA) + " |")
    print("|---|" + "---|" * len(ARM_MOMENTA))
    for th in POLICIES:
        print(f"| λ = {list(th)} | {row(th, ARM_MOMENTA)} |")
    print(f"({time.time() - t0:.0f} s)")


def window(task: Any, p: UbotParams, momentum: float, n: int) -> str:
    """Recovered / forward falls of ``n`` seeded impacts per λ = [a, a, b] on a grid (both arms' dorsal
    power a, the lateral b): where in the policy space the arms recover at ``momentum``."""
    thetas = [(d, d, lat) for d in WINDOW_DORSAL for lat in WINDOW_LATERAL]
    batch = np.repeat(np.array(thetas), n, axis=0)
    r = simulate_batch(p, task.controller(batch), momentum, [rng_from_seed(1000 + i % n) for i in range(len(batch))],
                       4.1, record_hz=100)
    ok = (~r.failed & ~r.diverged).reshape(len(thetas), n)
    forward = forward_falls(r).reshape(len(thetas), n)
    lines = [f"recovered of {n} at {momentum:g} Ns (forward falls in brackets), λ = [a, a, b]:", "",
             "| a (dorsal, both arms) | " + " | ".join(f"b = {b:g}" for b in WINDOW_LATERAL) + " |",
             "|---|" + "---|" * len(WINDOW_LATERAL)]
    for i, d in enumerate(WINDOW_DORSAL):
        cells = [f"{int(ok[k].sum())} ({int(forward[k].sum())})"
                 for k in range(i * len(WINDOW_LATERAL), (i + 1) * len(WINDOW_LATERAL))]
        lines.append(f"| {d:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
