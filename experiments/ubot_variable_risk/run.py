"""Thesis 4.4.3 in simulation: VBO on the uBot-5's exponential arm responses, then four CB policies.

Runs `configs/ubot_variable_risk.yaml` (15 random + 15 EI (ξ = 1, ε = 0.2) + 15 randomised-CB trials,
VHGP model), which ends by selecting θ*(κ) = argmin E[J] + κ·s for κ = 2, 0, -1.5, -2 on the learned
cost distribution and rolling each out ``repeats`` times; adds ``repeats`` fixed-arm rollouts
(``task.params.fixed_arms``, the baseline of Fig. 4.6). Prints and (``--readme``) writes a table of
each policy's predicted mean and sd next to its sample mean, sd and failures, and the Welch / F
tests of every κ against κ = 2.

``--scan`` first rolls out fixed arms and a few hand-picked θ at ``--scan-momentum`` (default the
config's 9.1 Ns; the thesis' 9.9 by ``--scan-momentum 9.9``) to show how the simulated robot fares at the thesis' impact; ``--authority`` repeats that
at the first of them with stronger, faster and heavier arms than the calibrated ones (`AUTHORITY`).

    python experiments/ubot_variable_risk/run.py --momentum 9.1 --seeds 0,1,2,3,4 --scan --scan-episodes 10 --readme
    python experiments/ubot_variable_risk/run.py --momentum 9.9 --seeds 0,1,2 --scan --scan-momentum 9.9 --authority
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from varisk_cli.config import load_config
from varisk_cli.executors import SerialExecutor
from varisk_cli.factory import build_task, task_spec
from varisk_cli.offline import evaluate_thetas
from varisk_cli.runner import execute
from varisk_cli.seeding import rng_from_seed
from varisk_cli.sim.calibration import apply
from varisk_cli.sim.params import UbotParams
from varisk_cli.store.run import RunStore
from varisk_cli.tasks.base import total_cost

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
CONFIG = REPO / "configs" / "ubot_variable_risk.yaml"
SCAN = np.array([[15, 15, 15], [8, 8, 8], [4, 4, 4], [2, 2, 2], [15, 2, 15], [15, 15, 2], [15, 15, 8]], dtype=float)


def fixed_spec(cfg: object) -> object:
    spec = task_spec(cfg)
    params = json.loads(spec.params_json)
    return replace(spec, params_json=json.dumps({**params, "fixed_arms": True}, sort_keys=True))


#: Ablations of the calibrated arms (``task.params.sim`` overrides): how much of the recovery at the
#: thesis' impact is the arms' authority?
AUTHORITY = {
    "calibrated defaults": {},
    "arm motors with 1/3 of the power (resistance ×3)": {"arm_motor_resistance": 3 * UbotParams().arm_motor_resistance},
    "arm driver current limit 4 A (half)": {"arm_current_limit": 4.0},
    "arms 1.5 kg each (the range's lightest)": {
        k: v for k, v in dataclasses.asdict(apply(UbotParams(), {"arm_mass": 1.5})).items()
        if k in ("upper_arm_mass", "forearm_mass", "hand_mass", "torso_mass")},
}


def scan_rollouts(momentum: float, episodes: int, seed: int, sim: dict[str, float] | None = None
                  ) -> list[tuple[str, list[bool], np.ndarray]]:
    """Fixed arms and the SCAN policies at ``momentum`` (``sim``: UbotParams overrides): per policy its
    label, failures and costs over ``episodes`` seeded rollouts."""
    overrides = [f"task.params.momentum={momentum}"]
    if sim:
        overrides.append("task.params.sim={" + ", ".join(f"{k}: {v!r}" for k, v in sim.items()) + "}")
    cfg = load_config(CONFIG, overrides)
    out = []
    for label, spec, thetas in (("fixed arms", fixed_spec(cfg), SCAN[:1]), (None, task_spec(cfg), SCAN)):
        task = build_task(spec)  # type: ignore[arg-type]
        batch = np.repeat(thetas, episodes, axis=0)
        rs = task.rollout_batch(batch, [rng_from_seed(seed * 100000 + i) for i in range(len(batch))])
        for k, th in enumerate(thetas):
            part = rs[k * episodes:(k + 1) * episodes]
            c = np.array([total_cost(r.terms, task.default_weights) for r in part])
            out.append((label or "λ = [" + ", ".join(f"{v:g}" for v in th) + "]", [r.failed for r in part], c))
    return out


def scan(momentum: float, episodes: int, seed: int) -> str:
    """Fixed arms and the SCAN policies at ``momentum``: failures and mean ± sd cost, a markdown table."""
    lines = [f"| policy at {momentum} Ns | failed | cost mean ± sd |", "|---|---|---|"]
    for name, failed, c in scan_rollouts(momentum, episodes, seed):
        lines.append(f"| {name} | {sum(failed)}/{episodes} | {c.mean():.2f} ± {c.std(ddof=1):.2f} |")
    return "\n".join(lines) + "\n"


def authority_scan(momentum: float, episodes: int, seed: int) -> str:
    """For each AUTHORITY variant: fixed-arm failures and the best SCAN policy's, a markdown table."""
    lines = [f"| arm variant at {momentum} Ns | fixed arms failed | exponential policies failed (best … worst) "
             "| best policy |", "|---|---|---|---|"]
    for variant, sim in AUTHORITY.items():
        rows = scan_rollouts(momentum, episodes, seed, sim)
        fails = [sum(f) for _, f, _ in rows[1:]]
        best = int(np.argmin(fails))
        lines.append(f"| {variant} | {sum(rows[0][1])}/{episodes} | {min(fails)} … {max(fails)} of {episodes} "
                     f"| {rows[1 + best][0] if min(fails) < episodes else 'none recovers'} |")
    return "\n".join(lines) + "\n"


def study(momentum: float, phases: list[int], repeats: int, seed: int, out: Path,
          spread: float | None = None) -> tuple[str, dict]:
    cfg = load_config(CONFIG, [*([] if spread is None else [f"task.params.momentum_spread={spread}"]), f"seed={seed}", f"task.params.momentum={momentum}", f"evaluation.repeats={repeats}",
                               *(f"algorithm.phases.{i}.trials={n}" for i, n in enumerate(phases))])
    run_dir = out / "ubot-variable-risk"
    execute(cfg, run_dir, force=run_dir.exists())
    store = RunStore.open(run_dir)
    sid = next(i for i in store.selection_ids() if store.selection(i).get("label") == "evaluation")
    sel = store.selection(sid)
    eid = next(e for e in store.evaluation_ids() if int(store.evaluation(e)["selection"]) == sid)
    ev = store.evaluation(eid)
    fixed_id = evaluate_thetas(store, SCAN[:1], ["fixed arms"], repeats=repeats, executor=SerialExecutor(),
                               spec=fixed_spec(cfg))  # type: ignore[arg-type]
    fx = store.evaluation(fixed_id)
    tests = {(t["a"], t["b"]): t for t in json.loads(ev["tests"])}
    labels = json.loads(ev["labels"])
    lines = ["| policy | θ = [λ_left, λ_right, λ_lateral] | predicted E[J] ± s | sample mean | sample sd | failed "
             "| vs κ=2: Welch p (mean) / F p (variance) |", "|---|---|---|---|---|---|---|"]
    for i, lab in enumerate(labels):
        th = ", ".join(f"{v:.2f}" for v in np.asarray(sel["theta"][i]))
        t = tests.get((labels[0], lab)) or tests.get((lab, labels[0]))
        vs = "—" if t is None else f"{t['welch_p']:.2g} / {t['f_p']:.2g}"
        lines.append(f"| {lab} | {th} | {float(sel['pred_mean'][i]):.2f} ± {float(sel['pred_sd'][i]):.2f} | "
                     f"{float(ev['mean'][i]):.2f} | {float(ev['sd'][i]):.2f} | {int(ev['n_failed'][i])}/{repeats} | {vs} |")
    lines.append(f"| fixed arms | — | — | {float(fx['mean'][0]):.2f} | {float(fx['sd'][0]):.2f} | "
                 f"{int(fx['n_failed'][0])}/{repeats} | |")
    compact = [f"{float(sel['pred_mean'][i]):.1f} ± {float(sel['pred_sd'][i]):.1f} → {float(ev['mean'][i]):.1f} ± "
               f"{float(ev['sd'][i]):.1f} ({int(ev['n_failed'][i])}/{repeats})" for i in range(len(labels))]
    trials = store.trials()
    summary = {"labels": labels, "compact": compact, "fixed": f"{float(fx['mean'][0]):.1f} ± {float(fx['sd'][0]):.1f} "
               f"({int(fx['n_failed'][0])}/{repeats})", "seed": seed,"run": str(run_dir), "trials": int(store.n_trials), "failed_trials": int(np.sum(trials["failed"])),
               "diverged_trials": int(np.sum(trials["diverged"])), "best_trial_cost": float(np.nanmin(trials["cost"])),
               "evaluation": eid, "fixed_evaluation": fixed_id}
    return "\n".join(lines) + "\n", summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--momentum", default="9.1",
                    help="impact momentum of the VBO study, or a comma-separated list of studies (the config: 9.1 Ns, "
                         "the lower bound of the thesis' 9.9 ± 0.8)")
    ap.add_argument("--phases", default="15,15,15", help="trials of the random, EI and rCB phases (thesis: 15,15,15)")
    ap.add_argument("--repeats", type=int, default=10, help="evaluation rollouts per policy (thesis: 10)")
    ap.add_argument("--seeds", default="0", help="comma-separated run seeds; the first one gets the full table")
    ap.add_argument("--scan", action="store_true", help="first scan fixed arms and a few θ at --scan-momentum")
    ap.add_argument("--scan-momentum", default="9.1", help="comma-separated momenta of the scans (Ns)")
    ap.add_argument("--scan-episodes", type=int, default=6)
    ap.add_argument("--authority", action="store_true",
                    help="also scan the policies at --scan-momentum with weaker arms (AUTHORITY ablations)")
    ap.add_argument("--out", type=Path, default=REPO / "results" / "ubot_variable_risk")
    ap.add_argument("--spread", type=float, default=None,
                    help="add a uniform ± momentum spread to the VBO studies (Ns; default 0: only the normal 0.1 Ns "
                         "variation); the tables then go to the README's 'narrow spread' block")
    ap.add_argument("--readme", action="store_true", help="write the tables into this folder's README.md")
    args = ap.parse_args()
    t0 = time.time()
    parts = []
    if args.scan:
        for mom in args.scan_momentum.split(","):
            parts.append(scan(float(mom), args.scan_episodes, int(args.seeds.split(",")[0])))
            print(parts[-1])
    if args.authority:
        mom = float(args.scan_momentum.split(",")[0])
        parts.append(authority_scan(mom, args.scan_episodes, int(args.seeds.split(",")[0])))
        print(parts[-1])
    phases = [int(n) for n in args.phases.split(",")]
    seeds = [int(x) for x in args.seeds.split(",")]
    momenta = [float(x) for x in args.momentum.split(",")]
    first: dict = {}
    for momentum in momenta:
        summaries = []
        for seed in seeds:
            sub = f"{momentum:g}Ns" if args.spread is None else f"{momentum:g}Ns-spread{args.spread:g}"
            text, summary = study(momentum, phases, args.repeats, seed, args.out / sub / f"seed{seed}", args.spread)
            summaries.append(summary)
            first = first or summary
            if seed == seeds[0]:
                parts.append(f"VBO at {momentum:g} Ns (seed {seed}), {summary['trials']} trials "
                             f"({summary['failed_trials']} failed, {summary['diverged_trials']} diverged), CB "
                             f"selections evaluated {args.repeats}× each:\n\n{text}")
                print(parts[-1])
        if len(seeds) > 1:
            head = "| seed | " + " | ".join(summaries[0]["labels"]) + " | fixed arms |"
            rows = [head, "|" + "---|" * (len(summaries[0]["labels"]) + 2)]
            rows += [f"| {s['seed']} | " + " | ".join(s["compact"]) + f" | {s['fixed']} |" for s in summaries]
            parts.append(f"All seeds at {momentum:g} Ns, per policy: predicted E[J] ± s → sample mean ± sd "
                         "(failed):\n\n" + "\n".join(rows) + "\n")
            print(parts[-1])
    wall = time.time() - t0
    summary = first
    cmd = (f"python experiments/ubot_variable_risk/run.py --momentum {args.momentum} --phases {args.phases} "
           f"--repeats {args.repeats} "
           f"--seeds {args.seeds}" + (f" --scan --scan-momentum {args.scan_momentum} --scan-episodes {args.scan_episodes}"
                                    if args.scan else "") + (" --authority" if args.authority else "")
           + (f" --spread {args.spread:g}" if args.spread is not None else ""))
    print(json.dumps({**summary, "wall_s": round(wall, 1), "command": cmd}))
    if args.readme:
        readme = HERE / "README.md"
        tag = "measured" if args.spread is None else "measured-narrow-spread"
        block = f"<!-- {tag}:start -->\n`{cmd}` ({wall / 60:.1f} min)\n\n" + "\n".join(parts) + f"<!-- {tag}:end -->"
        readme.write_text(re.sub(rf"<!-- {tag}:start -->.*<!-- {tag}:end -->", lambda _: block,
                                 readme.read_text(), flags=re.S))


if __name__ == "__main__":
    main()
