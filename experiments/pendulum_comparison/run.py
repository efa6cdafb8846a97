"""Algorithm comparison on the noisy pendulum (thesis 4.4.2 task): regret of CB(κ) selections.

Every algorithm gets N = 40 rollouts per seed (`configs/pendulum_{vbo,bo,rssgd,cmaes,mvbo,random}.yaml`).
From each run's data θ*(κ) = argmin CB(θ, κ) = E_q[Ĵ] + κ·s (eq. 4.41) for κ ∈ {-2, 0, 2}
(`varisk_cli.selection.reselect`, 25 starts), on:

* the run's own model where it has one that CB can use: VBO's VHGP, BO's GP, RSSGD's critic
  kind (a VHGP, here fitted on all 40 trials rather than its local ε-ball);
* the default VHGP (`varisk_cli.offline.DEFAULT_MODEL`) for CMA-ES and random search (no model)
  and for MV-BO, whose model (GPs on replicate means and log variances) is not a cost model of
  single rollouts; the row ``mvbo-own`` instead picks, among MV-BO's evaluated θ, the one
  minimising μ_f + κ·exp(μ_h / 2) of its own two GPs.

The score is the TRUE CB(θ*, κ) = E[J] + κ·sd[J] from the task's `truth` (100 equal-probability
τ_max quantiles, no interpolation), and the regret is that minus the truth optimum of CB(κ)
(`experiments/pendulum/run.py:truth_reference`: 41 × 41 truth grid + Nelder–Mead).

    python experiments/pendulum_comparison/run.py --seeds 10 --out /tmp/pendulum_comparison \
        [--reference /tmp/pendulum/reference.json]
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

from varisk_cli.config import load_config
from varisk_cli.criteria import SPREADS
from varisk_cli.factory import build_task, make_algorithm, make_policy, task_spec
from varisk_cli.offline import DEFAULT_MODEL, model_settings
from varisk_cli.runner import execute
from varisk_cli.seeding import selection_rng
from varisk_cli.selection import reselect
from varisk_cli.store.run import RunStore

ROOT = Path(__file__).resolve().parents[2]
ALGORITHMS = ("vbo", "bo", "rssgd", "cmaes", "mvbo", "random")
#: Algorithms selected on the default VHGP rather than on the model their config names.
VHGP_SELECTED = ("cmaes", "mvbo", "random")
KAPPAS = (-2.0, 0.0, 2.0)


def pendulum_study() -> ModuleType:
    """experiments/pendulum/run.py as a module (its `truth_reference`)."""
    spec = importlib.util.spec_from_file_location("pendulum_study", ROOT / "experiments" / "pendulum" / "run.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def selection_model(algorithm: str, cfg: Any) -> dict[str, Any]:
    """The model θ*(κ) is selected on (see the module docstring)."""
    return dict(DEFAULT_MODEL) if algorithm in VHGP_SELECTED else model_settings(cfg)


def select_cb(store: RunStore, cfg: Any, model: dict[str, Any], kappas: tuple[float, ...], seed: int,
              spread: str = "total") -> np.ndarray:
    """θ*(κ) by CB on ``model`` fitted to all trials, shape (len(kappas), D).

    The stored end-of-run snapshot is reused only when it is of the same kind: `reselect` rebuilds
    any snapshot fitted on the same data, whatever model was asked for.
    """
    snap = store.latest_snapshot()
    snapshot = snap[1] if snap is not None and str(snap[1].get("kind", "")) == model["kind"] else None
    policy = make_policy(cfg.to_dict()["policy"])
    sels = reselect(store.history(), policy, model_settings=model, snapshot=snapshot, kappas=list(kappas),
                    rng=selection_rng(seed, 0), starts=25, spread=spread)
    return np.array([s.theta for s in sels])


def select_mvbo_own(store: RunStore, cfg: Any, kappas: tuple[float, ...], seed: int) -> np.ndarray:
    """MV-BO's own pick per κ: the evaluated θ minimising μ_f + κ·exp(μ_h / 2), shape (len(kappas), D)."""
    alg = make_algorithm(cfg, make_policy(cfg.to_dict()["policy"]))
    fitted = alg.fit(store.history(), selection_rng(seed, 1))
    assert fitted is not None
    f, h, X, _ = fitted
    mean, sd = f.moments(X).a, np.exp(0.5 * h.moments(X).a)
    return np.array([alg.box.from_unit(X[int(np.argmin(mean + k * sd))]) for k in kappas])


def row_name(algorithm: str, spread: str) -> str:
    """Table row of an algorithm's CB picks under a spread rule ("vbo", "vbo/noise", ...)."""
    return algorithm if spread == "total" else f"{algorithm}/{spread}"


def run_seed(algorithm: str, seed: int, out: Path, overrides: tuple[str, ...] = (),
             spreads: tuple[str, ...] = ("total",)) -> list[dict[str, Any]]:
    """One run into out/algorithm/seed_k; rows (one per selection rule) with θ*, true mean/sd/CB per κ."""
    cfg = load_config(ROOT / "configs" / f"pendulum_{algorithm}.yaml",
                      [f"seed={seed}", "evaluation.kappas=[]", "evaluation.repeats=0", *overrides])
    run_dir = out / algorithm / f"seed_{seed}"
    t0 = time.time()
    try:
        execute(cfg, run_dir, force=run_dir.exists())
        run_s = time.time() - t0
        store = RunStore.open(run_dir)
        model = selection_model(algorithm, cfg)
        picks = {row_name(algorithm, sp): (select_cb(store, cfg, model, KAPPAS, seed, sp), model["kind"])
                 for sp in spreads}
        if algorithm == "mvbo":
            picks["mvbo-own"] = (select_mvbo_own(store, cfg, KAPPAS, seed), "mvbo GPs, evaluated θ")
    except Exception as err:  # a library failure must not end the study; it is reported
        return [{"algorithm": algorithm, "seed": seed, "error": f"{type(err).__name__}: {err}"}]
    task = build_task(task_spec(cfg))
    rows = []
    for name, (thetas, kind) in picks.items():
        mean, sd = task.truth(thetas)
        rows.append({"algorithm": name, "seed": seed, "model": kind, "run_s": run_s, "seconds": time.time() - t0,
                     "kappa": list(KAPPAS), "theta": thetas.tolist(), "true_mean": mean.tolist(),
                     "true_sd": sd.tolist(), "true_cb": (mean + np.array(KAPPAS) * sd).tolist()})
    return rows


def _job(args: tuple[str, int, str, tuple[str, ...], tuple[str, ...]]) -> list[dict[str, Any]]:
    algorithm, seed, out, overrides, spreads = args
    return run_seed(algorithm, seed, Path(out), overrides, spreads)


def run_study(seeds: int, out: Path, *, workers: int = 2, algorithms: tuple[str, ...] = ALGORITHMS,
              overrides: tuple[str, ...] = (), spreads: tuple[str, ...] = ("total",)) -> list[dict[str, Any]]:
    """Every algorithm on seeds 0..seeds-1; a seed whose run raised is reported and replaced by the
    next unused seed of that algorithm (at most 2·seeds tried per algorithm)."""
    rows: list[dict[str, Any]] = []
    tried = dict.fromkeys(algorithms, 0)
    todo = [(a, s) for a in algorithms for s in range(seeds)]
    while todo:
        jobs = [(a, s, str(out), overrides, spreads) for a, s in todo]
        for a, s in todo:
            tried[a] = max(tried[a], s + 1)
        if workers <= 1:
            results = [_job(j) for j in jobs]
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                results = list(pool.map(_job, jobs))
        todo = []
        for res in results:
            rows += res
            if "error" in res[0] and tried[res[0]["algorithm"]] < 2 * seeds:
                a = res[0]["algorithm"]
                todo.append((a, tried[a]))
                tried[a] += 1
    return sorted(rows, key=lambda r: (r["algorithm"], r["seed"]))


def regrets(rows: list[dict[str, Any]], reference: dict[str, Any]) -> dict[str, dict[str, list[float]]]:
    """``algorithm -> κ -> [true CB(θ*) − truth optimum of CB(κ)]`` over the successful runs."""
    out: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        if "error" in r:
            continue
        d = out.setdefault(r["algorithm"], {})
        for k, cb in zip(r["kappa"], r["true_cb"], strict=True):
            d.setdefault(f"{k:g}", []).append(float(cb - reference["kappa"][f"{k:g}"]["cb"]))
    return out


def summarize(reg: dict[str, dict[str, list[float]]]) -> dict[str, dict[str, dict[str, float]]]:
    return {a: {k: {"n": len(v), "median": float(np.median(v)), "q25": float(np.percentile(v, 25)),
                    "q75": float(np.percentile(v, 75))} for k, v in d.items()} for a, d in reg.items()}


def format_table(summary: dict[str, dict[str, dict[str, float]]], reference: dict[str, Any]) -> str:
    """Markdown: algorithm × κ → median [25 %, 75 %] regret of the true CB(κ)."""
    ks = [f"{k:g}" for k in KAPPAS]
    ref = " · ".join(f"κ={k}: {reference['kappa'][k]['cb']:.4f}" for k in ks)
    lines = [f"Regret of the true CB(κ) at θ*(κ), median [25 %, 75 %] (truth optimum CB {ref})", "",
             "| algorithm | runs | " + " | ".join(f"κ = {k}" for k in ks) + " |",
             "|---|---|" + "---|" * len(ks)]
    names = [n for a in ALGORITHMS for n in (*(row_name(a, sp) for sp in SPREADS), *(("mvbo-own",) if a == "mvbo" else ()))]
    order = [a for a in names if a in summary]
    for a in order:
        cells = [f"{summary[a][k]['median']:.4f} [{summary[a][k]['q25']:.4f}, {summary[a][k]['q75']:.4f}]" for k in ks]
        lines.append(f"| {a} | {summary[a][ks[0]]['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def near_optimal(reg: dict[str, dict[str, list[float]]], kappa: str = "-2", tol: float = 0.005) -> dict[str, int]:
    """Per row: how many runs' θ*(κ) have a true CB(κ) regret ≤ ``tol`` (for κ = −2 that is the
    two-swing region around θ ≈ [0, 1]: every other policy is ≥ 0.009 above the optimum)."""
    return {a: sum(v <= tol for v in d[kappa]) for a, d in reg.items()}


def main(seeds: int, out: Path, workers: int, reference_json: Path | None,
         spreads: tuple[str, ...] = SPREADS) -> None:
    t0 = time.time()
    if reference_json is not None:
        reference = json.loads(reference_json.read_text())["truth"]
        print(f"truth reference read from {reference_json}")
    else:
        study = pendulum_study()
        reference = study.truth_reference(task_spec(load_config(ROOT / "configs" / "pendulum_vbo.yaml")))
        print(f"truth reference computed: {time.time() - t0:.0f} s")
    t1 = time.time()
    rows = run_study(seeds, out, workers=workers, spreads=spreads)
    wall = time.time() - t1
    reg = regrets(rows, reference)
    summary = summarize(reg)
    print(format_table(summary, reference))
    near = near_optimal(reg)
    print("\nruns whose κ = -2 pick is within 0.005 of the truth optimum of CB(-2): "
          + ", ".join(f"{a} {near[a]}/{summary[a]['-2']['n']}" for a in summary))
    for r in rows:
        if "error" in r:
            print(f"failed run, seed replaced: {r['algorithm']} seed {r['seed']}: {r['error']}")
    per_alg = {a: float(np.median([r["run_s"] for r in rows if r["algorithm"] == a and "error" not in r]))
               for a in ALGORITHMS}
    print("median run time per algorithm (s): " + ", ".join(f"{a} {v:.1f}" for a, v in per_alg.items()))
    print(f"{len(rows)} rows, {seeds} seeds, {workers} workers: {wall:.0f} s wall")
    result = {"seeds": seeds, "workers": workers, "spreads": list(spreads), "wall_s": wall, "reference": reference,
              "summary": summary, "near_optimal_kappa_-2": near,
              "median_run_s": per_alg, "runs": rows}
    (out / "results.json").write_text(json.dumps(result, indent=1))
    print(f"raw numbers: {out / 'results.json'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("results/pendulum_comparison"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--reference", type=Path, default=None, help="reference.json of experiments/pendulum/run.py")
    ap.add_argument("--spreads", default=",".join(SPREADS),
                    help="comma-separated spread rules CB's s prices, each selected on the same runs "
                         "(varisk_cli.criteria.SPREADS; total is the thesis' V_q)")
    a = ap.parse_args()
    spreads = tuple(x.strip() for x in a.spreads.split(",") if x.strip())
    if not spreads or any(x not in SPREADS for x in spreads):
        ap.error(f"--spreads: choose from {', '.join(SPREADS)}")
    a.out.mkdir(parents=True, exist_ok=True)
    main(a.seeds, a.out, a.workers, a.reference, spreads)
