"""Thesis 3.4 in simulation: learned vs fixed arms after the low (5.6 Ns) and high (config: 7.7 Ns) impact.

For each impact: Bayesian optimisation of the spline arm response (`configs/ubot_impact_low.yaml`,
`configs/ubot_impact_high.yaml`), the greedy policy picked by probability of improvement at the end
(eq. 3.11), then ``--repeats`` new rollouts each of the learned policy and of the fixed arms
(θ = [0, 0, 0.5, 1.0]: the spline's waypoint is the nominal pose, so the arms never move). Prints
and (with ``--readme``) writes a markdown table: mean cost ± sd and its change, recoveries, mean
energy (all rollouts; and only the recovered ones, as Table 3.1 does for the fixed arms), Welch
(Behrens-Fisher) tests on cost and energy.

    python experiments/ubot_impact_recovery/run.py --seeds 0,1,2 --readme        # thesis budget, 3 learning runs
    python experiments/ubot_impact_recovery/run.py --seeds 0,1,2 --landscape 150 --spread 0.1
    python experiments/ubot_impact_recovery/run.py --low-trials 20 --high-trials 20 --restarts 10 --starts 20
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path

import numpy as np

from varisk_cli.config import load_config
from varisk_cli.evaluation import welch_test
from varisk_cli.executors import SerialExecutor
from varisk_cli.factory import build_task, make_policy, task_spec
from varisk_cli.offline import evaluate_thetas
from varisk_cli.runner import execute
from varisk_cli.seeding import rng_from_seed
from varisk_cli.store.run import RunStore
from varisk_cli.tasks.base import total_cost

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
FIXED = np.array([0.0, 0.0, 0.5, 1.0])
#: Fast backward swings near the speed constraint (3.8), like the thesis' learned policies: not
#: learned, evaluated alongside to show what the simulated cost landscape offers.
HAND = {"hand: back 0.6/0.6 (fast)": [-0.6, -0.6, 0.23, 0.46], "hand: shoulder back 0.3 (fast)": [-0.3, 0.0, 0.12, 0.24]}
THESIS = {"low": "−17.1 % (1554.59 → 1288.34); energy 194.03 → 176.37 J, p < 0.0001",
          "high": "−61.6 % (4507.36 → 1728.64); fixed arms 5/10 recover, learned 10/10; energy 242.16* → 215.67 J, p = 0.0046"}


def spread_override(spread: float | None) -> list[str]:
    return [] if spread is None else [f"task.params.momentum_spread={spread}"]


def study(case: str, trials: int, n0: int, restarts: int, starts: int, repeats: int, seed: int, out: Path,
          spread: float | None = None) -> dict:
    cfg = load_config(REPO / "configs" / f"ubot_impact_{case}.yaml", [
        *spread_override(spread), f"seed={seed}", f"algorithm.phases.0.trials={n0}", f"algorithm.phases.1.trials={trials - n0}",
        f"algorithm.model.restarts={restarts}", f"algorithm.starts={starts}"])
    run_dir = out / f"ubot-impact-{case}"
    execute(cfg, run_dir, force=run_dir.exists())
    store = RunStore.open(run_dir)
    final = [store.selection(i) for i in store.selection_ids() if store.selection(i).get("label") == "final"]
    learned = np.atleast_2d(np.asarray(final[-1]["theta"], dtype=float))[0]
    labels = ["learned", "fixed arms", *HAND]
    eid = evaluate_thetas(store, np.stack([learned, FIXED, *map(np.asarray, HAND.values())]), labels, repeats=repeats,
                          executor=SerialExecutor())
    ev = store.evaluation(eid)
    names = json.loads(ev["term_names"])
    cost = np.asarray(ev["costs"], dtype=float)
    failed = np.asarray(ev["failed"], dtype=bool)
    energy = np.asarray(ev["terms"], dtype=float)[:, :, names.index("energy")]
    ok_energy = [energy[i][~failed[i]] for i in range(len(labels))]
    return {
        "case": case, "seed": seed, "labels": labels, "momentum": cfg.task.params["momentum"], "trials": trials, "run": str(run_dir),
        "learned": learned.tolist(), "cost_mean": cost.mean(axis=1).tolist(), "cost_sd": cost.std(axis=1, ddof=1).tolist(),
        "change": float(cost[0].mean() / cost[1].mean() - 1.0), "recovered": (repeats - failed.sum(axis=1)).tolist(),
        "energy_mean": energy.mean(axis=1).tolist(), "energy_ok_mean": [float(e.mean()) if e.size else float("nan") for e in ok_energy],
        "welch_cost_p": welch_test(cost[0], cost[1]).p_value,
        "welch_energy_p": welch_test(energy[0], energy[1]).p_value,
        "welch_energy_ok_p": welch_test(ok_energy[0], ok_energy[1]).p_value if min(e.size for e in ok_energy) > 1 else float("nan"),
        "repeats": repeats, "evaluation": eid,
    }


def landscape(case: str, n_theta: int, repeats: int, seed: int, spread: float | None = None) -> dict:
    """What the cost landscape offers: ``n_theta`` feasible θ drawn uniformly (rejection sampling,
    as BO's random phase draws them), the fixed arms and the HAND policies, each rolled out
    ``repeats`` times on the same seeded impacts (common random numbers)."""
    cfg = load_config(REPO / "configs" / f"ubot_impact_{case}.yaml", spread_override(spread))
    task = build_task(task_spec(cfg))
    policy = make_policy(cfg.policy.model_dump())
    thetas = np.vstack([FIXED, *map(np.asarray, HAND.values()), policy.sample(np.random.default_rng(seed), n_theta)])
    batch = np.repeat(thetas, repeats, axis=0)
    rs = task.rollout_batch(batch, [rng_from_seed(10**6 * (seed + 1) + i % repeats) for i in range(len(batch))])
    cost = np.array([total_cost(r.terms, task.default_weights) for r in rs]).reshape(len(thetas), repeats)
    failed = np.array([r.failed for r in rs]).reshape(len(thetas), repeats).sum(axis=1)
    mean = cost.mean(axis=1)
    change = mean / mean[0] - 1.0
    k = 1 + len(HAND)
    best = k + int(np.argmin(mean[k:]))
    return {"case": case, "n_theta": n_theta, "repeats": repeats, "fixed_mean": float(mean[0]),
            "fixed_failed": int(failed[0]), "hand": {lab: (float(change[1 + i]), int(failed[1 + i]))
                                                      for i, lab in enumerate(HAND)},
            "quantiles": [float(q) for q in np.quantile(change[k:], [0.1, 0.5, 0.9])],
            "share_below": {t: float(np.mean(change[k:] <= -t)) for t in (0.171, 0.3, 0.616)},
            "best_theta": [round(float(v), 3) for v in thetas[best]], "best_change": float(change[best]),
            "best_failed": int(failed[best]), "best_se": float(cost[best].std(ddof=1) / np.sqrt(repeats) / mean[0]) if repeats > 1 else float("nan")}


def landscape_table(rows: list[dict]) -> str:
    r0 = rows[0]
    lines = [f"{r0['n_theta']} random feasible θ and the fixed and hand policies, each on the same {r0['repeats']} "
             "seeded impacts (mean cost change against the fixed arms):", "",
             "| impact | fixed arms: mean cost, failed | random θ: 10 / 50 / 90 % quantile of the change | share of random θ "
             "at ≤ −17.1 % / ≤ −30 % / ≤ −61.6 % | best random θ | its change ± se, failed | hand policies: change, failed |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        q = " / ".join(f"{v:+.0%}" for v in r["quantiles"])
        sh = " / ".join(f"{v:.0%}" for v in r["share_below"].values())
        hand = "; ".join(f"{lab.removeprefix('hand: ')} {c:+.0%}, {f}" for lab, (c, f) in r["hand"].items())
        lines.append(f"| {r['case']} | {r['fixed_mean']:.3f}, {r['fixed_failed']}/{r['repeats']} | {q} | {sh} | "
                     f"{', '.join(f'{v:g}' for v in r['best_theta'])} | {r['best_change']:+.0%} ± {r['best_se']:.0%}, "
                     f"{r['best_failed']}/{r['repeats']} | {hand} |")
    return "\n".join(lines) + "\n"


def table(rows: list[dict]) -> str:
    head = ("| impact | BO trials | learned θ = [α_s, α_e, t_wp, t_f] | policy | cost mean ± sd | change | recovered "
            "| energy (J), all | energy (J), recovered only | Welch p: cost / energy (all) / energy (recovered) | thesis |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        th = ", ".join(f"{v:.3f}" for v in r["learned"])
        change = f"{100 * r['change']:+.1f} %"
        for i, pol in enumerate(r["labels"]):
            first = i == 0
            lines.append(
                f"| {r['case']} ({r['momentum']} Ns) | {r['trials'] if first else ''} | {th if first else ''} | {pol} | "
                f"{r['cost_mean'][i]:.3f} ± {r['cost_sd'][i]:.3f} | {change if first else ''} | "
                f"{r['recovered'][i]}/{r['repeats']} | {r['energy_mean'][i]:.1f} | {r['energy_ok_mean'][i]:.1f} | "
                + (f"{r['welch_cost_p']:.2g} / {r['welch_energy_p']:.2g} / {r['welch_energy_ok_p']:.2g}" if first else "")
                + f" | {THESIS[r['case']] if first else ''} |")
    return head + "\n".join(lines) + "\n"


def seed_table(rows: list[dict]) -> str:
    """One line per (seed, impact): the learned policy against the fixed arms."""
    out = ["| seed | impact | learned θ | learned cost | fixed-arm cost | change | recovered learned / fixed |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        th = ", ".join(f"{v:.2f}" for v in r["learned"])
        out.append(f"| {r['seed']} | {r['case']} | {th} | {r['cost_mean'][0]:.3f} | {r['cost_mean'][1]:.3f} | "
                   f"{100 * r['change']:+.1f} % | {r['recovered'][0]}/{r['repeats']} / {r['recovered'][1]}/{r['repeats']} |")
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--low-trials", type=int, default=30, help="BO trials at 5.6 Ns (thesis: 30)")
    ap.add_argument("--high-trials", type=int, default=35, help="BO trials at the high impact (thesis: 35)")
    ap.add_argument("--n0", type=int, default=10, help="random trials before EI")
    ap.add_argument("--restarts", type=int, default=30, help="GP hyperparameter restarts (thesis: 30)")
    ap.add_argument("--starts", type=int, default=40, help="EI optimisation restarts (thesis: 40)")
    ap.add_argument("--repeats", type=int, default=10, help="evaluation rollouts per policy (thesis: 10)")
    ap.add_argument("--seeds", default="0", help="comma-separated run seeds; the first one gets the full table")
    ap.add_argument("--out", type=Path, default=REPO / "results" / "ubot_impact_recovery")
    ap.add_argument("--landscape", type=int, default=0, metavar="N",
                    help="also roll out N random feasible θ per impact on common seeds (what BO could find)")
    ap.add_argument("--landscape-repeats", type=int, default=8)
    ap.add_argument("--spread", type=float, default=None,
                    help="override the momentum spread of both impacts (Ns; configs: 0.8 and 1.0); the tables "
                         "then go to the README's 'narrow spread' block")
    ap.add_argument("--readme", action="store_true", help="write the table into this folder's README.md")
    args = ap.parse_args()
    t0 = time.time()
    rows, crashed = [], []
    out = args.out if args.spread is None else args.out / f"spread{args.spread:g}"
    scape = ([landscape(case, args.landscape, args.landscape_repeats, 0, args.spread) for case in ("low", "high")]
             if args.landscape else [])
    for seed in (int(x) for x in args.seeds.split(",")):
        for case, trials in (("low", args.low_trials), ("high", args.high_trials)):
            try:
                rows.append(study(case, trials, args.n0, args.restarts, args.starts, args.repeats, seed,
                                  out / f"seed{seed}", args.spread))
            except Exception as err:  # a learning run that crashes is reported, the others still count
                n = RunStore.open(out / f"seed{seed}" / f"ubot-impact-{case}").n_trials
                crashed.append(f"seed {seed}, {case}: BO stopped after {n} trials with {type(err).__module__}."
                               f"{type(err).__name__}: {err}")
    wall = time.time() - t0
    text = table(rows[:2]) + ("\nAll seeds (10 new rollouts per policy each):\n\n" + seed_table(rows) if len(rows) > 2 else "")
    text += "".join(f"\nNot measured: {c}\n" for c in crashed)
    if scape:
        text += "\n" + landscape_table(scape)
    cmd = (f"python experiments/ubot_impact_recovery/run.py --low-trials {args.low_trials} --high-trials {args.high_trials} "
           f"--n0 {args.n0} --restarts {args.restarts} --starts {args.starts} --repeats {args.repeats} --seeds {args.seeds}"
           + (f" --landscape {args.landscape} --landscape-repeats {args.landscape_repeats}" if args.landscape else "")
           + (f" --spread {args.spread:g}" if args.spread is not None else ""))
    print(text)
    for r in rows:
        print(json.dumps(r))
    print(json.dumps({"wall_s": round(wall, 1), "command": cmd}))
    if args.readme:
        readme = HERE / "README.md"
        tag = "measured" if args.spread is None else "measured-narrow-spread"
        block = f"<!-- {tag}:start -->\n`{cmd}` ({wall / 60:.1f} min)\n\n{text}<!-- {tag}:end -->"
        readme.write_text(re.sub(rf"<!-- {tag}:start -->.*<!-- {tag}:end -->", lambda _: block,
                                 readme.read_text(), flags=re.S))


if __name__ == "__main__":
    main()
