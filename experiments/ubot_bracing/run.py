"""Thesis 6.3 in simulation: risk-averse RSSGD on the uBot-5's bracing stiffness (Figs. 6.3-6.4).

1. ``ground_truth``: every stiffness of a grid rolled out ``--episodes`` times at 14 ± 2 Ns: the
   sample mean and sd of eq. 6.1's cost, the damage rate, the mean damage probability (the formula
   of `varisk_cli.sim.damage`), the hand-floor contact time and how the fall ends (4-point rest,
   torso on the floor, rolled over the arms); the lowest-mean stiffness and the minimiser of the
   sample mean + 2·sd.
2. ``learn``: `configs/ubot_brace.yaml` per seed (RSSGD κ = 2, 45 episodes from θ0 = 0.1, then 52
   random, the VHGP on all 97 and its CB picks for κ = 0, 2): the final RSSGD policy and the picks.

    python experiments/ubot_bracing/run.py --seeds 0,1,2 --episodes 30 --out /tmp/brace-study
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from varisk_cli.api import open_run
from varisk_cli.config import load_config
from varisk_cli.factory import build_task, task_spec
from varisk_cli.runner import execute
from varisk_cli.seeding import rng_from_seed
from varisk_cli.store.run import RunStore
from varisk_cli.tasks.base import total_cost

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
CONFIG = REPO / "configs" / "ubot_brace.yaml"
GRID = np.round(np.linspace(0.0, 1.0, 11), 3)


def ending(r: object) -> str:
    """How a brace ended: "rest" (4-point posture), "floor" (torso on the floor) or "over" (rolled over)."""
    pitch = float(np.asarray(r.series["pitch"])[-1])  # type: ignore[attr-defined]
    return "rest" if pitch < 1.3 else ("floor" if pitch < 1.8 else "over")


def ground_truth(episodes: int, seed: int, grid: np.ndarray = GRID, overrides: tuple[str, ...] = ()) -> list[dict]:
    """Per stiffness of ``grid``: cost statistics over ``episodes`` seeded rollouts (module docstring)."""
    cfg = load_config(CONFIG, list(overrides))
    task = build_task(task_spec(cfg))
    weights = cfg.cost.weights or {}
    batch = np.repeat(grid, episodes)[:, None]
    rs = task.rollout_batch(batch, [rng_from_seed(seed * 1_000_003 + i) for i in range(len(batch))])
    rows = []
    for k, th in enumerate(grid):
        part = rs[k * episodes:(k + 1) * episodes]
        c = np.array([total_cost(r.terms, weights) for r in part])
        ends = [ending(r) for r in part]
        rows.append({
            "stiffness": float(th), "mean": float(c.mean()), "sd": float(c.std(ddof=1)),
            "damage_rate": float(np.mean([r.terms["damage"] for r in part])),
            "damage_probability": float(np.mean([r.info["damage_probability"] for r in part])),
            "peak_cable": float(np.mean([max(r.info["peak_cable_l"], r.info["peak_cable_r"]) for r in part])),
            "peak_cable_max": float(np.max([max(r.info["peak_cable_l"], r.info["peak_cable_r"]) for r in part])),
            "accel": float(np.mean([r.terms["accel"] for r in part])),
            "accel_sd": float(np.std([r.terms["accel"] for r in part], ddof=1)),
            "energy": float(np.mean([r.terms["energy"] for r in part])),
            "contact": float(np.nanmean([r.info["hand_contact"] for r in part])),
            "rest": ends.count("rest"), "floor": ends.count("floor"), "over": ends.count("over"),
        })
    return rows


def learn(seed: int, out: Path, overrides: tuple[str, ...] = ()) -> dict:
    """One seed of the config: the final RSSGD policy, the κ = 0 / 2 picks of the end-of-run VHGP."""
    cfg = load_config(CONFIG, [f"seed={seed}", f"name=ubot-brace-seed{seed}", f"output.dir={out}", *overrides])
    t0 = time.time()
    res = execute(cfg, out / cfg.name, resume=(out / cfg.name).exists())
    store = RunStore.open(res.run_dir)
    rows = open_run(store.dir).trials()
    picks = {}
    for sid in store.selection_ids():
        sel = store.selection(sid)
        th = np.atleast_2d(sel["theta"])
        for k, kap in enumerate(np.atleast_1d(sel.get("kappa", []))):
            picks[f"{sel.get('label', sid)} κ={float(kap):g}"] = float(th[k, 0])
    phase = np.asarray(rows["phase"])
    return {"seed": seed, "seconds": time.time() - t0, "picks": picks,
            "learning_damage": int(np.sum(np.asarray(rows["term_damage"])[phase == 0])),
            "learning_theta_last": float(np.asarray(rows["theta_stiffness"])[phase == 0][-1]),
            "learning_theta": [round(float(v), 3) for v in np.asarray(rows["theta_stiffness"])[phase == 0]],
            "random_damage": int(np.sum(np.asarray(rows["term_damage"])[phase == 1]))}


def table(rows: list[dict]) -> str:
    head = ("| θ | mean J | sd J | mean + 2 sd | damage rate | p(damage) | peak cable, mean / max (N·m) | ∫α̈² | ∫IV (J) | "
            "contact (s) | rest / floor / over |\n|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        lines.append(f"| {r['stiffness']:.1f} | {r['mean']:.0f} | {r['sd']:.0f} | {r['mean'] + 2 * r['sd']:.0f} | "
                     f"{r['damage_rate']:.2f} | {r['damage_probability']:.3f} | {r['peak_cable']:.1f} / {r['peak_cable_max']:.1f} | "
                     f"{r['accel']:.0f} ± {r['accel_sd']:.0f} | {r['energy']:.1f} | {r['contact']:.3f} | "
                     f"{r['rest']} / {r['floor']} / {r['over']} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--out", type=Path, default=Path("/tmp/ubot-bracing-study"))
    ap.add_argument("--skip-truth", action="store_true")
    ap.add_argument("--skip-learn", action="store_true")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    result: dict = {}
    if not a.skip_truth:
        t0 = time.time()
        rows = ground_truth(a.episodes, seed=7)
        result["truth"] = rows
        result["truth_seconds"] = time.time() - t0
        print(table(rows))
        best = min(rows, key=lambda r: r["mean"])
        averse = min(rows, key=lambda r: r["mean"] + 2 * r["sd"])
        print(f"lowest mean: θ = {best['stiffness']}; lowest mean + 2 sd: θ = {averse['stiffness']} "
              f"({result['truth_seconds']:.0f} s)")
        (a.out / "truth.json").write_text(json.dumps(rows, indent=1))
    if not a.skip_learn:
        result["learn"] = [learn(int(s), a.out) for s in a.seeds.split(",")]
        for r in result["learn"]:
            print(json.dumps(r))
    (a.out / "results.json").write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
