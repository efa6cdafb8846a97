"""The risk-seeking phase sets on thesis Fig. 4.3's 1-D two minima (issue 28 goal), N = 20 trials.

`experiments/fig43_two_minima/run.py`'s protocol (configs/synthetic_two_minima_vbo.yaml, CB(κ = ±1.5)
on the run's VHGP, a pick classified by its nearest minimum, x = 0.25 low / 0.75 high variance) for
VBO with the phase sets of `VARIANTS`; the thesis' 10 random + 10 EI is the ``thesis`` row.

    python experiments/risk_seeking/fig43.py --seeds 20 --out /tmp/risk_fig43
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
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
R10 = "{criterion: random, trials: 10}"
SG = "algorithm.model={kind: vhgp, restarts: 10, log_sg_prior: [0.0, 0.5]}"
VARIANTS: dict[str, tuple[str, ...]] = {
    "thesis": (),
    "vrts": (f"algorithm.phases=[{R10}, {{criterion: vrts, trials: 10}}]",),
    "vrts+rep": (f"algorithm.phases=[{R10}, {{criterion: vrts, trials: 7}}, {{criterion: replicate, trials: 3}}]",),
    "ei+vrts": (f"algorithm.phases=[{R10}, {{criterion: ei, trials: 4, xi: 1.0, epsilon: 0.25}}, "
                "{criterion: vrts, trials: 6}]",),
    "vrts+rep/sg": (f"algorithm.phases=[{R10}, {{criterion: vrts, trials: 7}}, {{criterion: replicate, trials: 3}}]", SG),
    # the user template's proportions (40 % random, 20 % EI, 30 % vrts, 10 % replicate) at N = 20
    "template/sg": ("algorithm.phases=[{criterion: random, trials: 8}, {criterion: ei, trials: 4, xi: 1.0, epsilon: 0.2}, "
                    "{criterion: vrts, trials: 6, kappa_sd: 1.5}, {criterion: replicate, trials: 2}]", SG),
}
SPREADS = ("total", "supported")


def fig43() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fig43", ROOT / "experiments" / "fig43_two_minima" / "run.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _job(args: tuple[str, int, str]) -> dict[str, Any]:
    variant, seed, out = args
    try:
        row = fig43().run_seed("vbo", seed, Path(out) / variant.replace("+", "_").replace("/", "-"), VARIANTS[variant],
                               SPREADS)
    except Exception as err:  # reported, the study goes on
        return {"variant": variant, "seed": seed, "error": f"{type(err).__name__}: {err}"}
    row["variant"] = variant
    return row


def main(seeds: int, out: Path, workers: int, variants: list[str]) -> None:
    t0 = time.time()
    jobs = [(v, s, str(out)) for v in variants for s in range(seeds)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_job, jobs))
    print("| VBO phases (20 trials) | spread | runs | κ = −1.5 → high (x≈0.75) | κ = +1.5 → low (x≈0.25) "
          "| both right | median pred. sd low / high (true 0.030 / 0.330) |")
    print("|---|---|---|---|---|---|---|")
    for v in variants:
        ok = [r for r in rows if r["variant"] == v and "error" not in r]
        for sp in SPREADS:
            hi = [r["nearest"][sp][0] == "high" for r in ok]
            lo = [r["nearest"][sp][1] == "low" for r in ok]
            both = sum(h and low for h, low in zip(hi, lo, strict=True))
            print(f"| {v} | {sp} | {len(ok)} | {sum(hi)}/{len(ok)} | {sum(lo)}/{len(ok)} | {both}/{len(ok)} | "
                  f"{np.median([r['pred_sd']['low'] for r in ok]):.3f} / {np.median([r['pred_sd']['high'] for r in ok]):.3f} |")
    for r in rows:
        if "error" in r:
            print(f"failed run: {r['variant']} seed {r['seed']}: {r['error']}")
    print(f"{len(rows)} runs, {workers} workers: {time.time() - t0:.0f} s wall")
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--out", type=Path, default=Path("results/risk_fig43"))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    a = ap.parse_args()
    main(a.seeds, a.out, a.workers, [v for v in a.variants.split(",") if v])
