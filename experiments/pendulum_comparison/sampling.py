"""Can risk-seeking *sampling* find the pendulum's two-swing CB(−2) optimum? (issue 13's goal)

The comparison (`run.py`) shows that VBO's κ = −2 pick lands in the two-swing region (true CB(−2)
within 0.005 of its optimum) only when the run's data contain a trial there. This script measures
two things behind that:

1. **How small the region is**: the fraction of the policy box [0, 1.5]² whose true CB(−2)
   (`NoisyPendulum.truth`, 100 τ_max quantiles) lies within ``--tol`` of the truth optimum, on a
   ``--points`` × ``--points`` grid, and the chance that the thesis' 15 uniform random trials put
   at least one trial in it.
2. **Whether risk-seeking sampling phases help**: VBO on `configs/pendulum_vbo.yaml` with its EI
   phase shortened and followed by (a) randomised CB, κ ~ N(0, 1), as in 4.4.3 and (b) CB with
   κ = −2, both pricing the `supported` spread (a risk-seeking proposal that cannot profit from
   extrapolation; with `total` it chases the box corners, `experiments/pendulum/README.md`); the
   thesis' protocol (15 random + 25 EI) as the reference row; and the same two with the thesis'
   `total` spread. Per variant and seed: how many of
   the 40 trials lie in the region, and whether the κ = −2 selection (`total` and `supported`)
   does.

    python experiments/pendulum_comparison/sampling.py --seeds 10 --out /tmp/pendulum_sampling   # ~10-12 min on 2 cores
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from types import ModuleType
from typing import Any

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np

from varisk_cli.config import load_config
from varisk_cli.factory import build_task, task_spec
from varisk_cli.store.run import RunStore

ROOT = Path(__file__).resolve().parents[2]
RANDOM = "{criterion: random, trials: 15}"
VARIANTS = {
    "thesis: 15 random + 25 EI": f"algorithm.phases=[{RANDOM}, {{criterion: ei, trials: 25, xi: 1.0, epsilon: 0.2}}]",
    "15 random + 10 EI + 15 rCB (supported)": (
        f"algorithm.phases=[{RANDOM}, {{criterion: ei, trials: 10, xi: 1.0, epsilon: 0.2}}, "
        "{criterion: rcb, trials: 15, kappa_sd: 1.0, spread: supported}]"),
    "15 random + 10 EI + 15 rCB (total)": (
        f"algorithm.phases=[{RANDOM}, {{criterion: ei, trials: 10, xi: 1.0, epsilon: 0.2}}, "
        "{criterion: rcb, trials: 15, kappa_sd: 1.0}]"),
    "15 random + 15 EI + 10 CB(-2) (total)": (
        f"algorithm.phases=[{RANDOM}, {{criterion: ei, trials: 15, xi: 1.0, epsilon: 0.2}}, "
        "{criterion: cb, trials: 10, kappa: -2.0}]"),
    "15 random + 15 EI + 10 CB(-2) (supported)": (
        f"algorithm.phases=[{RANDOM}, {{criterion: ei, trials: 15, xi: 1.0, epsilon: 0.2}}, "
        "{criterion: cb, trials: 10, kappa: -2.0, spread: supported}]"),
}


def comparison() -> ModuleType:
    """experiments/pendulum_comparison/run.py as a module (its `run_seed` and the truth reference)."""
    spec = importlib.util.spec_from_file_location("pendulum_comparison", Path(__file__).with_name("run.py"))
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def in_region(theta: np.ndarray, optimum: float, tol: float) -> np.ndarray:
    """(N,) whether each θ's true CB(−2) is within ``tol`` of ``optimum``."""
    task = build_task(task_spec(load_config(ROOT / "configs" / "pendulum_vbo.yaml")))
    mean, sd = task.truth(np.asarray(theta, dtype=float))
    return np.asarray((mean - 2.0 * sd) - optimum <= tol)


def region_area(points: int, optimum: float, tol: float) -> dict[str, Any]:
    """Fraction of the box whose true CB(−2) is within ``tol`` of ``optimum`` (a points² grid)."""
    axis = np.linspace(0.0, 1.5, points)
    nodes = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    inside = in_region(nodes, optimum, tol)
    frac = float(inside.mean())
    return {"points": points, "tol": tol, "fraction": frac,
            "p_hit_15_random": 1.0 - (1.0 - frac) ** 15, "p_hit_40_random": 1.0 - (1.0 - frac) ** 40,
            "bbox_lo": nodes[inside].min(0).tolist(), "bbox_hi": nodes[inside].max(0).tolist()}


def _job(args: tuple[str, int, str]) -> tuple[str, int, list[dict[str, Any]]]:
    variant, seed, out = args
    rows = comparison().run_seed("vbo", seed, Path(out) / f"v{list(VARIANTS).index(variant)}",
                                 (VARIANTS[variant],), ("total", "supported"))
    return variant, seed, rows


def binomial_tail(n: int, k: int, p: float) -> float:
    """P(X ≥ k) for X ~ Binomial(n, p)."""
    return float(sum(math.comb(n, j) * p**j * (1.0 - p) ** (n - j) for j in range(k, n + 1)))


def main(seeds: int, out: Path, workers: int, points: int, tol: float) -> None:
    t0 = time.time()
    cmp = comparison()
    reference = cmp.pendulum_study().truth_reference(task_spec(load_config(ROOT / "configs" / "pendulum_vbo.yaml")))
    optimum = float(reference["kappa"]["-2"]["cb"])
    area = region_area(points, optimum, tol)
    print(f"truth optimum of CB(-2): {optimum:.4f} at {np.round(reference['kappa']['-2']['theta'], 3).tolist()}")
    print(f"two-swing region (true CB(-2) within {tol} of it): {100 * area['fraction']:.1f} % of the box "
          f"({points}x{points} grid; t1 {area['bbox_lo'][0]:.2f}-{area['bbox_hi'][0]:.2f}, "
          f"t2 {area['bbox_lo'][1]:.2f}-{area['bbox_hi'][1]:.2f}); P(>= 1 of 15 uniform trials in it) = "
          f"{area['p_hit_15_random']:.2f}, of 40: {area['p_hit_40_random']:.2f}  [{time.time() - t0:.0f} s]")
    jobs = [(v, s, str(out)) for v in VARIANTS for s in range(seeds)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(_job, jobs))
    table: dict[str, dict[str, Any]] = {}
    for variant, seed, rows in results:
        row = table.setdefault(variant, {"in_region": [], "pick_seeds_total": [], "pick_seeds_supported": [],
                                         "errors": []})
        if "error" in rows[0]:
            row["errors"].append(f"seed {seed}: {rows[0]['error']}")
            continue
        run_dir = out / f"v{list(VARIANTS).index(variant)}" / "vbo" / f"seed_{seed}"
        row["in_region"].append(int(in_region(RunStore.open(run_dir).history().theta, optimum, tol).sum()))
        for r in rows:
            cb = r["true_cb"][r["kappa"].index(-2.0)]
            rule = "supported" if r["algorithm"].endswith("/supported") else "total"
            if cb - optimum <= tol:
                row[f"pick_seeds_{rule}"].append(seed)
    print("\n| VBO phases (40 trials) | trials in the region, per seed | seeds with any "
          "| κ = −2 pick in it: total / supported | those seeds |")
    print("|---|---|---|---|---|")
    for variant, row in table.items():
        runs, hits = len(row["in_region"]), sum(c > 0 for c in row["in_region"])
        total, supported = row["pick_seeds_total"], row["pick_seeds_supported"]
        print(f"| {variant} | {row['in_region']} | {hits}/{runs} | {len(total)}/{runs} / {len(supported)}/{runs} | "
              f"{total} / {supported} |")
        for e in row["errors"]:
            print(f"  failed run: {e}")
    thesis = table[next(iter(VARIANTS))]["in_region"]
    p_thesis = sum(c > 0 for c in thesis) / len(thesis)
    print(f"\nWith the thesis' protocol a seed's data reach the region with p ≈ {p_thesis:.2f}; "
          f"P(>= 8 of 10 seeds) = {binomial_tail(10, 8, p_thesis):.4f}. [{time.time() - t0:.0f} s]")
    out.mkdir(parents=True, exist_ok=True)
    (out / "sampling.json").write_text(json.dumps({"optimum": optimum, "area": area, "variants": table}, indent=1))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("results/pendulum_sampling"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--points", type=int, default=76, help="grid points per axis for the region's area")
    ap.add_argument("--tol", type=float, default=0.005, help="true CB(-2) regret that counts as the region")
    a = ap.parse_args()
    main(a.seeds, a.out, a.workers, a.points, a.tol)
