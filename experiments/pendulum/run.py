"""Thesis 4.4.2 (Figs. 4.4-4.5): VBO on the noisy pendulum against the ground truth.

1. Ground truth: `configs/pendulum_grid.yaml` (20 × 20 grid, 100 rollouts per node, N = 40,000),
   wall time reported; per node the sample mean and sd of the cost, the success rate (fraction of
   rollouts reaching upright, ``rollout_info["reached"]``) and the mean number of swings.
2. Reference optimum of the true CB(κ) = E[J] + κ·sd[J] per κ: the task's `truth` (expectation
   over 100 equal-probability τ_max quantiles) on a fine grid, refined by Nelder–Mead on `truth`.
3. VBO (`configs/pendulum_vbo.yaml`: N0 = 15, 25 EI trials with ξ = 1, ε = 0.2) per seed; θ*(κ)
   by CB(κ) on the run's final VHGP for κ = -2, 0, 2; at θ* the true mean and sd (`truth`) and the
   success rate and swings of 100 new rollouts (seeds from the evaluation stream, `evaluation_seed`
   with evaluation id 100, so they are independent of the run's own rollouts).

    python experiments/pendulum/run.py --seeds 10 --out /tmp/pendulum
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
from scipy.optimize import minimize

from varisk_cli.config import load_config
from varisk_cli.executors import make_executor, run_chunk
from varisk_cli.factory import TaskSpec, build_task, task_spec
from varisk_cli.offline import reselect_run
from varisk_cli.runner import execute
from varisk_cli.seeding import evaluation_seed
from varisk_cli.store.run import RunStore

ROOT = Path(__file__).resolve().parents[2]
KAPPAS = (-2.0, 0.0, 2.0)
#: Thesis 4.4.2: the policies CB(κ = ±2) picked on its learned model.
THESIS = {"κ=+2 (thesis)": [0.63, 1.14], "κ=-2 (thesis)": [1.03, 1.5]}
#: Evaluation id of the new rollouts at selected θ (the run's own evaluations count from 0).
EVAL_STREAM = 100


def config(name: str, overrides: tuple[str, ...] = ()) -> Any:
    return load_config(ROOT / "configs" / f"{name}.yaml", list(overrides))


def ground_truth_grid(out: Path, *, workers: int = 2, overrides: tuple[str, ...] = ()) -> tuple[Path, float]:
    """Run `configs/pendulum_grid.yaml` into out/grid with ``workers`` processes; (run dir, wall s)."""
    cfg = config("pendulum_grid", overrides)
    run_dir = out / "grid"
    ex = make_executor("process", workers) if workers > 1 else make_executor("serial")
    t0 = time.time()
    try:
        execute(cfg, run_dir, force=run_dir.exists(), executor=ex)
    finally:
        ex.close()
    return run_dir, time.time() - t0


def grid_stats(run_dir: Path) -> dict[str, np.ndarray]:
    """Per distinct grid node θ (P, 2): sample mean, sd (ddof 1), success rate, mean swings, count (P,)."""
    t = RunStore.open(run_dir).trials()
    theta = np.asarray(t["theta"], dtype=float)
    cost = np.asarray(t["cost"], dtype=float)
    info = [json.loads(s) for s in t["rollout_info"]]
    reached = np.array([i["reached"] for i in info], dtype=float)
    swings = np.array([i["swings"] for i in info], dtype=float)
    nodes, inv = np.unique(theta, axis=0, return_inverse=True)
    inv = inv.ravel()
    out: dict[str, np.ndarray] = {"theta": nodes}
    count = np.bincount(inv, minlength=len(nodes)).astype(float)
    out["count"] = count
    out["mean"] = np.bincount(inv, cost, len(nodes)) / count
    dev = cost - out["mean"][inv]
    out["sd"] = np.sqrt(np.bincount(inv, dev**2, len(nodes)) / np.maximum(count - 1, 1))
    out["success"] = np.bincount(inv, reached, len(nodes)) / count
    out["swings"] = np.bincount(inv, swings, len(nodes)) / count
    return out


def grid_optimum(stats: dict[str, np.ndarray], kappa: float) -> dict[str, Any]:
    """The grid node minimising sample mean + κ·sample sd, with its stored statistics."""
    i = int(np.argmin(stats["mean"] + kappa * stats["sd"]))
    return {"theta": stats["theta"][i].tolist(), "mean": float(stats["mean"][i]), "sd": float(stats["sd"][i]),
            "success": float(stats["success"][i]), "swings": float(stats["swings"][i])}


def truth_cb(spec: TaskSpec, thetas: np.ndarray, kappa: float) -> np.ndarray:
    """True CB(θ, κ) = E[J] + κ·sd[J] from the task's `truth`, thetas (M, 2) -> (M,)."""
    mean, sd = build_task(spec).truth(np.atleast_2d(thetas))
    return mean + kappa * sd


def truth_reference(spec: TaskSpec, kappas: tuple[float, ...] = KAPPAS, *, points: int = 41,
                    lower: tuple[float, float] = (0.0, 0.0), upper: tuple[float, float] = (1.5, 1.5),
                    refine: int = 3) -> dict[str, Any]:
    """Optimum of the true CB(κ) per κ: `truth` on a points × points grid, then Nelder–Mead.

    The ``refine`` best grid nodes per κ start a bounded Nelder–Mead on `truth_cb`; the best of
    nodes and refinements is the reference. Returns ``{"kappa": {k: {theta, cb, mean, sd}}, "grid": ...}``.
    """
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    axes = [np.linspace(lo[d], hi[d], points) for d in range(2)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    task = build_task(spec)
    mean, sd = task.truth(nodes)
    out: dict[str, Any] = {"points": points, "kappa": {}}
    for k in kappas:
        cb = mean + k * sd
        best_x, best_f = nodes[int(np.argmin(cb))], float(cb.min())
        for i in np.argsort(cb)[:refine]:
            res = minimize(lambda x, k=k: float(truth_cb(spec, np.clip(x, lo, hi)[None], k)[0]), nodes[i],
                           method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-6, "maxfev": 80,
                                                          "initial_simplex": _simplex(nodes[i], hi - lo, points)})
            x = np.clip(res.x, lo, hi)
            f = float(truth_cb(spec, x[None], k)[0])
            if f < best_f:
                best_x, best_f = x, f
        m, s = task.truth(best_x[None])
        out["kappa"][f"{k:g}"] = {"theta": best_x.tolist(), "cb": best_f, "mean": float(m[0]), "sd": float(s[0]),
                                  "grid_cb_min": float(cb.min())}
    return out


def _simplex(x0: np.ndarray, span: np.ndarray, points: int) -> np.ndarray:
    step = span / (points - 1)
    return x0 + np.vstack([np.zeros(2), np.diag(step)])


def rollout_stats(spec: TaskSpec, thetas: np.ndarray, *, repeats: int, root: int) -> list[dict[str, float]]:
    """``repeats`` new rollouts of each θ (thetas (P, 2)): empirical mean and sd of the cost,
    success rate (``reached``), mean swings and the most common swing count, per θ."""
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    seeds = [evaluation_seed(root, EVAL_STREAM, p, j) for p in range(len(thetas)) for j in range(repeats)]
    rollouts = run_chunk(spec, np.repeat(thetas, repeats, axis=0), seeds)
    task = build_task(spec)
    w = task.default_weights
    out = []
    for p in range(len(thetas)):
        rs = rollouts[p * repeats:(p + 1) * repeats]
        cost = np.array([sum(w[k] * r.terms[k] for k in w) for r in rs])
        swings = np.array([r.info["swings"] for r in rs])
        vals, counts = np.unique(swings, return_counts=True)
        out.append({"mean": float(cost.mean()), "sd": float(cost.std(ddof=1)),
                    "success": float(np.mean([r.info["reached"] for r in rs])),
                    "swings": float(swings.mean()), "swings_mode": float(vals[np.argmax(counts)])})
    return out


def run_vbo_seed(seed: int, out: Path, *, repeats: int = 100, overrides: tuple[str, ...] = ()) -> dict[str, Any]:
    """One VBO run (seed ``seed``) into out/vbo/seed_k; CB(κ) selections with truth and rollout stats."""
    cfg = config("pendulum_vbo", (f"seed={seed}", "evaluation.kappas=[]", "evaluation.repeats=0", *overrides))
    run_dir = out / "vbo" / f"seed_{seed}"
    t0 = time.time()
    try:
        execute(cfg, run_dir, force=run_dir.exists())
        run_s = time.time() - t0
        store = RunStore.open(run_dir)
        sel = store.selection(reselect_run(store, kappas=list(KAPPAS), label="pendulum-study", seed=seed))
    except Exception as err:  # a library failure must not end the study; it is reported
        return {"seed": seed, "error": f"{type(err).__name__}: {err}"}
    spec = task_spec(cfg)
    thetas = np.asarray(sel["theta"], dtype=float)
    mean, sd = build_task(spec).truth(thetas)
    stats = rollout_stats(spec, thetas, repeats=repeats, root=seed)
    picks = []
    for j, k in enumerate(KAPPAS):
        picks.append({"kappa": k, "theta": thetas[j].tolist(), "pred_mean": float(sel["pred_mean"][j]),
                      "pred_sd": float(sel["pred_sd"][j]), "true_mean": float(mean[j]), "true_sd": float(sd[j]),
                      "true_cb": float(mean[j] + k * sd[j]), "rollouts": stats[j]})
    return {"seed": seed, "run_s": run_s, "seconds": time.time() - t0, "picks": picks}


def _job(args: tuple[int, str, int, tuple[str, ...]]) -> dict[str, Any]:
    seed, out, repeats, overrides = args
    return run_vbo_seed(seed, Path(out), repeats=repeats, overrides=overrides)


def run_vbo(seeds: int, out: Path, *, workers: int = 2, repeats: int = 100,
            overrides: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """VBO on seeds 0..seeds-1 in ``workers`` processes, sorted by seed."""
    jobs = [(s, str(out), repeats, overrides) for s in range(seeds)]
    if workers <= 1:
        return [_job(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_job, jobs))


def _q(x: list[float]) -> str:
    a = np.asarray(x, dtype=float)
    return f"{np.median(a):.3f} [{np.percentile(a, 25):.3f}, {np.percentile(a, 75):.3f}]"


def format_tables(runs: list[dict[str, Any]], reference: dict[str, Any], grid: dict[str, Any],
                  thesis: dict[str, Any]) -> str:
    """Markdown: per-seed picks for κ = ±2, summary per κ, and the reference policies."""
    ok = [r for r in runs if "error" not in r]
    lines = ["Per seed (θ* by CB(κ) on the run's VHGP; truth from `truth`, success/swings from 100 new rollouts):", "",
             "| seed | κ | θ* = [t1, t2] | pred. mean | pred. sd | true mean | true sd | success | swings (mean, mode) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in ok:
        for p in r["picks"]:
            ro = p["rollouts"]
            lines.append(f"| {r['seed']} | {p['kappa']:+g} | [{p['theta'][0]:.2f}, {p['theta'][1]:.2f}] | "
                         f"{p['pred_mean']:.3f} | {p['pred_sd']:.3f} | {p['true_mean']:.3f} | {p['true_sd']:.3f} | "
                         f"{ro['success']:.2f} | {ro['swings']:.2f}, {ro['swings_mode']:g} |")
    lines += ["", f"Summary over {len(ok)} seeds (median [25 %, 75 %]):", "",
              "| κ | t1* | t2* | true mean | true sd | success | mean swings | true CB(κ) | regret vs truth optimum |",
              "|---|---|---|---|---|---|---|---|---|"]
    for j, k in enumerate(KAPPAS):
        ps = [r["picks"][j] for r in ok]
        best = reference["kappa"][f"{k:g}"]["cb"]
        lines.append(f"| {k:+g} | {_q([p['theta'][0] for p in ps])} | {_q([p['theta'][1] for p in ps])} | "
                     f"{_q([p['true_mean'] for p in ps])} | {_q([p['true_sd'] for p in ps])} | "
                     f"{_q([p['rollouts']['success'] for p in ps])} | {_q([p['rollouts']['swings'] for p in ps])} | "
                     f"{_q([p['true_cb'] for p in ps])} | {_q([p['true_cb'] - best for p in ps])} |")
    lines += ["", "Reference policies:", "",
              "| policy | θ = [t1, t2] | true mean | true sd | true CB(κ) | success | mean swings |",
              "|---|---|---|---|---|---|---|"]
    for k in KAPPAS:
        e = reference["kappa"][f"{k:g}"]
        lines.append(f"| truth optimum κ={k:+g} | [{e['theta'][0]:.3f}, {e['theta'][1]:.3f}] | {e['mean']:.3f} | "
                     f"{e['sd']:.3f} | {e['cb']:.3f} | {e['rollouts']['success']:.2f} | {e['rollouts']['swings']:.2f} |")
    for k in KAPPAS:
        e = grid[f"{k:g}"]
        lines.append(f"| grid node optimum κ={k:+g} (sample stats of its 100 rollouts) | "
                     f"[{e['theta'][0]:.3f}, {e['theta'][1]:.3f}] | {e['mean']:.3f} | {e['sd']:.3f} | "
                     f"{e['mean'] + k * e['sd']:.3f} | {e['success']:.2f} | {e['swings']:.2f} |")
    for name, e in thesis.items():
        k = 2.0 if "+2" in name else -2.0
        lines.append(f"| {name} | [{e['theta'][0]:.2f}, {e['theta'][1]:.2f}] | {e['mean']:.3f} | {e['sd']:.3f} | "
                     f"{e['mean'] + k * e['sd']:.3f} (κ={k:+g}) | {e['rollouts']['success']:.2f} | "
                     f"{e['rollouts']['swings']:.2f} |")
    for r in runs:
        if "error" in r:
            lines.append(f"\nfailed run: seed {r['seed']}: {r['error']}")
    return "\n".join(lines)


def reference_policies(spec: TaskSpec, *, points: int = 41, refine: int = 3, repeats: int = 100) -> dict[str, Any]:
    """`truth_reference` plus rollout stats at each optimum; truth and rollout stats of the thesis' picks."""
    ref = truth_reference(spec, points=points, refine=refine)
    for j, e in enumerate(ref["kappa"].values()):
        e["rollouts"] = rollout_stats(spec, np.array([e["theta"]]), repeats=repeats, root=1000 + j)[0]
    th = np.array(list(THESIS.values()))
    mean, sd = build_task(spec).truth(th)
    stats = rollout_stats(spec, th, repeats=repeats, root=2000)
    thesis = {name: {"theta": th[i].tolist(), "mean": float(mean[i]), "sd": float(sd[i]), "rollouts": stats[i]}
              for i, name in enumerate(THESIS)}
    return {"truth": ref, "thesis": thesis}


def main(seeds: int, out: Path, workers: int, grid_dir: Path | None, reference_json: Path | None) -> None:
    t0 = time.time()
    if grid_dir is None:
        grid_dir, grid_s = ground_truth_grid(out, workers=workers)
        print(f"ground truth grid (40,000 rollouts, {workers} workers): {grid_s:.0f} s wall")
    else:
        grid_s = float("nan")
        print(f"ground truth grid reused from {grid_dir}")
    stats = grid_stats(grid_dir)
    grid = {f"{k:g}": grid_optimum(stats, k) for k in KAPPAS}
    spec = task_spec(config("pendulum_vbo"))
    t1 = time.time()
    if reference_json is not None and reference_json.exists():
        refs = json.loads(reference_json.read_text())
    else:
        refs = reference_policies(spec)
        (out / "reference.json").write_text(json.dumps(refs, indent=1))
    ref_s = time.time() - t1
    print(f"truth reference (41 x 41 truth grid + Nelder-Mead): {ref_s:.0f} s wall")
    t2 = time.time()
    runs = run_vbo(seeds, out, workers=workers)
    vbo_s = time.time() - t2
    print(format_tables(runs, refs["truth"], grid, refs["thesis"]))
    print(f"\n{seeds} VBO seeds, {workers} workers: {vbo_s:.0f} s wall; total {time.time() - t0:.0f} s")
    result = {"seeds": seeds, "workers": workers, "grid_wall_s": grid_s, "reference_wall_s": ref_s,
              "vbo_wall_s": vbo_s, "grid_optimum": grid, "reference": refs,
              "grid_nodes": {k: v.tolist() for k, v in stats.items()}, "runs": runs}
    (out / "results.json").write_text(json.dumps(result, indent=1))
    print(f"raw numbers: {out / 'results.json'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("results/pendulum_study"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--grid", type=Path, default=None, help="reuse a completed pendulum_grid run")
    ap.add_argument("--reference", type=Path, default=None, help="reuse a reference.json of an earlier call")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    main(a.seeds, a.out, a.workers, a.grid, a.reference)
