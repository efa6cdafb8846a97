"""The risk-seeking phase sets on the noisy pendulum (issue 28 goal): true CB(κ) regret of VBO's picks.

Same protocol as `experiments/pendulum_comparison/run.py` (40 rollouts per seed, θ*(κ) by CB on the
run's VHGP, κ ∈ {−2, 0, 2}, scored by the task's truth against the truth optimum), for VBO with the
phase sets of `VARIANTS` instead of the thesis' 15 random + 25 EI; the other algorithms' rows are
the comparison's stored ones (`experiments/pendulum_comparison/results.json`, same seeds and code).
Also counts the seeds whose κ = −2 pick lies in the two-swing region (regret ≤ 0.005) and the trials
evaluated there.

    python experiments/risk_seeking/pendulum.py --seeds 10 --out /tmp/risk_pendulum [--reference REF]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from types import ModuleType
from typing import Any

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on

from varisk_cli.config import load_config
from varisk_cli.factory import task_spec
from varisk_cli.store.run import RunStore

ROOT = Path(__file__).resolve().parents[2]
R15 = "{criterion: random, trials: 15}"
EI10 = "{criterion: ei, trials: 10, xi: 1.0, epsilon: 0.2}"
SG = "algorithm.model={kind: vhgp, restarts: 10, log_sg_prior: [0.0, 0.5]}"
VARIANTS: dict[str, tuple[str, ...]] = {
    "ei+vrts": (f"algorithm.phases=[{R15}, {EI10}, {{criterion: vrts, trials: 15}}]",),
    "ei+vrts+rep": (f"algorithm.phases=[{R15}, {EI10}, {{criterion: vrts, trials: 11}}, {{criterion: replicate, trials: 4}}]",),
    "ei+vrts+info": (f"algorithm.phases=[{R15}, {EI10}, {{criterion: vrts, trials: 11}}, {{criterion: noise_info, trials: 4}}]",),
    "ei+vrts/sg": (f"algorithm.phases=[{R15}, {EI10}, {{criterion: vrts, trials: 15}}]", SG),
    "ei+vrts+rep/sg": (f"algorithm.phases=[{R15}, {EI10}, {{criterion: vrts, trials: 11}}, {{criterion: replicate, trials: 4}}]",
                       SG),
    "ei+vrts+info/sg": (f"algorithm.phases=[{R15}, {EI10}, {{criterion: vrts, trials: 11}}, {{criterion: noise_info, trials: 4}}]",
                        SG),
    "vrts/sg": (f"algorithm.phases=[{R15}, {{criterion: vrts, trials: 25}}]", SG),
}


def _dir(variant: str) -> str:
    return variant.replace("+", "_").replace("/", "-")
SPREADS = ("total", "supported")


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def comparison() -> ModuleType:
    return _load("pendulum_comparison", ROOT / "experiments" / "pendulum_comparison" / "run.py")


def _job(args: tuple[str, int, str]) -> tuple[str, int, list[dict[str, Any]]]:
    variant, seed, out = args
    rows = comparison().run_seed("vbo", seed, Path(out) / _dir(variant), VARIANTS[variant], SPREADS)
    return variant, seed, rows


def main(seeds: int, out: Path, workers: int, reference_json: Path | None, variants: list[str]) -> None:
    t0 = time.time()
    cmp = comparison()
    spec = task_spec(load_config(ROOT / "configs" / "pendulum_vbo.yaml"))
    if reference_json is not None:
        reference = json.loads(reference_json.read_text())["truth"]
    else:
        reference = cmp.pendulum_study().truth_reference(spec)
    optimum = float(reference["kappa"]["-2"]["cb"])
    sampling = _load("pendulum_sampling", ROOT / "experiments" / "pendulum_comparison" / "sampling.py")
    jobs = [(v, s, str(out)) for v in variants for s in range(seeds)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(_job, jobs))
    rows: list[dict[str, Any]] = []
    in_region: dict[str, list[int]] = {}
    for variant, seed, rs in results:
        for r in rs:
            r["algorithm"] = r["algorithm"].replace("vbo", f"vbo[{variant}]", 1)
        rows += rs
        if "error" not in rs[0]:
            hist = RunStore.open(out / _dir(variant) / "vbo" / f"seed_{seed}").history()
            in_region.setdefault(variant, []).append(int(sampling.in_region(hist.theta, optimum, 0.005).sum()))
    stored = json.loads((ROOT / "experiments" / "pendulum_comparison" / "results.json").read_text())
    rows_all = rows + [r for r in stored["runs"] if r.get("seed", 99) < seeds]
    reg = cmp.regrets(rows_all, reference)
    summ = cmp.summarize(reg)
    ks = ["-2", "0", "2"]
    print(f"Regret of the true CB(κ) at θ*(κ), median [25 %, 75 %], seeds 0-{seeds - 1} "
          f"(truth optimum CB(−2) {optimum:.4f}); rows without [..] are the stored comparison")
    print("\n| algorithm | runs | κ = −2 | κ = 0 | κ = 2 | κ = −2 picks in the two-swing region |")
    print("|---|---|---|---|---|---|")
    near = cmp.near_optimal(reg)
    order = sorted(summ, key=lambda a: summ[a]["-2"]["median"])
    for a in order:
        cells = [f"{summ[a][k]['median']:.4f} [{summ[a][k]['q25']:.4f}, {summ[a][k]['q75']:.4f}]" for k in ks]
        print(f"| {a} | {summ[a]['-2']['n']} | " + " | ".join(cells) + f" | {near[a]}/{summ[a]['-2']['n']} |")
    print("\ntrials evaluated in the two-swing region, per seed: "
          + "; ".join(f"{v}: {c}" for v, c in in_region.items()))
    for r in rows:
        if "error" in r:
            print(f"failed run: {r['algorithm']} seed {r['seed']}: {r['error']}")
    print(f"{len(results)} runs, {workers} workers: {time.time() - t0:.0f} s wall")
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps({"summary": summ, "near": near, "in_region": in_region,
                                                  "runs": rows}, indent=1))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("results/risk_pendulum"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--reference", type=Path, default=None)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    a = ap.parse_args()
    main(a.seeds, a.out, a.workers, a.reference, [v for v in a.variants.split(",") if v])
