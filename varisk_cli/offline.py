"""Offline work on a stored run: re-selection under a new κ or weights (no rollouts), and evaluation
of selected policies with new rollouts. Wires the store to `selection` and `evaluation`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import yaml

from varisk_cli.config import ExperimentConfig, parse
from varisk_cli.errors import UserError
from varisk_cli.executors import Executor
from varisk_cli.factory import TaskSpec, make_policy, task_spec
from varisk_cli.modelling import LOCAL_STARTS
from varisk_cli.seeding import evaluation_seed, selection_rng
from varisk_cli.store.run import RunStore
from varisk_cli.tasks.base import Rollout, total_cost

DEFAULT_MODEL = {"kind": "vhgp", "restarts": 10}
#: A GP/VHGP fit costs O(N³) time and O(N²) memory: 2000 trials take about a minute and 32 MB per
#: matrix; a ground-truth grid of 40,000 would need 13 GB per matrix.
MAX_MODEL_TRIALS = 2000


def stored_config(store: RunStore) -> ExperimentConfig:
    return parse(yaml.safe_load(store.config_yaml))


def model_settings(cfg: ExperimentConfig) -> dict[str, Any]:
    """The model the run's algorithm used (``algorithm.model``), BO's GP, or the VHGP default."""
    alg = cfg.to_dict()["algorithm"]
    if isinstance(alg.get("model"), dict):
        return dict(alg["model"])
    if alg["name"] == "bo":
        return {"kind": "gp", "restarts": int(alg.get("restarts", 30))}
    return dict(DEFAULT_MODEL)


def check_weights(store: RunStore, weights: Mapping[str, float] | None) -> dict[str, float] | None:
    """Full weight vector: stored weights with the given terms replaced (unknown terms rejected)."""
    if not weights:
        return None
    out = dict(store.weights)
    for k, w in weights.items():
        if k not in out:
            raise UserError("--weight", f"the run has no cost term {k!r}", f"known terms: {', '.join(out)}", k)
        if not math.isfinite(w):
            raise UserError("--weight", f"weight of {k!r} must be a finite number", "e.g. --weight energy=10", w)
        out[k] = float(w)
    return out


def final_rssgd_policy(store: RunStore) -> np.ndarray | None:
    """θ of RSSGD's learned policy (the update after its last trial, stored as the run's ``final``
    selection), or None. The trials' ``info["center"]`` is the policy *before* each trial's update,
    so the last one is one update behind."""
    for sid in reversed(store.selection_ids()):
        sel = store.selection(sid)
        if str(sel.get("label", "")) == "final" and "rssgd" in str(sel.get("criterion", "")):
            return np.asarray(np.atleast_2d(sel["theta"])[0], dtype=float)
    return None


def reselect_run(store: RunStore, *, kappas: Sequence[float], criterion: str = "cb",
                 weights: Mapping[str, float] | None = None, local: bool = False,
                 center: np.ndarray | None = None, radius: float | None = None, label: str = "reselect",
                 seed: int | None = None, starts: int = LOCAL_STARTS, model: Mapping[str, Any] | None = None,
                 alpha: float | None = None, spread: str | None = None, step: str | None = None,
                 widen: bool = False) -> int:
    """Select θ* per κ from the stored data (Alg. 2 step b / Alg. 4), store it, return its id.

    No rollouts happen (and no run lock is needed: the selection gets its id and its link under
    the index lock, so it can be stored while a run appends trials). With ``weights``, each trial's cost is recomputed from its stored term
    integrals (eq. 5.17) and the model is refitted; otherwise the stored model snapshot is rebuilt.
    ``widen``: a local selection with fewer than Alg. 4's trials within ``radius`` uses the distance of
    the 5th-nearest trial instead; the stored ``radius`` is the one used.
    """
    from varisk_cli.selection import reselect

    cfg = stored_config(store)
    full_w = check_weights(store, weights)
    policy = make_policy(cfg.to_dict()["policy"])
    history = store.history(weights=full_w)
    n_usable = int(history.usable().sum())
    if n_usable > MAX_MODEL_TRIALS and not local:
        raise UserError("RUN", f"the run has {n_usable} trials; a cost model on more than {MAX_MODEL_TRIALS} is too "
                        "slow to fit (O(N³))", "select locally (--local --center ... --radius ...), or read the "
                        "per-point sample statistics of a grid run with `varisk report`")
    settings = dict(model) if model else model_settings(cfg)
    if local and center is None:
        center = final_rssgd_policy(store)
    snap = None if (full_w or local) else store.latest_snapshot()
    rng = selection_rng(cfg.seed if seed is None else seed, _selection_key(store, step))
    selections = reselect(history, policy, model_settings=settings, snapshot=None if snap is None else snap[1],
                          criterion=criterion, kappas=list(kappas), weights=full_w, local=local, center=center,
                          radius=radius, starts=starts, rng=rng, alpha=alpha, spread=spread, widen=widen)
    record = {
        "label": label,
        "n_trials": len(history),  # the run's size when selected: later trials make it stale
        "row_labels": json.dumps([s.label for s in selections]),
        "value": np.array([s.value for s in selections], dtype=float),
        "extrapolates": json.dumps([s.extrapolates for s in selections]),
        "criterion": json.dumps([s.criterion for s in selections]),
        "kappa": np.array([s.kappa for s in selections], dtype=float),
        "theta": np.array([np.asarray(s.theta, dtype=float) for s in selections]),
        "pred_mean": np.array([s.pred_mean for s in selections], dtype=float),
        "pred_sd": np.array([s.pred_sd for s in selections], dtype=float),
        "weights": json.dumps(full_w or store.weights),
        "local": bool(local),
        "center": np.asarray(center if center is not None else [], dtype=float),
        "radius": float(selections[0].radius) if selections and selections[0].radius is not None else math.nan,
        "n_data": int(selections[0].n_data) if selections else 0,
        "mean_share": float(selections[0].mean_share) if selections else math.nan,
        "model": json.dumps(settings),
        "criterion_options": json.dumps({k: v for k, v in (("alpha", alpha), ("spread", spread)) if v is not None}),
    }
    return store.add_selection(record, step=step)


#: What an evaluation's progress counts (its messages start with it): rollouts, not trials.
EVAL_UNIT = "evaluation rollouts"


def _selection_key(store: RunStore, step: str | None) -> int:
    """The spawn key of a selection's multi-start rng. An end-of-run step's comes from the run's
    own steps alone — the number of selections an undisturbed run has stored before it (the
    ``final`` pick, when there is one) — so a `varisk reselect` during the run, or before a
    `--resume`, cannot move it; a user's reselect takes the next id, as it always did."""
    if step is not None:
        return 1 if isinstance(store.end_steps().get("final"), int) else 0
    return len(store.selection_ids())


#: The evaluation id whose seeds an end-of-run evaluation uses: an undisturbed run's first (and
#: only) evaluation, whatever `varisk evaluate` stored before a `--resume` finished it.
END_EVALUATION_KEY = 0

#: Rollouts per batch of an evaluation: the unit after which Ctrl-C stops and progress moves.
EVAL_BATCH = 16


def evaluate_thetas(store: RunStore, thetas: np.ndarray, labels: list[str], *, repeats: int, executor: Executor,
                    spec: TaskSpec | None = None, seed: int | None = None, selection: int | None = None,
                    step: str | None = None, progress: Callable[[int, int, str], None] | None = None,
                    check: Callable[[], None] | None = None, weights: Mapping[str, float] | None = None) -> int:
    """New rollouts of each θ (rows of ``thetas`` (P, D)), ``repeats`` each; stats + rollouts stored.

    Costs, means, sds and tests are under ``weights`` (a full weight vector, see `check_weights`;
    default the run's own), stored with the evaluation; the rollouts' terms are stored as they are.

    The caller holds the run lock (the evaluation id, from which a user's evaluation's rollout
    seeds derive, must not change before it is stored; an end-of-run ``step`` uses the seeds of
    evaluation `END_EVALUATION_KEY`, so an earlier `varisk evaluate` cannot move them). Rollouts
    run in batches of ``EVAL_BATCH`` (at least one per worker); each batch's series are written to
    the evaluation's temporary file at once, so memory holds one batch of series plus a few
    scalars per rollout. After each batch ``progress(done, total, msg)`` is called and then
    ``check()``, which may raise KeyboardInterrupt to stop — the temporary file is deleted then,
    nothing is stored, and a rerun gives the same result.
    """
    cfg = stored_config(store)
    spec = spec or task_spec(cfg)
    check_thetas(store, thetas)
    root = cfg.seed if seed is None else seed
    store.index(refresh=True)  # the run lock is held now: what another writer stored before counts
    n_pol = len(thetas)
    eid, writer = store.start_evaluation()
    seeds = evaluation_seeds(root, END_EVALUATION_KEY if step is not None else eid, n_pol, repeats)
    batch = np.repeat(np.asarray(thetas, dtype=float), repeats, axis=0)
    size = max(EVAL_BATCH, int(getattr(executor, "workers", 1)))
    # per rollout only its terms and flag stay in memory; its series go to the file batch by batch
    terms = np.empty((len(seeds), len(store.term_names)))
    failed = np.zeros(len(seeds), dtype=bool)
    try:
        for start in range(0, len(seeds), size):
            chunk = executor.map(spec, batch[start:start + size], seeds[start:start + size])
            for i, r in enumerate(chunk, start):
                terms[i] = [r.terms.get(t, math.nan) for t in store.term_names]
                failed[i] = r.failed
                if cfg.output.series:
                    writer.add(f"{i // repeats}/{i % repeats}", r.series)
            del chunk
            if progress:
                progress(min(start + size, len(seeds)), len(seeds), f"{EVAL_UNIT} ({n_pol} policies)")
            if check:
                check()
        record = evaluation_summary(store, thetas, labels, repeats, terms, failed, seeds, selection, weights)
        return store.finish_evaluation(eid, writer, record, step=step)
    except BaseException:
        writer.abort()
        raise


def check_thetas(store: RunStore, thetas: np.ndarray) -> None:
    """Raise UserError for a θ (row of (P, D)) outside the run's policy space."""
    policy = make_policy(stored_config(store).to_dict()["policy"])
    for th in thetas:
        policy.check(th)


def evaluation_seeds(root: int, eid: int, n_policies: int, repeats: int) -> list[int]:
    """Rollout seeds of evaluation ``eid``, policy-major: policy p, repeat j at p·repeats + j."""
    return [evaluation_seed(root, eid, p, j) for p in range(n_policies) for j in range(repeats)]


def evaluation_record(store: RunStore, thetas: np.ndarray, labels: list[str], repeats: int, rollouts: Sequence[Rollout],
                      seeds: Sequence[int], selection: int | None, weights: Mapping[str, float] | None
                      ) -> tuple[dict[str, Any], dict[str, dict[str, np.ndarray]]]:
    """The stored record of an evaluation (per-policy costs, terms, stats, Welch and F tests) and its
    rollouts' series keyed ``p/j``, from the rollouts in `evaluation_seeds` order."""
    terms = np.array([[r.terms.get(t, math.nan) for t in store.term_names] for r in rollouts]).reshape(len(rollouts), -1)
    failed = np.array([r.failed for r in rollouts], dtype=bool)
    record = evaluation_summary(store, thetas, labels, repeats, terms, failed, seeds, selection, weights)
    series = {f"{p}/{j}": rollouts[p * repeats + j].series for p in range(len(thetas)) for j in range(repeats)}
    return record, series


def evaluation_summary(store: RunStore, thetas: np.ndarray, labels: list[str], repeats: int, terms: np.ndarray,
                       failed: np.ndarray, seeds: Sequence[int], selection: int | None,
                       weights: Mapping[str, float] | None) -> dict[str, Any]:
    """The stored record of an evaluation from its rollouts' term integrals ``terms`` (P·repeats, K)
    and failure flags (P·repeats,), in `evaluation_seeds` order: per-policy costs under ``weights``
    (default the run's), terms, stats, Welch and F tests."""
    from varisk_cli.evaluation import compare

    weights = dict(weights) if weights else store.weights
    n_pol = len(thetas)
    costs = np.array([total_cost(dict(zip(store.term_names, row, strict=True)), weights) for row in terms]).reshape(n_pol, repeats)
    failed = np.asarray(failed, dtype=bool).reshape(n_pol, repeats)
    summaries, pairs = compare(dict(zip(labels, costs, strict=True)), dict(zip(labels, failed, strict=True)))
    return {
        "labels": json.dumps(labels), "selection": -1 if selection is None else int(selection), "repeats": repeats,
        "theta": np.asarray(thetas, dtype=float), "costs": costs, "failed": failed.astype(np.uint8),
        "terms": np.asarray(terms, dtype=float).reshape(n_pol, repeats, -1),
        "term_names": json.dumps(store.term_names), "weights": json.dumps(weights),
        "seeds": np.array(seeds, dtype=np.uint64).reshape(n_pol, repeats),
        "mean": np.array([s.mean for s in summaries]), "sd": np.array([s.sd for s in summaries]),
        "n_failed": np.array([s.n_failed for s in summaries]),
        "tests": json.dumps([{"a": c.a, "b": c.b, "welch_t": c.welch.statistic, "welch_df": c.welch.df,
                              "welch_p": c.welch.p_value, "f": c.f.statistic, "f_df1": c.f.df, "f_df2": c.f.df2,
                              "f_p": c.f.p_value} for c in pairs]),
    }


def selection_policies(store: RunStore, sid: int, weights: Mapping[str, float] | None = None
                       ) -> tuple[np.ndarray, list[str], Mapping[str, float] | None]:
    """(θ (P, D), labels by κ, weights) of a stored selection's policies: the costs are those the
    selection was made under (its stored weights) unless ``weights`` is given."""
    sel = store.selection(sid)
    if weights is None:
        stored = sel.get("weights")
        if isinstance(stored, str) and stored:
            weights = {str(k): float(v) for k, v in json.loads(stored).items()}
    thetas = np.atleast_2d(np.asarray(sel["theta"], dtype=float))
    kappas = np.atleast_1d(np.asarray(sel.get("kappa", np.full(len(thetas), np.nan)), dtype=float))
    labels = [f"κ={k:g}" if math.isfinite(k) else f"policy {i}" for i, k in enumerate(kappas)]
    if len(set(labels)) < len(labels):
        labels = [f"{lab} #{i}" for i, lab in enumerate(labels)]
    return thetas, labels, weights


def evaluate_selection(store: RunStore, sid: int, *, repeats: int, executor: Executor,
                       spec: TaskSpec | None = None, seed: int | None = None, step: str | None = None,
                       progress: Callable[[int, int, str], None] | None = None,
                       check: Callable[[], None] | None = None, weights: Mapping[str, float] | None = None) -> int:
    """`evaluate_thetas` of a stored selection's policies, labelled by κ. The costs are those the
    selection was made under (its stored weights: a ``reselect --weight`` pick is evaluated on the
    reweighted cost it optimised) unless ``weights`` (a full weight vector) is given."""
    thetas, labels, weights = selection_policies(store, sid, weights)
    return evaluate_thetas(store, thetas, labels, repeats=repeats, executor=executor, spec=spec, seed=seed,
                           selection=sid, step=step, progress=progress, check=check, weights=weights)
