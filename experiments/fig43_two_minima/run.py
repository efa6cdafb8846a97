"""Thesis Fig. 4.3: BO (GP) vs VBO (VHGP) on the two-minima problem, CB(κ = ±1.5) selections.

Per seed, both algorithms run N0 = 10 random trials then 10 EI trials (ξ = 1, ε = 0.25) from
`configs/synthetic_two_minima_{bo,vbo}.yaml`; the same seed gives both the same random phase
(checked per seed). A seed where a run raises (a library failure) is reported and replaced by
the next seed. On each run's own final model (GP for BO, VHGP for VBO, fitted on all 20
trials) θ*(κ) = argmin CB(θ, κ) = E_q[Ĵ] + κ·s (eq. 4.41) is selected for κ = -1.5, 1.5 and
classified by its nearest minimum: low variance (x = 0.25) or high variance (x = 0.75). Also
the model's predictive sd √V_q[Ĵ] (eq. 4.10) at both minima against the true noise sd.

    python experiments/fig43_two_minima/run.py --seeds 20 --out /tmp/fig43
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np

from varisk_cli.config import load_config
from varisk_cli.criteria import SPREADS
from varisk_cli.factory import build_task, make_policy, task_spec
from varisk_cli.modelling import predictive, unit_box
from varisk_cli.offline import model_settings, reselect_run
from varisk_cli.runner import execute
from varisk_cli.seeding import selection_rng
from varisk_cli.selection import refit_or_rebuild
from varisk_cli.store.run import RunStore

ROOT = Path(__file__).resolve().parents[2]
ALGORITHMS = ("bo", "vbo")
KAPPAS = (-1.5, 1.5)
MINIMA = {"low": 0.25, "high": 0.75}
N0 = 10


def config_path(algorithm: str) -> Path:
    return ROOT / "configs" / f"synthetic_two_minima_{algorithm}.yaml"


def run_seed(algorithm: str, seed: int, out: Path, overrides: tuple[str, ...] = (),
             spreads: tuple[str, ...] = ("total",)) -> dict[str, Any]:
    """One run of ``algorithm`` with root seed ``seed`` into out/algorithm/seed_k, then CB selections
    under each spread rule of ``spreads`` (`varisk_cli.criteria.SPREADS`) on the same data.

    Returns a JSON-able dict: the random-phase θ (N0,), θ*(κ) and its nearest minimum per κ and
    spread, the model's predictive mean and sd at both minima, the true sd there, and the wall time (s).
    """
    cfg = load_config(config_path(algorithm), [f"seed={seed}", "evaluation.kappas=[]", *overrides])
    run_dir = out / algorithm / f"seed_{seed}"
    t0 = time.time()
    execute(cfg, run_dir, force=run_dir.exists())
    store = RunStore.open(run_dir)
    picks = {}
    for sp in spreads:
        sid = reselect_run(store, kappas=list(KAPPAS), label=f"fig43 {sp}", seed=seed, spread=sp)
        picks[sp] = np.asarray(store.selection(sid)["theta"], dtype=float)[:, 0]
    history = store.history()
    policy = make_policy(cfg.to_dict()["policy"])
    snap = store.latest_snapshot()
    model = refit_or_rebuild(history, policy, model_settings(cfg), None if snap is None else snap[1],
                             rng=selection_rng(seed, 99))
    x_min = np.array([[MINIMA["low"]], [MINIMA["high"]]])
    mean, sd = predictive(model, unit_box(policy).to_unit(x_min))
    _, true_sd = build_task(task_spec(cfg)).truth(x_min)
    return {
        "algorithm": algorithm, "seed": seed, "seconds": time.time() - t0,
        "random_phase": history.theta[history.phase == 0, 0].tolist(),
        "kappa": list(KAPPAS), "theta": {sp: x.tolist() for sp, x in picks.items()},
        "nearest": {sp: [nearest_minimum(v) for v in x] for sp, x in picks.items()},
        "pred_mean": {"low": float(mean[0]), "high": float(mean[1])},
        "pred_sd": {"low": float(sd[0]), "high": float(sd[1])},
        "true_sd": {"low": float(true_sd[0]), "high": float(true_sd[1])},
    }


def nearest_minimum(x: float) -> str:
    """``"low"`` (x = 0.25, low variance) or ``"high"`` (x = 0.75), whichever is nearer to x."""
    return min(MINIMA, key=lambda k: abs(MINIMA[k] - x))


def _job(args: tuple[str, int, str, tuple[str, ...], tuple[str, ...]]) -> dict[str, Any]:
    """`run_seed`, with a run that raises recorded as ``{"error": ...}`` (library failures are data here)."""
    algorithm, seed, out, overrides, spreads = args
    try:
        return run_seed(algorithm, seed, Path(out), overrides, spreads)
    except Exception as err:  # a library failure must not end the study; it is reported
        return {"algorithm": algorithm, "seed": seed, "error": f"{type(err).__name__}: {err}"}


def _map(jobs: list[Any], workers: int) -> list[dict[str, Any]]:
    if workers <= 1:
        return [_job(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_job, jobs))


def run_study(seeds: int, out: Path, *, workers: int = 2, overrides: tuple[str, ...] = (),
              spreads: tuple[str, ...] = ("total",)) -> list[dict[str, Any]]:
    """Both algorithms on seeds 0, 1, ... until ``seeds`` seeds completed for both (at most 2·seeds tried).

    A seed where either run raised is kept in the rows with its ``error`` and replaced by the next
    seed, so the paired comparison is over ``seeds`` seeds with identical random phases. Rows are
    sorted by (algorithm, seed).
    """
    rows: list[dict[str, Any]] = []
    next_seed = 0
    while len(complete_seeds(rows)) < seeds and next_seed < 2 * seeds:
        batch = range(next_seed, min(2 * seeds, next_seed + seeds - len(complete_seeds(rows))))
        rows += _map([(a, s, str(out), overrides, spreads) for a in ALGORITHMS for s in batch], workers)
        next_seed = batch.stop
    return sorted(rows, key=lambda r: (r["algorithm"], r["seed"]))


def complete_seeds(rows: list[dict[str, Any]]) -> list[int]:
    """Seeds whose runs of every algorithm finished without an error."""
    ok = {(r["algorithm"], r["seed"]) for r in rows if "error" not in r}
    return sorted(s for s in {r["seed"] for r in rows} if all((a, s) in ok for a in ALGORITHMS))


def paired_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of the complete seeds only."""
    keep = set(complete_seeds(rows))
    return [r for r in rows if r["seed"] in keep]


def same_initial_samples(rows: list[dict[str, Any]]) -> dict[int, bool]:
    """Per seed: BO's and VBO's random phases are identical."""
    by = {(r["algorithm"], r["seed"]): r["random_phase"] for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    return {s: bool(np.array_equal(by[("bo", s)], by[("vbo", s)])) for s in seeds if ("bo", s) in by and ("vbo", s) in by}


def by_spread(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (run, spread rule): ``algorithm`` becomes "vbo", "vbo/noise", ... and ``theta``
    / ``nearest`` that rule's picks (the thesis' ``total`` keeps the bare algorithm name)."""
    out = []
    for r in rows:
        for sp, near in r["nearest"].items():
            out.append({**r, "algorithm": r["algorithm"] if sp == "total" else f"{r['algorithm']}/{sp}",
                        "theta": r["theta"][sp], "nearest": near})
    return out


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts of low/high picks per algorithm × κ and median predicted sd at both minima
    (rows as `by_spread` gives them)."""
    out: dict[str, Any] = {}
    for alg in sorted({r["algorithm"] for r in rows}):
        rs = [r for r in rows if r["algorithm"] == alg]
        entry: dict[str, Any] = {"runs": len(rs), "kappa": {}}
        for j, k in enumerate(KAPPAS):
            picks = [r["nearest"][j] for r in rs]
            entry["kappa"][f"{k:g}"] = {"low": picks.count("low"), "high": picks.count("high")}
        for m in MINIMA:
            entry[f"median_pred_sd_{m}"] = float(np.median([r["pred_sd"][m] for r in rs]))
            entry[f"true_sd_{m}"] = float(rs[0]["true_sd"][m])
        distinguishing = [r for r in rs if r["pred_sd"]["high"] > 2 * r["pred_sd"]["low"]]
        entry["high_over_low_sd_gt_2"] = len(distinguishing)
        entry["thesis_pattern"] = sum(_thesis_pattern(r) for r in rs)
        entry["thesis_pattern_when_distinguishing"] = sum(_thesis_pattern(r) for r in distinguishing)
        entry["same_pick_both_kappas"] = sum(len(set(r["nearest"])) == 1 for r in rs)
        out[alg] = entry
    return out


def _thesis_pattern(row: dict[str, Any]) -> bool:
    """κ = -1.5 picked the high-variance and κ = +1.5 the low-variance minimum (Fig. 4.3d)."""
    return dict(zip(row["kappa"], row["nearest"], strict=True)) == {-1.5: "high", 1.5: "low"}


def format_table(summary: dict[str, Any]) -> str:
    """Markdown: algorithm × κ → #low, #high, median predicted sd at each minimum (truth in the header)."""
    any_alg = next(iter(summary.values()))
    head = (f"| algorithm | κ | #low (x≈0.25) | #high (x≈0.75) | median pred. sd at 0.25 (true {any_alg['true_sd_low']:.3f}) "
            f"| median pred. sd at 0.75 (true {any_alg['true_sd_high']:.3f}) | runs with sd(0.75) > 2·sd(0.25) |")
    lines = [head, "|---|---|---|---|---|---|---|"]
    for alg, e in summary.items():
        for k, c in e["kappa"].items():
            lines.append(f"| {alg} | {k} | {c['low']} | {c['high']} | {e['median_pred_sd_low']:.3f} "
                         f"| {e['median_pred_sd_high']:.3f} | {e['high_over_low_sd_gt_2']}/{e['runs']} |")
    lines += ["", "| algorithm | seeds with κ=-1.5 → high and κ=+1.5 → low | of those with sd(0.75) > 2·sd(0.25) "
              "| seeds with the same pick for both κ |", "|---|---|---|---|"]
    for alg, e in summary.items():
        lines.append(f"| {alg} | {e['thesis_pattern']}/{e['runs']} | {e['thesis_pattern_when_distinguishing']}/"
                     f"{e['high_over_low_sd_gt_2']} | {e['same_pick_both_kappas']}/{e['runs']} |")
    return "\n".join(lines)


def main(seeds: int, out: Path, workers: int, spreads: tuple[str, ...] = ("total",)) -> None:
    t0 = time.time()
    rows = run_study(seeds, out, workers=workers, spreads=spreads)
    used = paired_rows(rows)
    failed = [r for r in rows if "error" in r]
    same = same_initial_samples(used)
    summary = summarize(by_spread(used))
    wall = time.time() - t0
    print(format_table(summary))
    print(f"\nseeds used: {complete_seeds(rows)}")
    for r in failed:
        print(f"failed run, seed replaced: {r['algorithm']} seed {r['seed']}: {r['error']}")
    print(f"same random phase for BO and VBO: {sum(same.values())}/{len(same)} seeds")
    print(f"{len(rows)} runs, {len(complete_seeds(rows))} paired seeds, {workers} workers: {wall:.0f} s wall")
    print(f"CB spread rules: {', '.join(spreads)} (total = the thesis, eq. 4.10)")
    result = {"seeds": seeds, "workers": workers, "spreads": list(spreads), "wall_s": wall, "seeds_used": complete_seeds(rows),
              "failed_runs": failed, "same_initial_samples": same, "summary": summary, "runs": rows}
    (out / "results.json").write_text(json.dumps(result, indent=1))
    print(f"raw numbers: {out / 'results.json'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--out", type=Path, default=Path("results/fig43_two_minima"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--spreads", default="total,noise,supported",
                    help="comma-separated spread rules CB's s prices, each selected on the same runs: total "
                         "(thesis V_q), noise (outcomes only), supported (outcomes, g* at its one-sided bound)")
    a = ap.parse_args()
    spreads = tuple(x.strip() for x in a.spreads.split(",") if x.strip())
    unknown = [x for x in spreads if x not in SPREADS]
    if unknown or not spreads:
        ap.error(f"--spreads: unknown rule(s) {unknown}; choose from {', '.join(SPREADS)}")
    a.out.mkdir(parents=True, exist_ok=True)
    main(a.seeds, a.out, a.workers, spreads)
