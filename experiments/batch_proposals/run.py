"""Batch proposals (issue 15): what q proposals per decision cost in regret, and save in wall time.

Part 1 — regret. VBO (`configs/pendulum_vbo.yaml`, `configs/synthetic_two_minima_vbo.yaml`:
ε-random EI, ξ = 1) with ``algorithm.batch = q`` for q ∈ {1, 2, 4, 8}, on budgets small enough
for a shared 2-core machine: N0 = 8 random trials (one decision), then 24 EI trials (24/q
decisions), VHGP with 3 restarts, 10 criterion starts. After the first N trials, θ*(κ) =
argmin CB(κ) (eq. 4.41, `varisk_cli.selection.reselect`, 25 starts) on the run's VHGP fitted to
those N trials (the stored snapshot of the decision at N when it was fitted on them, else a
refit); the regret is the TRUE CB(κ) at θ* minus the true optimum of CB(κ):

* noisy pendulum, κ ∈ {−2, 0, 2}: truth from `NoisyPendulum.truth` (100 τ_max quantiles); the
  optima are those `experiments/pendulum/run.py:truth_reference` computed for the same task and
  stored in `experiments/pendulum_comparison/results.json` (41 × 41 grid + Nelder–Mead);
* two minima (Fig. 4.3), κ ∈ {−1.5, 0, 1.5}: closed-form mean and sd, optimum on a 20,001-point grid.

Checkpoints: "vs trials" at N ∈ {16, 24, 32} (batch boundaries of every q); "vs decisions"
after 1, 2 and 3 EI decisions, N = 8 + q·d.

Part 2 — wall time. `configs/ubot_variable_risk.yaml` (MuJoCo uBot-5, batched engine) with 8
random + 8 EI + 8 randomised-CB trials, q ∈ {1, 4, 8}, serial and a 2-process pool, one seed.

    nice -n 10 python experiments/batch_proposals/run.py --seeds 10 --out /tmp/batch_proposals
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np

from varisk_cli.config import load_config
from varisk_cli.factory import build_task, make_policy, task_spec
from varisk_cli.offline import model_settings
from varisk_cli.runner import execute
from varisk_cli.seeding import selection_rng
from varisk_cli.selection import reselect
from varisk_cli.store.run import RunStore

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
QS = (1, 2, 4, 8)
N0, N_EI = 8, 24
TRIAL_POINTS = (16, 24, 32)
DECISION_POINTS = (1, 2, 3)
CHEAP = ("algorithm.model.restarts=3", "algorithm.starts=10", "evaluation.kappas=[]", "evaluation.repeats=0")
PROBLEMS: dict[str, dict[str, Any]] = {
    "pendulum": {"config": "configs/pendulum_vbo.yaml", "kappas": (-2.0, 0.0, 2.0)},
    "two_minima": {"config": "configs/synthetic_two_minima_vbo.yaml", "kappas": (-1.5, 0.0, 1.5)},
}


def reference(problem: str) -> dict[str, float]:
    """κ (as '%g') -> the true optimum of CB(κ) = E[J] + κ sd[J]."""
    kappas = PROBLEMS[problem]["kappas"]
    if problem == "pendulum":
        stored = json.loads((ROOT / "experiments" / "pendulum_comparison" / "results.json").read_text())["reference"]
        return {f"{k:g}": float(stored["kappa"][f"{k:g}"]["cb"]) for k in kappas}
    task = build_task(task_spec(load_config(ROOT / PROBLEMS[problem]["config"])))
    x = np.linspace(0.0, 1.0, 20001)[:, None]
    mean, sd = task.truth(x)
    return {f"{k:g}": float(np.min(mean + k * sd)) for k in kappas}


def checkpoints(q: int) -> dict[int, dict[str, Any]]:
    """N -> which tables use it: 'trials' (N ∈ TRIAL_POINTS) and/or 'decisions' (d EI decisions)."""
    out: dict[int, dict[str, Any]] = {n: {"trials": True} for n in TRIAL_POINTS}
    for d in DECISION_POINTS:
        out.setdefault(N0 + q * d, {})["decisions"] = d
    return out


def run_one(problem: str, q: int, seed: int, out: Path) -> dict[str, Any]:
    """One run and its regret at every checkpoint (κ -> regret)."""
    spec = PROBLEMS[problem]
    cfg = load_config(ROOT / spec["config"], [f"seed={seed}", f"algorithm.batch={q}", f"algorithm.phases.0.trials={N0}",
                                              f"algorithm.phases.1.trials={N_EI}", *CHEAP])
    run_dir = out / problem / f"q{q}" / f"seed_{seed}"
    t0 = time.time()
    execute(cfg, run_dir, force=run_dir.exists())
    run_s = time.time() - t0
    store = RunStore.open(run_dir)
    task = build_task(task_spec(cfg))
    policy = make_policy(cfg.to_dict()["policy"])
    ref = reference(problem)
    kappas = list(spec["kappas"])
    points = {}
    for n, use in sorted(checkpoints(q).items()):
        snap = store.latest_snapshot(before=n + 1)
        sels = reselect(store.history(upto=n), policy, model_settings=model_settings(cfg),
                        snapshot=None if snap is None else snap[1], kappas=kappas, rng=selection_rng(seed, n), starts=25)
        theta = np.array([s.theta for s in sels])
        mean, sd = task.truth(theta)
        regret = {f"{k:g}": float(m + k * s - ref[f"{k:g}"]) for k, m, s in zip(kappas, mean, sd, strict=True)}
        points[str(n)] = {**use, "regret": regret, "theta": theta.tolist()}
    return {"problem": problem, "q": q, "seed": seed, "run_s": run_s, "seconds": time.time() - t0,
            "decisions": len(set(store.trials()["decision"].tolist())), "points": points}


def _job(args: tuple[str, int, int, str]) -> dict[str, Any]:
    problem, q, seed, out = args
    return run_one(problem, q, seed, Path(out))


def ubot_timing(out: Path, qs: tuple[int, ...] = (1, 4, 8)) -> list[dict[str, Any]]:
    """Wall time of one uBot run per (q, workers): serial vs a 2-process pool."""
    rows = []
    for q in qs:
        for workers in (1, 2):
            ex = ["executor.kind=serial"] if workers == 1 else ["executor.kind=process", "executor.workers=2"]
            cfg = load_config(ROOT / "configs" / "ubot_variable_risk.yaml", [
                "seed=0", f"algorithm.batch={q}", "algorithm.phases.0.trials=8", "algorithm.phases.1.trials=8",
                "algorithm.phases.2.trials=8", *CHEAP, *ex])
            run_dir = out / "ubot" / f"q{q}_w{workers}"
            t0 = time.time()
            execute(cfg, run_dir, force=run_dir.exists())
            wall = time.time() - t0
            t = RunStore.open(run_dir).trials()
            rows.append({"q": q, "workers": workers, "wall_s": wall, "rollout_s": float(np.sum(t["wall_time"])),
                         "decisions": len(set(t["decision"].tolist())), "trials": len(t["trial"])})
            print(f"ubot q={q} workers={workers}: {wall:.1f} s wall, {rows[-1]['rollout_s']:.1f} s in rollouts, "
                  f"{rows[-1]['decisions']} decisions", flush=True)
    return rows


def _stats(v: list[float]) -> str:
    return f"{np.median(v):.4f} [{np.percentile(v, 25):.4f}, {np.percentile(v, 75):.4f}]"


def tables(runs: list[dict[str, Any]], ubot: list[dict[str, Any]]) -> str:
    """Markdown: regret (mean over the problem's κ per run; median [IQR] over seeds) vs trials and
    vs decisions, the per-κ regret at N = 32, and the uBot wall times."""
    lines = []
    last = TRIAL_POINTS[-1]
    for problem, spec in PROBLEMS.items():
        ks = [f"{k:g}" for k in spec["kappas"]]
        rs = [r for r in runs if r["problem"] == problem]
        if not rs:
            continue
        n_seeds = len({r["seed"] for r in rs})
        lines += [f"**{problem}** — true CB(κ) regret averaged over κ ∈ {{{', '.join(ks)}}}, median [25 %, 75 %] "
                  f"over {n_seeds} seeds", "",
                  "| q | " + " | ".join(f"N = {n}" for n in TRIAL_POINTS) + " | after "
                  + " | ".join(f"{d} EI decision{'s' if d > 1 else ''}" for d in DECISION_POINTS)
                  + f" | decisions to N = {last} | run s (median) |",
                  "|---|" + "---|" * (len(TRIAL_POINTS) + len(DECISION_POINTS) + 2)]
        for q in QS:
            rq = [r for r in rs if r["q"] == q]
            if not rq:
                continue

            def avg(r: dict[str, Any], n: int) -> float:
                return float(np.mean(list(r["points"][str(n)]["regret"].values())))

            by_n = [_stats([avg(r, n) for r in rq]) for n in TRIAL_POINTS]
            by_d = [_stats([avg(r, N0 + q * d) for r in rq]) for d in DECISION_POINTS]
            lines.append(f"| {q} | " + " | ".join(by_n + by_d) + f" | {rq[0]['decisions']} | "
                         f"{np.median([r['run_s'] for r in rq]):.1f} |")
        lines += ["", f"per κ at N = {last} (median [25 %, 75 %]):", "",
                  "| q | " + " | ".join(f"κ = {k}" for k in ks) + " |", "|---|" + "---|" * len(ks)]
        for q in QS:
            rq = [r for r in rs if r["q"] == q]
            if rq:
                lines.append(f"| {q} | " + " | ".join(_stats([r["points"][str(last)]["regret"][k] for r in rq]) for k in ks) + " |")
        lines.append("")
    if ubot:
        lines += ["**ubot_variable_risk** (24 trials: 8 random + 8 EI + 8 randomised CB, seed 0)", "",
                  "| q | workers | decisions | wall s | rollout s |", "|---|---|---|---|---|"]
        lines += [f"| {r['q']} | {r['workers']} | {r['decisions']} | {r['wall_s']:.1f} | {r['rollout_s']:.1f} |" for r in ubot]
    return "\n".join(lines)


def cpu_seconds() -> float:
    """User + system CPU seconds of this process and its finished children (the pools)."""
    t = os.times()
    return float(t.user + t.system + t.children_user + t.children_system)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("/tmp/batch_proposals"))
    ap.add_argument("--workers", type=int, default=2, help="processes running the regret runs side by side")
    ap.add_argument("--skip-ubot", action="store_true")
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    args = ap.parse_args()
    t0 = time.time()
    jobs = [(p, q, s, str(args.out)) for p in args.problems.split(",") for q in QS for s in range(args.seeds)]
    if args.workers <= 1:
        runs = [_job(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            runs = list(pool.map(_job, jobs))
    regret_wall = time.time() - t0
    print(f"regret part: {len(runs)} runs, {regret_wall:.0f} s wall on {args.workers} processes", flush=True)
    ubot = [] if args.skip_ubot else ubot_timing(args.out)
    text = tables(runs, ubot)
    print(text)
    result = {"seeds": args.seeds, "n0": N0, "n_ei": N_EI, "qs": list(QS), "cheap": list(CHEAP),
              "regret_wall_s": regret_wall, "total_wall_s": time.time() - t0,
              "cpu_s": cpu_seconds(), "runs": runs, "ubot": ubot}
    (HERE / "results.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"total {time.time() - t0:.0f} s wall, {cpu_seconds():.0f} CPU-s (this process and its children); results in {HERE / 'results.json'}")


if __name__ == "__main__":
    main()
