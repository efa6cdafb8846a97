"""Thesis 5.3 in simulation: RSSGD learns to lift the sloshing bottle, then variable-risk control.

Per seed:

1. **Risk-neutral learning (5.3.1)**: `configs/ubot_lift.yaml` (RSSGD, κ = 0, η = 0.5, σ = 0.075,
   ε = 3.5σ, η/r̃ ∈ [0.01, 0.5], local VHGP critic, 30 trials). Fig. 5.2 counterpart: ``--fig52``
   new rollouts each of the initial policy, the policy after 15 trials and after 30 (stored as an
   evaluation of the learning run, so `varisk report` draws it).
2. **Variable-risk control (5.3.2)**, for the translation- and energy-averse contexts (eq. 5.17):
   offline local selection around the learned policy at κ = 0 and κ = 2 under the transformed
   cost (`reselect_run`, i.e. ``varisk reselect RUN --local --center final --radius R --kappa 0,2
   --weight ...``); then 5 episodes of κ = 2 RSSGD under the transformed cost starting from the
   offline κ = 2 selection (`configs/ubot_lift_<context>.yaml` with ``--from RUN:SEL:1``); the four
   policies (prior learned, offline κ = 0, offline κ = 2, after the 5 episodes) evaluated ``--repeats``
   times each under the transformed cost, stored as an evaluation of the continuation run (its
   `varisk report` is the Fig. 5.4 counterpart: ★ / ▲ mark a significantly lower mean / variance
   than the column before, Welch / F-test p < 0.05).

Prints, and with ``--readme`` writes into README.md between the ``<!-- table -->`` markers, the
per-seed tables and the summary.

    python experiments/ubot_heavy_lifting/run.py --seeds 0,1,2 --readme
"""

from __future__ import annotations

import argparse
import json
import math
import re
import time
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.config import load_config, parse, resolve
from varisk_cli.evaluation import f_test, welch_test
from varisk_cli.executors import SerialExecutor
from varisk_cli.offline import evaluate_thetas, final_rssgd_policy, reselect_run
from varisk_cli.runner import execute
from varisk_cli.store.lock import RunLock
from varisk_cli.store.run import RunStore, is_run
from varisk_cli.store.schema import LOCK

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
CONFIG = REPO / "configs" / "ubot_lift.yaml"
CONTEXTS = ("translation", "energy")
LABELS = ("prior learned", "offline κ=0", "offline κ=2", "after 5 κ=2 episodes")
#: neighbourhood of the offline selection (unit-scaled): the RSSGD critic's ε = 3.5σ, widened to
#: the 5th-nearest trial when fewer than the 5 trials Alg. 4 needs lie inside it
RADIUS = 3.5 * 0.075


def context_weights(ctx: str) -> dict[str, float]:
    cfg = load_config(REPO / "configs" / f"ubot_lift_{ctx}.yaml")
    return dict(cfg.cost.weights or {})


def learn(seed: int, out: Path, trials: int | None = None) -> Path:
    """The learning run of one seed (reused when it is already complete)."""
    over = [f"seed={seed}", f"name=ubot-lift-seed{seed}", f"output.dir={out}"]
    if trials is not None:
        over.append(f"algorithm.phases.0.trials={trials}")
    cfg = load_config(CONFIG, over)
    run_dir = out / cfg.name
    if not (is_run(run_dir) and RunStore.open(run_dir).attrs.get("status") == "complete"):
        execute(cfg, run_dir, force=is_run(run_dir))
    return run_dir


def _evaluate(store: RunStore, thetas: np.ndarray, labels: list[str], repeats: int) -> dict[str, Any]:
    with RunLock(store.dir / LOCK, command="experiments/ubot_heavy_lifting"):
        eid = evaluate_thetas(store, thetas, labels, repeats=repeats, executor=SerialExecutor())
    return store.evaluation(eid)


def fig52(run_dir: Path, repeats: int) -> dict[str, Any]:
    """Initial policy, policy after half the trials, learned policy: ``repeats`` rollouts each."""
    store = RunStore.open(run_dir)
    for eid in store.evaluation_ids():
        ev = store.evaluation(eid)
        if json.loads(ev["labels"])[0] == "initial" and int(ev["repeats"]) == repeats:
            return _summary(ev)
    h = store.history()
    half = len(h.info) // 2
    final = final_rssgd_policy(store)
    assert final is not None
    thetas = np.array([h.info[0]["center"], h.info[half]["center"], final], dtype=float)
    return _summary(_evaluate(store, thetas, ["initial", f"after {half}", f"after {len(h.info)}"], repeats))


def _summary(ev: dict[str, Any]) -> dict[str, Any]:
    costs = np.atleast_2d(np.asarray(ev["costs"], dtype=float))
    failed = np.atleast_2d(np.asarray(ev["failed"], dtype=bool))
    return {"labels": json.loads(ev["labels"]), "costs": costs.tolist(), "mean": costs.mean(axis=1).tolist(),
            "sd": costs.std(axis=1, ddof=1).tolist(), "failed": failed.sum(axis=1).tolist(),
            "theta": np.asarray(ev["theta"], dtype=float).tolist()}


def variable_risk(run_dir: Path, seed: int, ctx: str, out: Path, repeats: int, trials: int = 5) -> dict[str, Any]:
    """Offline κ = 0 / 2 selections, the κ = 2 continuation and the four-policy evaluation of one context."""
    store = RunStore.open(run_dir)
    weights = context_weights(ctx)
    label = f"{ctx}-averse"
    sid = next((s for s in store.selection_ids() if str(store.selection(s).get("label", "")) == label), None)
    final = final_rssgd_policy(store)
    assert final is not None
    if sid is None:  # the critic's ε, widened to the 5th-nearest trial where fewer lie inside
        sid = reselect_run(store, kappas=[0.0, 2.0], weights=weights, local=True, center=final, radius=RADIUS,
                           label=label, widen=True)
    sel = store.selection(sid)
    radius = float(sel["radius"])
    cfg = load_config(REPO / "configs" / f"ubot_lift_{ctx}.yaml",
                      [f"seed={seed}", f"name=ubot-lift-{ctx}-seed{seed}", f"output.dir={out}",
                       f"algorithm.phases.0.trials={trials}"])
    data = cfg.to_dict()
    data["algorithm"] = {**data["algorithm"], "start": f"{run_dir}:{sid}:1", "theta0": []}
    cont_cfg = resolve(parse(data))
    cont_dir = out / cont_cfg.name
    if not (is_run(cont_dir) and RunStore.open(cont_dir).attrs.get("status") == "complete"):
        execute(cont_cfg, cont_dir, force=is_run(cont_dir))
    cont = RunStore.open(cont_dir)
    after = final_rssgd_policy(cont)
    assert after is not None
    evs = [cont.evaluation(e) for e in cont.evaluation_ids()]
    ev = next((e for e in evs if json.loads(e["labels"]) == list(LABELS) and int(e["repeats"]) == repeats), None)
    if ev is None:
        thetas = np.array([final, *np.atleast_2d(sel["theta"]), after], dtype=float)
        ev = _evaluate(cont, thetas, list(LABELS), repeats)
    s = _summary(ev)
    costs = np.asarray(s["costs"])
    s["welch_p"] = [math.nan] + [welch_test(costs[i - 1], costs[i]).p_value for i in range(1, 4)]
    s["f_p"] = [math.nan] + [f_test(costs[i - 1], costs[i]).p_value for i in range(1, 4)]
    s["marks"] = [""] + [("★" if s["welch_p"][i] < 0.05 and s["mean"][i] < s["mean"][i - 1] else "")
                         + ("▲" if s["f_p"][i] < 0.05 and s["sd"][i] < s["sd"][i - 1] else "") for i in range(1, 4)]
    s.update(selection=sid, n_data=int(sel.get("n_data", 0)), radius=radius, pred_mean=np.asarray(sel["pred_mean"]).tolist(),
             pred_sd=np.asarray(sel["pred_sd"]).tolist(), continuation=str(cont_dir))
    return s


def neighbourhood(run_dir: Path, n: int) -> dict[str, Any]:
    """What RSSGD descends: the cost of θ + z, z ~ N(0, σ²I) in the unit box (σ the run's) (eq. 5.5: the update
    follows ∇E[Ĵ] over its own perturbations), for the initial and the learned policy.

    ``n`` perturbed rollouts each, the same draws of z and the same rollout seeds for both policies
    (common random numbers); a perturbed θ is clipped to the box as RSSGD's proposals are (the
    lifting spline has no other constraint). Returns per policy the fraction that fell and the
    mean and median cost under the run's weights.
    """
    from varisk_cli.factory import build_task, task_spec
    from varisk_cli.modelling import unit_box
    from varisk_cli.offline import stored_config
    from varisk_cli.tasks.base import total_cost

    store = RunStore.open(run_dir)
    cfg = stored_config(store)
    task = build_task(task_spec(cfg))
    box = unit_box(task.policy)
    weights = dict(cfg.cost.weights or {})
    sigma = float(cfg.to_dict()["algorithm"]["sigma"])
    h = store.history()
    final = final_rssgd_policy(store)
    assert final is not None
    z = np.random.default_rng([int(cfg.seed), 7]).standard_normal((n, task.policy.dim)) * sigma
    out: dict[str, Any] = {"n": n, "sigma": sigma}
    for label, center in (("initial", np.asarray(h.info[0]["center"], dtype=float)), ("learned", np.asarray(final))):
        thetas = box.from_unit(np.clip(box.to_unit(center) + z, 0.0, 1.0))
        rollouts = task.rollout_batch(thetas, [np.random.default_rng([int(cfg.seed), 8, i]) for i in range(n)])
        costs = np.array([total_cost(r.terms, weights) for r in rollouts])
        out[label] = {"fell": float(np.mean([r.failed for r in rollouts])), "mean": float(costs.mean()),
                      "median": float(np.median(costs))}
    return out


def learning_summary(run_dir: Path) -> dict[str, Any]:
    from varisk_cli.offline import stored_config

    store = RunStore.open(run_dir)
    h = store.history()
    hi = float(stored_config(store).to_dict()["algorithm"]["step_range"][1])
    steps = [(i["critic"], float(i["step"])) for i in h.info[1:]]
    local = [st for c, st in steps if c == "local"]
    return {"falls": int(np.sum(h.failed)), "trials": len(h.cost), "median_cost": float(np.median(h.cost)),
            "local_updates": len(local), "local_at_upper_clamp": sum(st >= hi - 1e-12 for st in local),
            "global_updates": sum(c == "global" for c, _ in steps),
            "last10_median": float(np.median(h.cost[-10:])), "first10_median": float(np.median(h.cost[:10]))}


def fmt(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.3g}"


def tables(results: dict[int, dict[str, Any]]) -> str:
    lines = ["Learning (5.3.1) and Fig. 5.2 counterpart (costs under eq. 5.16, mean ± sd over the evaluation "
             "rollouts, falls in brackets):", "",
             "| seed | falls in learning | updates: local critic (η/r̃ at its upper clamp) / global baseline "
             "| largest policy move (unit box; after trial, its cost) | initial | after 15 | after 30 |",
             "|---|---|---|---|---|---|---|"]
    for seed, r in results.items():
        f = r["fig52"]
        cells = [f"{m:.3g} ± {s:.2g} ({n}/{len(c)})" for m, s, n, c in zip(f["mean"], f["sd"], f["failed"], f["costs"], strict=True)]
        st = r["learning"]["largest_step"]
        move = (f"{st['move']:.2f} (median {st['median_move']:.2f}) after trial {st['after_trial']}, "
                f"{'a fall, ' if st['fell'] else ''}Ĵ = {st['cost']:.3g} vs J̃ = {st['j_tilde']:.3g}, η/r̃ = {st['step']:.2g}")
        lr = r["learning"]
        upd = f"{lr['local_updates']} ({lr['local_at_upper_clamp']}) / {lr['global_updates']}"
        lines.append(f"| {seed} | {lr['falls']}/{lr['trials']} | {upd} | {move} | " + " | ".join(cells) + " |")
    nb = {seed: r["neighbourhood"] for seed, r in results.items() if "neighbourhood" in r}
    if nb:
        n = next(iter(nb.values()))["n"]
        lines += ["", f"What RSSGD descends (eq. 5.5): {n} rollouts each of θ + z, z ~ N(0, σ²I), σ = {next(iter(nb.values()))['sigma']:g} in the unit box, "
                  "around the initial and the learned policy (the same z and seeds for both): fraction fallen, "
                  "mean (median) cost under eq. 5.16:", "",
                  "| seed | initial: fell | initial: cost | learned: fell | learned: cost |", "|---|---|---|---|---|"]
        for seed, v in nb.items():
            a, b = v["initial"], v["learned"]
            lines.append(f"| {seed} | {a['fell']:.2f} | {a['mean']:.3g} ({a['median']:.3g}) | {b['fell']:.2f} | "
                         f"{b['mean']:.3g} ({b['median']:.3g}) |")
    for ctx in CONTEXTS:
        lines += ["", f"{ctx.capitalize()}-averse context: offline selections within unit radius "
                  + ", ".join(f"{r[ctx]['radius']:.3g} ({r[ctx]['n_data']} trials, seed {seed})" for seed, r in results.items())]
        lines += ["", f"{ctx.capitalize()}-averse context (transformed cost, eq. 5.17; ★/▲: significantly lower "
                  "mean/variance than the column before, Welch/F p < 0.05; p-values against the column before):", "",
                  "| seed | " + " | ".join(LABELS) + " |", "|---|---|---|---|---|"]
        for seed, r in results.items():
            s = r[ctx]
            cells = []
            for i in range(4):
                c = f"{s['mean'][i]:.3g} ± {s['sd'][i]:.2g} ({s['failed'][i]}/{len(s['costs'][i])})"
                if i:
                    c += f" {s['marks'][i]} p={fmt(s['welch_p'][i])}/{fmt(s['f_p'][i])}"
                cells.append(c)
            lines.append(f"| {seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def claims(results: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """Per thesis claim, in how many seeds it held."""
    out: dict[str, Any] = {"seeds": len(results)}
    out["reliable_after_30"] = sum(r["fig52"]["failed"][-1] == 0 for r in results.values())
    out["learning_lowered_cost"] = sum(r["fig52"]["mean"][-1] < r["fig52"]["mean"][0] for r in results.values())
    out["learning_lowered_perturbed_cost"] = sum(r["neighbourhood"]["learned"]["mean"] < r["neighbourhood"]["initial"]["mean"]
                                                 for r in results.values() if "neighbourhood" in r)
    for ctx in CONTEXTS:
        rows = [r[ctx] for r in results.values()]
        out[ctx] = {
            "offline_k0_lower_mean": sum(s["mean"][1] < s["mean"][0] for s in rows),
            "offline_k0_lower_mean_significant": sum("★" in s["marks"][1] for s in rows),
            "k2_lower_variance_than_k0_significant": sum("▲" in s["marks"][2] for s in rows),
            "continuation_lower_mean": sum(s["mean"][3] < s["mean"][2] for s in rows),
            "continuation_lower_mean_significant": sum("★" in s["marks"][3] for s in rows),
        }
    return out


def diagnose(seeds: int = 4) -> dict[str, Any]:
    """What the simulated robot can lift, measured on the task as configured (README, "why")."""
    import dataclasses

    from varisk_cli.factory import build_task, task_spec
    from varisk_cli.policies.lift_spline import LiftSpline
    from varisk_cli.sim.lift import simulate_lift
    from varisk_cli.sim.lift_arms import LiftArms
    from varisk_cli.sim.lqr import design_lqr_upright

    task = build_task(task_spec(load_config(CONFIG)))
    pol = task.policy
    assert isinstance(pol, LiftSpline)
    p = task.sim_params
    out: dict[str, Any] = {"goal_height": task.goal_height, "shoulder_height": None, "lqr_gain": design_lqr_upright(p).K.tolist()}
    import mujoco

    from varisk_cli.sim.lift import hanging_qpos, lift_model

    m = lift_model(p, task.bottle)
    d = mujoco.MjData(m)
    d.qpos[:] = hanging_qpos(m, p)
    mujoco.mj_forward(m, d)
    out["shoulder_height"] = float(d.body("r_upper_arm").xpos[2])
    out["arm_length"] = p.upper_arm_length + p.forearm_length
    rngs = [np.random.default_rng(i) for i in range(seeds)]
    line = []
    for seg in (0.15, 0.25, 0.4, 0.7):
        w1, w2 = pol.start + (pol.end - pol.start) / 3, pol.start + 2 * (pol.end - pol.start) / 3
        th = np.tile([*w1, *w2, seg, seg, seg], (seeds, 1))
        res = task.simulate(th, rngs)
        line.append({"total_s": 3 * seg, "reached": int(res.reached.sum()), "fell": int(res.failed.sum()), "n": seeds})
    out["straight_line"] = line
    th0 = np.asarray(load_config(CONFIG).to_dict()["algorithm"]["theta0"], dtype=float)
    res = task.simulate(np.tile(th0, (20, 1)), [np.random.default_rng(100 + i) for i in range(20)])
    out["initial_policy"] = {"reached": int(res.reached.sum()), "fell": int(res.failed.sum()), "n": 20}
    sample = pol.sample(np.random.default_rng(1), 200)
    res = task.simulate(sample, [np.random.default_rng(200 + i) for i in range(200)])
    out["uniform_200"] = {"reached": int(res.reached.sum()), "fell": int(res.failed.sum())}
    # hold the bottle just lifted (shoulder +0.3 rad) for 30 s without noise: the balance point it needs
    quiet = dataclasses.replace(p, sway_amplitude=0.0, pitch_noise=0.0, gyro_noise=0.0, accel_noise=0.0)
    hold = LiftSpline(dict(LiftSpline.default_bounds), start_shoulder=float(pol.start[0]), start_elbow=float(pol.start[1]),
                      end_shoulder=float(pol.start[0]) + 0.3, end_elbow=float(pol.start[1]))
    s, e = hold.start, hold.end
    th = np.array([[*(s + (e - s) / 3), *(s + 2 * (e - s) / 3), 0.5, 0.5, 0.5]])
    r = simulate_lift(quiet, task.bottle, LiftArms(th, quiet, hold), [np.random.default_rng(0)], 30.0, goal_height=9.0)
    # does the slosh matter? the initial policy with water, the detergent, and an overdamped liquid
    from varisk_cli.tasks.base import total_cost

    weights = dict(load_config(CONFIG).cost.weights or {})
    slosh = []
    for nu in (1.0e-6, task.bottle.kinematic_viscosity, 1.0):
        b = dataclasses.replace(task.bottle, kinematic_viscosity=nu)
        rr = simulate_lift(p, b, LiftArms(np.tile(th0, (20, 1)), p, pol), [np.random.default_rng(100 + i) for i in range(20)],
                           task.params.horizon, goal_height=task.goal_height)
        costs = [total_cost(task.episode(rr, i).terms, weights) for i in range(20)]  # terms need only the goal
        slosh.append({"viscosity": nu, "damping_ratio": b.damping_ratio, "reached": int(rr.reached.sum()),
                      "fell": int(rr.failed.sum()), "mean_cost": float(np.mean(costs)), "sd_cost": float(np.std(costs, ddof=1)),
                      "mean_end_time": float(np.mean(rr.end_time))})
    out["slosh"] = slosh
    out["initial_cost_terms"] = cost_shares(task, th0, weights, 20)
    out["hold_poses"] = hold_poses(task)
    out["straight_line_start"] = straight_line_start(seeds=(0, 1, 2))
    out["held_lift"] = {"pitch_last5s": float(np.mean(r.pitch[0][-500:])), "wheel_x_last5s": float(np.mean(r.wheel_x[0][-500:])),
                        "bottle_height": float(np.mean(r.bottle[0][-500:, 2]))}
    return out


def cost_shares(task: Any, theta: np.ndarray, weights: dict[str, float], n: int) -> dict[str, float]:
    """Mean weighted cost terms (w·term, eq. 5.16) of ``n`` rollouts of ``theta``, and the mean end time."""
    res = task.simulate(np.tile(theta, (n, 1)), [np.random.default_rng(100 + i) for i in range(n)])
    eps = [task.episode(res, i) for i in range(n)]
    out = {k: float(np.mean([w * e.terms[k] for e in eps])) for k, w in weights.items()}
    out["end_time"] = float(np.mean(res.end_time))
    return out


def hold_poses(task: Any, move: float = 3.0, hold: float = 17.0) -> list[dict[str, Any]]:
    """Move the bottle slowly (``move`` s) from the start pose to each of the lift's poses and hold it
    there, noise-free (`varisk_cli.sim.lift_hold.held_poses`): does the fixed LQR keep the robot up?"""
    from varisk_cli.sim.lift_hold import held_poses

    return held_poses(task.sim_params, task.bottle, start=tuple(task.policy.start), move=move, hold=hold,
                      settle=task.params.settle)


def straight_line_start(seeds: tuple[int, ...], trials: int = 30) -> list[dict[str, Any]]:
    """RSSGD (configs/ubot_lift.yaml) from the straight joint-space line at 0.3 s per segment, the
    shortest smooth motion to the goal pose one would write down without simulating: falls in
    learning and in the last 10 trials."""
    import tempfile

    from varisk_cli.policies.lift_spline import LiftSpline

    pol = LiftSpline(dict(LiftSpline.default_bounds))
    s, e = pol.start, pol.end
    th = [*(s + (e - s) / 3), *(s + 2 * (e - s) / 3), 0.3, 0.3, 0.3]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            cfg = load_config(CONFIG, [f"seed={seed}", f"name=line{seed}", f"output.dir={tmp}",
                                       f"algorithm.phases.0.trials={trials}",
                                       "algorithm.theta0=[" + ",".join(f"{v:.6g}" for v in th) + "]"])
            execute(cfg, Path(tmp) / cfg.name)
            h = RunStore.open(Path(tmp) / cfg.name).history()
            rows.append({"seed": seed, "theta0": [float(v) for v in th], "falls": int(h.failed.sum()),
                         "falls_last10": int(h.failed[-10:].sum()), "trials": len(h.cost)})
    return rows


def largest_step(run_dir: Path) -> dict[str, Any]:
    """The largest move of RSSGD's policy between two trials (unit-scaled) and the trial before it."""
    from varisk_cli.factory import make_policy
    from varisk_cli.modelling import unit_box
    from varisk_cli.offline import stored_config

    store = RunStore.open(run_dir)
    box = unit_box(make_policy(stored_config(store).to_dict()["policy"]))
    h = store.history()
    cent = box.to_unit(np.array([i["center"] for i in h.info], dtype=float))
    moves = np.linalg.norm(np.diff(cent, axis=0), axis=1)
    k = int(np.argmax(moves))
    return {"move": float(moves[k]), "after_trial": k, "cost": float(h.cost[k]), "fell": bool(h.failed[k]),
            "step": float(h.info[k + 1]["step"]), "j_tilde": float(h.info[k + 1]["j_tilde"]),
            "median_move": float(np.median(moves))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--out", type=Path, default=REPO / "results" / "ubot-heavy-lifting")
    ap.add_argument("--repeats", type=int, default=5, help="evaluation rollouts per policy (thesis: 5)")
    ap.add_argument("--fig52", type=int, default=10, help="rollouts per policy of the Fig. 5.2 counterpart (thesis: 10)")
    ap.add_argument("--perturbed", type=int, default=60,
                    help="rollouts of θ + z around the initial and the learned policy (what RSSGD descends)")
    ap.add_argument("--readme", action="store_true", help="write the tables into README.md")
    ap.add_argument("--diagnose", action="store_true", help="only measure what the simulated robot can lift")
    args = ap.parse_args()
    if args.diagnose:
        print(json.dumps(diagnose(), indent=1))
        return
    seeds = [int(s) for s in args.seeds.split(",")]
    started = time.time()
    results: dict[int, dict[str, Any]] = {}
    for seed in seeds:
        run_dir = learn(seed, args.out)
        results[seed] = {"learning": learning_summary(run_dir) | {"largest_step": largest_step(run_dir)},
                         "fig52": fig52(run_dir, args.fig52), "neighbourhood": neighbourhood(run_dir, args.perturbed)}
        for ctx in CONTEXTS:
            results[seed][ctx] = variable_risk(run_dir, seed, ctx, args.out, args.repeats)
        print(f"seed {seed} done ({time.time() - started:.0f} s)", flush=True)
    text = tables(results)
    summary = claims(results)
    print(text)
    print(json.dumps(summary, indent=1))
    (args.out / "results.json").write_text(json.dumps({"results": results, "claims": summary}, indent=1, default=float))
    if args.readme:
        readme = HERE / "README.md"
        body = readme.read_text()
        block = f"<!-- table -->\n{text}\n\nClaims held in (of {len(seeds)} seeds): `{json.dumps(summary)}`\n<!-- /table -->"
        readme.write_text(re.sub(r"<!-- table -->.*<!-- /table -->", lambda _: block, body, flags=re.S))


if __name__ == "__main__":
    main()
