"""Risk-seeking selection on two equal-mean basins, one quiet and one noisy (issue 28).

Task: `two_basins.cost` (a user python function: quiet basin sd 0.02, noisy basin sd 0.3, equal
mean ≈ 0, corners ≈ 1), run through `configs/user_template.yaml` with overrides. For each phase
set (``--phases``, names of `PHASE_SETS`) and seed: VBO's trials, then on the run's final VHGP
(all trials): trials per basin, the fitted noise sd √E[e^g] (eq. 4.10 without c*²) and mean at
each basin's centre against the truth, and the CB(κ = +2 / −2) picks (`selection.reselect`, 25
starts, spreads ``--spreads``) with their basin and true CB = E + κ·sd.

    python experiments/risk_seeking/run.py --seeds 3 --phases ei,thesis --out /tmp/risk_seeking
    python experiments/risk_seeking/run.py --seeds 10 --phases template --dim 4 --trials 80 --out ...

``--shift dx,dy`` moves both basins, ``--dim`` adds parameters (`two_basins`), ``--trials`` scales
the template's phases.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np

from varisk_cli.config import load_config
from varisk_cli.factory import make_policy
from varisk_cli.modelling import unit_box
from varisk_cli.offline import model_settings
from varisk_cli.runner import execute
from varisk_cli.seeding import selection_rng
from varisk_cli.selection import refit_or_rebuild, reselect
from varisk_cli.store.run import RunStore

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # the task function is imported by path `experiments.risk_seeking.two_basins`
    sys.path.insert(0, str(ROOT))
TEMPLATE = ROOT / "configs" / "user_template.yaml"
FUNCTION = "experiments.risk_seeking.two_basins:cost"
KAPPAS = (2.0, -2.0)
R20 = "{criterion: random, trials: 20}"
#: Phase sets compared (50 trials each).
PHASE_SETS = {
    "ei": f"[{R20}, {{criterion: ei, trials: 30, xi: 1.0, epsilon: 0.2}}]",
    "thesis": f"[{R20}, {{criterion: ei, trials: 15, xi: 1.0, epsilon: 0.2}}, {{criterion: rcb, trials: 15, kappa_sd: 1.0}}]",
    "template": "",
    "vrts": f"[{R20}, {{criterion: vrts, trials: 30}}]",
    "ei+vrts": f"[{R20}, {{criterion: ei, trials: 10, xi: 1.0, epsilon: 0.2}}, {{criterion: vrts, trials: 20}}]",
    "ei+vrts+info": (f"[{R20}, {{criterion: ei, trials: 10, xi: 1.0, epsilon: 0.2}}, {{criterion: vrts, trials: 15}}, "
                     "{criterion: noise_info, trials: 5}]"),
    "ei+vrts+rep": (f"[{R20}, {{criterion: ei, trials: 10, xi: 1.0, epsilon: 0.2}}, {{criterion: vrts, trials: 15}}, "
                    "{criterion: replicate, trials: 5}]"),
}
#: A phase set name ending in /sg also sets the noise GP's amplitude prior log σ_g ~ N(0, 0.5²)
#: (the template's model); without it the VHGP's default N(0, 3²).
SG = "algorithm.model={kind: vhgp, restarts: 10, log_sg_prior: [0.0, 0.5]}"
DEFAULT_MODEL = "algorithm.model={kind: vhgp, restarts: 10}"


def two_basins() -> Any:
    from experiments.risk_seeking import two_basins as tb

    return tb


NAMES = ("x", "y", "z", "w", "v", "u")


def run_seed(phases: str, seed: int, out: Path, spreads: tuple[str, ...], shift: tuple[float, float],
             extra: tuple[str, ...] = (), dim: int = 2) -> dict[str, Any]:
    """One VBO run of phase set ``phases`` into out/phases/seed_k and its measurements (module docstring);
    ``extra``: overrides applied last (the smoke test's tiny budget)."""
    tb = two_basins()
    bounds = ", ".join(f"{n}: [0, 1]" for n in NAMES[:dim])
    overrides = [f"task.params.function={FUNCTION}", f"policy.bounds={{{bounds}}}", f"seed={seed}",
                 "evaluation.kappas=[]", "evaluation.repeats=0", f"task.params.kwargs={{shift: {list(shift)}}}",
                 f"name=tb-{phases.replace('+', '_').replace('/', '-')}-{seed}"]
    base, _, model = phases.partition("/")
    if PHASE_SETS[base]:
        overrides += [f"algorithm.phases={PHASE_SETS[base]}", SG if model == "sg" else DEFAULT_MODEL]
    overrides += list(extra)
    cfg = load_config(TEMPLATE, overrides)
    run_dir = out / phases.replace("/", "-") / f"seed_{seed}"
    t0 = time.time()
    try:
        execute(cfg, run_dir, force=run_dir.exists())
    except Exception as err:  # reported, the study goes on
        return {"phases": phases, "seed": seed, "error": f"{type(err).__name__}: {err}"}
    run_s = time.time() - t0
    store = RunStore.open(run_dir)
    hist = store.history()
    policy = make_policy(cfg.to_dict()["policy"])
    settings = model_settings(cfg)
    snap = store.latest_snapshot()
    snapshot = snap[1] if snap is not None else None
    model = refit_or_rebuild(hist, policy, settings, snapshot, rng=selection_rng(seed, 0))
    centres = np.array(tb._centres(shift, dim))
    m = model.moments(unit_box(policy).to_unit(centres))
    noise_sd = np.sqrt(np.exp(m.mu + 0.5 * m.s2))
    true_mean, true_sd = tb.truth(centres, shift)
    labels = tb.basin(hist.theta, shift)
    row: dict[str, Any] = {
        "phases": phases, "seed": seed, "dim": dim, "run_s": run_s,
        "trials": {b: int(np.sum(labels == b)) for b in ("quiet", "noisy", "other")},
        "noise_sd": {"quiet": float(noise_sd[0]), "noisy": float(noise_sd[1])},
        "true_sd": {"quiet": float(true_sd[0]), "noisy": float(true_sd[1])},
        "mean": {"quiet": float(m.a[0]), "noisy": float(m.a[1])},
        "true_mean": {"quiet": float(true_mean[0]), "noisy": float(true_mean[1])},
        "picks": {},
    }
    for sp in spreads:
        sels = reselect(hist, policy, model_settings=settings, snapshot=snapshot, kappas=list(KAPPAS),
                        rng=selection_rng(seed, 1), starts=25, spread=sp)
        picks = []
        for s in sels:
            tm, ts = tb.truth(s.theta[None], shift)
            picks.append({"kappa": s.kappa, "theta": s.theta.tolist(), "basin": str(tb.basin(s.theta[None], shift)[0]),
                          "pred_mean": s.pred_mean, "pred_sd": s.pred_sd,
                          "true_cb": float(tm[0] + s.kappa * ts[0])})
        row["picks"][sp] = picks
    row["seconds"] = time.time() - t0
    return row


def template_budget(trials: int) -> tuple[str, ...]:
    """Overrides scaling the template's four phases (20/10/15/5 of 50) to ``trials`` in all."""
    n = [round(trials * f) for f in (0.4, 0.2, 0.3)]
    n.append(trials - sum(n))
    return tuple(f"algorithm.phases.{i}.trials={k}" for i, k in enumerate(n))


def _job(args: tuple[str, int, str, tuple[str, ...], tuple[float, float], int, int]) -> dict[str, Any]:
    phases, seed, out, spreads, shift, dim, trials = args
    extra = template_budget(trials) if trials and phases == "template" else ()
    return run_seed(phases, seed, Path(out), spreads, shift, extra, dim)


def format_rows(rows: list[dict[str, Any]], spreads: tuple[str, ...]) -> str:
    lines = ["| phases | seed | trials quiet / noisy / other | noise sd quiet (true 0.02) | noise sd noisy (true 0.3) "
             "| mean noisy (true 0) | " + " | ".join(f"κ=+2 / κ=−2 pick ({sp}): basin, true CB" for sp in spreads) + " |",
             "|---|---|---|---|---|---|" + "---|" * len(spreads)]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['phases']} | {r['seed']} | failed: {r['error']} |")
            continue
        t = r["trials"]
        cells = []
        for sp in spreads:
            p = r["picks"][sp]
            cells.append(" / ".join(f"{q['basin']} {q['true_cb']:.2f}" for q in p))
        lines.append(f"| {r['phases']} | {r['seed']} | {t['quiet']} / {t['noisy']} / {t['other']} | "
                     f"{r['noise_sd']['quiet']:.3f} | {r['noise_sd']['noisy']:.3f} | {r['mean']['noisy']:.2f} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary(rows: list[dict[str, Any]], spreads: tuple[str, ...]) -> str:
    """Per phase set: seeds whose κ = −2 pick is in the noisy basin, κ = +2 in the quiet one."""
    lines = ["| phases | runs | median trials noisy | median noise sd noisy | noise sd noisy > 5× quiet | "
             + " | ".join(f"κ=+2 quiet ({sp}) | κ=−2 noisy ({sp}) | median true CB(−2) ({sp})" for sp in spreads) + " |",
             "|---|---|---|---|---|" + "---|---|---|" * len(spreads)]
    for ph in dict.fromkeys(r["phases"] for r in rows):
        ok = [r for r in rows if r["phases"] == ph and "error" not in r]
        if not ok:
            continue
        cells = []
        for sp in spreads:
            plus = sum(r["picks"][sp][0]["basin"] == "quiet" for r in ok)
            minus = sum(r["picks"][sp][1]["basin"] == "noisy" for r in ok)
            cb = float(np.median([r["picks"][sp][1]["true_cb"] for r in ok]))
            cells.append(f"{plus}/{len(ok)} | {minus}/{len(ok)} | {cb:.3f}")
        sep = sum(r["noise_sd"]["noisy"] > 5 * r["noise_sd"]["quiet"] for r in ok)
        lines.append(f"| {ph} | {len(ok)} | {np.median([r['trials']['noisy'] for r in ok]):.0f} | "
                     f"{np.median([r['noise_sd']['noisy'] for r in ok]):.3f} | {sep}/{len(ok)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(seeds: int, phases: list[str], out: Path, workers: int, spreads: tuple[str, ...],
         shift: tuple[float, float], first_seed: int, dim: int = 2, trials: int = 0) -> None:
    t0 = time.time()
    jobs = [(ph, s, str(out), spreads, shift, dim, trials) for ph in phases
            for s in range(first_seed, first_seed + seeds)]
    if workers <= 1:
        rows = [_job(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            rows = list(pool.map(_job, jobs))
    print(format_rows(rows, spreads))
    print()
    print(summary(rows, spreads))
    print(f"\n{len(rows)} runs, D = {dim}, shift {list(shift)}, {workers} workers: {time.time() - t0:.0f} s wall")
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps({"shift": list(shift), "dim": dim, "rows": rows}, indent=1))
    print(f"raw numbers: {out / 'results.json'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--phases", default="ei,thesis", help=f"comma-separated names of {list(PHASE_SETS)}")
    ap.add_argument("--spreads", default="total,supported")
    ap.add_argument("--shift", default="0,0", help="dx,dy moving both basins (a task the method was not tuned on)")
    ap.add_argument("--dim", type=int, default=2, help="policy parameters (2-6); extra centre coordinates 0.5")
    ap.add_argument("--trials", type=int, default=0, help="the template's budget, its phases scaled (0: its 50)")
    ap.add_argument("--out", type=Path, default=Path("results/risk_seeking"))
    ap.add_argument("--workers", type=int, default=1)
    a = ap.parse_args()
    names = [p.strip() for p in a.phases.split(",") if p.strip()]
    if any(p.partition("/")[0] not in PHASE_SETS or p.partition("/")[2] not in ("", "sg") for p in names):
        ap.error(f"--phases: choose from {list(PHASE_SETS)}")
    dx, dy = (float(v) for v in a.shift.split(","))
    main(a.seeds, names, a.out, a.workers, tuple(a.spreads.split(",")), (dx, dy), a.first_seed, a.dim, a.trials)
