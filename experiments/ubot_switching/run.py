"""Thesis 6.4 in simulation: brace-or-recover switching and its κ sweep (Fig. 6.7).

1. ``ground_truth``: every switching threshold of a grid rolled out ``--episodes`` times with impacts
   of the config's 10.5 ± 2.5 Ns: the sample mean and sd of eq. 6.3's cost, the brace rate, the share of recovery
   attempts that failed, and per κ of the sweep the threshold minimising mean + κ·sd.
2. ``learn``: `configs/ubot_switch.yaml` per seed (50 uniform thresholds, the VHGP on all), then
   ``varisk reselect --kappa -0.5:2:11`` (CB selection): θ*(κ) per seed, whether it decreases
   monotonically with κ, and the brace rate of θ*(κ) read off the ground truth.
3. ``figure``: the Fig. 6.7 counterpart (θ*(κ) and the brace rate against κ) as a PNG.

    python experiments/ubot_switching/run.py --seeds 0,1,2 --episodes 30 --out /tmp/switch-study
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from varisk_cli.config import load_config
from varisk_cli.factory import build_task, task_spec
from varisk_cli.offline import reselect_run
from varisk_cli.runner import execute
from varisk_cli.seeding import rng_from_seed
from varisk_cli.store.run import RunStore
from varisk_cli.tasks.base import total_cost

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
CONFIG = REPO / "configs" / "ubot_switch.yaml"
GRID = np.round(np.linspace(1.0, 2.5, 11), 3)
KAPPAS = np.linspace(-0.5, 2.0, 11)
#: Pooled over the ground truth's rollouts: cost, energy and ∫α̈² per outcome (filled by `ground_truth`).
OUTCOMES: dict[str, dict] = {}


def ground_truth(episodes: int, seed: int, grid: np.ndarray = GRID, overrides: tuple[str, ...] = ()) -> list[dict]:
    """Per threshold of ``grid``: cost statistics and outcomes over ``episodes`` seeded rollouts."""
    cfg = load_config(CONFIG, list(overrides))
    task = build_task(task_spec(cfg))
    weights = cfg.cost.weights or {}
    batch = np.repeat(grid, episodes)[:, None]
    rs = task.rollout_batch(batch, [rng_from_seed(seed * 1_000_003 + i) for i in range(len(batch))])
    rows = []
    costs = np.array([total_cost(r.terms, weights) for r in rs])
    kinds = {"braced": [r.info["braced"] == 1.0 for r in rs], "recovered": [r.info["recovered"] == 1.0 for r in rs],
             "failed, late brace": [r.info["fell"] == 1.0 and r.info["braced"] == 0.0 for r in rs]}
    outcome = {}
    for name, mask in kinds.items():
        m = np.asarray(mask)
        energy = np.array([r.terms["energy"] for r in rs])[m]
        accel = np.array([r.terms["accel"] for r in rs])[m]
        outcome[name] = {"n": int(m.sum()), "cost": float(costs[m].mean()) if m.any() else float("nan"),
                         "sd": float(costs[m].std()) if m.any() else float("nan"),
                         "energy": float(energy.mean()) if m.any() else float("nan"),
                         "accel": float(accel.mean()) if m.any() else float("nan")}
    OUTCOMES.clear()
    OUTCOMES.update(outcome)
    for k, th in enumerate(grid):
        part = rs[k * episodes:(k + 1) * episodes]
        c = np.array([total_cost(r.terms, weights) for r in part])
        tried = [r for r in part if r.info["braced"] == 0.0]
        rows.append({
            "threshold": float(th), "mean": float(c.mean()), "sd": float(c.std(ddof=1)),
            "brace_rate": float(np.mean([r.info["braced"] for r in part])),
            "recovery_failed": float(np.mean([r.info["fell"] for r in tried])) if tried else float("nan"),
            "late_brace": float(np.mean([r.info["late_brace"] for r in part])),
            "undetected": float(np.mean([not np.isfinite(r.info["magnitude"]) for r in part])),
        })
    return rows


def truth_picks(rows: list[dict], kappas: np.ndarray = KAPPAS) -> list[float]:
    """Per κ, the grid threshold minimising the sample mean + κ·sd."""
    return [min(rows, key=lambda r: r["mean"] + k * r["sd"])["threshold"] for k in kappas]


def learn(seed: int, out: Path, overrides: tuple[str, ...] = ()) -> dict:
    """One seed of the config, then the CB κ sweep on its stored VHGP."""
    cfg = load_config(CONFIG, [f"seed={seed}", f"name=ubot-switch-seed{seed}", f"output.dir={out}", *overrides])
    t0 = time.time()
    res = execute(cfg, out / cfg.name, resume=(out / cfg.name).exists())
    store = RunStore.open(res.run_dir)
    sid = reselect_run(store, kappas=[float(k) for k in KAPPAS])
    sel = store.selection(sid)
    theta = [float(t) for t in np.atleast_2d(sel["theta"])[:, 0]]
    rows = store.trials()
    return {"seed": seed, "seconds": time.time() - t0, "kappa": [float(k) for k in KAPPAS], "theta": theta,
            "pred_mean": [float(v) for v in np.atleast_1d(sel["pred_mean"])],
            "pred_sd": [float(v) for v in np.atleast_1d(sel["pred_sd"])],
            "monotone": bool(np.all(np.diff(theta) <= 1e-6)), "trial_cost_mean": float(np.mean(rows["cost"]))}


def brace_rate_at(theta: float, rows: list[dict]) -> float:
    """The ground truth's brace rate at a threshold (linear interpolation over the grid)."""
    return float(np.interp(theta, [r["threshold"] for r in rows], [r["brace_rate"] for r in rows]))


def figure(path: Path, learned: list[dict], rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    for r in learned:
        a.plot(r["kappa"], r["theta"], "o-", label=f"seed {r['seed']} (VHGP, CB)")
        b.plot(r["kappa"], [brace_rate_at(t, rows) for t in r["theta"]], "o-", label=f"seed {r['seed']}")
    a.plot(KAPPAS, truth_picks(rows), "k--", label="ground truth (grid)")
    b.plot(KAPPAS, [brace_rate_at(t, rows) for t in truth_picks(rows)], "k--", label="ground truth")
    a.set_xlabel("κ")
    a.set_ylabel("θ*(κ): switching threshold (rad/s)")
    b.set_xlabel("κ")
    b.set_ylabel("brace rate at θ*(κ)")
    a.legend(fontsize=7)
    b.legend(fontsize=7)
    fig.suptitle("uBot-5 brace-or-recover switching: risk-sensitive selection (thesis Fig. 6.7)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--out", type=Path, default=Path("/tmp/ubot-switching-study"))
    ap.add_argument("--figure", type=Path, default=HERE / "fig67.png")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override for every run, e.g. 'task.params.recovery={run: R, selection: 0, kappa: 2}'")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    rows = ground_truth(a.episodes, seed=7, overrides=tuple(a.set))
    print(f"ground truth ({time.time() - t0:.0f} s)")
    print("| θ | mean J | sd J | brace rate | recovery attempts failed | late braces | no impact inferred |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['threshold']:.2f} | {r['mean']:.0f} | {r['sd']:.0f} | {r['brace_rate']:.2f} | "
              f"{r['recovery_failed']:.2f} | {r['late_brace']:.2f} | {r['undetected']:.2f} |")
    for name, o in OUTCOMES.items():
        print(f"{name}: n = {o['n']}, cost {o['cost']:.0f} ± {o['sd']:.0f}, ∫IV {o['energy']:.1f} J, ∫α̈² {o['accel']:.0f}")
    print("ground-truth θ*(κ):", dict(zip([round(k, 2) for k in KAPPAS], truth_picks(rows), strict=True)))
    learned = [learn(int(s), a.out, tuple(a.set)) for s in a.seeds.split(",")]
    for r in learned:
        print(json.dumps({k: (np.round(v, 3).tolist() if isinstance(v, list) else v) for k, v in r.items()}))
    figure(a.figure, learned, rows)
    (a.out / "results.json").write_text(json.dumps({"truth": rows, "outcomes": OUTCOMES, "learn": learned}, indent=1))


if __name__ == "__main__":
    main()
