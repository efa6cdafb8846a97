"""The learning loop: propose → execute → store → append (Alg. 1/2/3 steps c-d), crash-safe.

Decision points. The algorithm is asked for proposals at *decision* trial indices; a batch of
proposals made at decision ``d`` is evaluated and stored in shards, and every trial records its
``decision`` and ``batch_size``. The proposal rng of decision ``d`` is derived from the run seed
and ``d`` (seeding.py), the model snapshot the algorithm made at ``d`` is stored as ``models/d``.
On ``--resume`` the index is rebuilt from the shards, a batch cut short by the crash is proposed
again from the history before ``d`` with the snapshot before ``d`` restored — which yields the
same proposals — and only its missing trials are run. So a resumed run ends with the same trials
table as an uninterrupted one.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.algorithms.base import Algorithm, History, PhaseSpec, Proposal
from varisk_cli.config import ExperimentConfig, parse
from varisk_cli.errors import RunInterrupted, UserError
from varisk_cli.executors import Executor, make_executor
from varisk_cli.factory import build_task, make_algorithm, make_policy, phase_specs, task_spec
from varisk_cli.references import start_provenance
from varisk_cli.seeding import proposal_rng, rollout_seed
from varisk_cli.store.lock import RunLock
from varisk_cli.store.provenance import provenance
from varisk_cli.store.run import RunStore, is_damaged_run, is_run
from varisk_cli.store.schema import END_STEPS, INDEX, INDEX_LOCK, LOCK, SHARDS, SIDECAR, TMP_SUFFIX
from varisk_cli.tasks.base import Rollout, total_cost

Progress = Callable[[int, int, str], None]
Note = Callable[[str], None]


class _StopRequest:
    """Ctrl-C during a run: finish the shard being written, then stop with KeyboardInterrupt.

    A SIGINT that lands inside an HDF5 call can be swallowed by h5py (the run then carried on to
    the end); so the first Ctrl-C only sets a flag that the loop checks after every shard, and a
    second one interrupts at once. Installed only in the main thread of the process.
    """

    def __init__(self) -> None:
        self.requested = False

    def _handler(self, signum: int, frame: object) -> None:
        if self.requested:
            raise RunInterrupted
        self.requested = True

    def check(self) -> None:
        if self.requested:
            self.requested = False
            raise RunInterrupted

    @contextmanager
    def installed(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        self.requested = False
        previous = signal.signal(signal.SIGINT, self._handler)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)
            self.requested = False


_STOP = _StopRequest()


@dataclass
class RunResult:
    run_dir: Path
    n_trials: int
    resumed_from: int
    selections: list[int]
    seconds: float
    #: set when ``--resume`` extended the run to a larger budget: the budget it had before
    extended_from: int | None = None


def run_dir_for(cfg: ExperimentConfig, out: str | Path | None = None) -> Path:
    return Path(out) if out is not None else Path(cfg.output.dir) / cfg.name


_TRASH = ".trash-"


def _clear(run_dir: Path) -> None:
    """Empty a run folder (for --force) so that a kill at any instant leaves either a run that
    --force still replaces (run.h5 goes last) or only leftovers that the next run cleans."""
    trash = run_dir / f"{_TRASH}{os.getpid()}"
    trash.mkdir(exist_ok=True)
    children = [c for c in run_dir.iterdir() if c.name not in (LOCK, INDEX_LOCK) and not c.name.startswith(_TRASH)]
    for child in sorted(children, key=lambda c: c.name == INDEX):
        os.replace(child, trash / child.name)
    for old in run_dir.glob(f"{_TRASH}*"):
        shutil.rmtree(old, ignore_errors=True)


def _leftovers_only(run_dir: Path) -> bool:
    """A folder holding only what a start killed before its first index write leaves behind."""
    if not run_dir.is_dir() or (run_dir / INDEX).exists():
        return False
    for child in run_dir.iterdir():
        if child.name in (LOCK, INDEX_LOCK, INDEX + TMP_SUFFIX, SIDECAR, SIDECAR + TMP_SUFFIX) or child.name.startswith(_TRASH):
            continue
        if child.name == SHARDS and child.is_dir() and all(p.name.endswith(TMP_SUFFIX) for p in child.iterdir()):
            continue
        return False
    return True


def _check_writable(run_dir: Path) -> None:
    """The run folder, or the nearest folder above it that exists, must be a writable folder."""
    for place in (run_dir, *run_dir.parents):
        if place.exists() or place.is_symlink():
            if not place.is_dir():
                raise UserError("output.dir", f"{place} is a file, not a folder, so the run folder {run_dir} cannot be made",
                                "set output.dir (or --out) to a folder, or move that file away")
            if not os.access(place, os.W_OK | os.X_OK):
                raise UserError("output.dir", f"{place} is not writable, so the run folder {run_dir} cannot be made",
                                "set output.dir (or --out) to a folder you can write to")
            return


def make_run_dir(run_dir: Path) -> bool:
    """Create the run folder (and its parents); True if it did not exist before."""
    made = not run_dir.exists()
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError("output.dir", f"cannot create the run folder {run_dir}: {exc.strerror or exc}",
                        "set output.dir (or --out) to a folder you can write to") from None
    return made


def _check_target(cfg: ExperimentConfig, run_dir: Path, resume: bool, force: bool) -> int | None:
    """Refuse anything that would modify or lose data the user did not ask to replace. Returns
    the stored budget when ``--resume`` extends the run (only the last phase's trials grew)."""
    if resume and force:
        raise UserError("--resume/--force", "--resume continues a run and --force replaces it", "give only one of them")
    _check_writable(run_dir)
    leftovers = _leftovers_only(run_dir)
    exists = run_dir.exists() and any(run_dir.iterdir()) and not leftovers
    if resume:
        if not is_run(run_dir) and (leftovers or not is_damaged_run(run_dir)):
            what = (" (only the leftovers of a start that was stopped before its first index write)" if leftovers else "")
            raise UserError("--resume", f"there is no run to resume at {run_dir}{what}", "drop --resume to start it")
        stored = RunStore.open(run_dir, repair=True)
        if "config" not in stored.attrs:
            return None  # run.h5 and run.json lost (a schema-1 run): the rebuild takes the given config
        try:
            old = parse(__import__("yaml").safe_load(stored.config_yaml)).comparable()
        except UserError as exc:
            raise UserError("--resume", f"the config stored in {run_dir} no longer validates ({exc.render()})",
                            "start a new run under another name") from None
        if old != cfg.comparable():
            budget = _extension(old, cfg.comparable())
            if budget is not None:
                _check_batch_extension(old)
                return budget
            diff = _first_difference(old, cfg.comparable())
            raise UserError("--resume", f"the config differs from the one stored in {run_dir} (first difference: {diff})",
                            "resume with the stored config (varisk show RUN --config), or start a new run under another name; "
                            "the one change --resume accepts is more trials in the last phase (it extends the run)")
        return None
    if exists and not force:
        what = "a varisk run" if is_run(run_dir) else "a folder that is not empty"
        raise UserError("output", f"{run_dir} already holds {what}",
                        "pass --resume to continue it, --force to replace it, or change `name`/output.dir")
    if exists and force and not is_run(run_dir) and not is_damaged_run(run_dir):
        raise UserError("--force", f"{run_dir} is not a varisk run; refusing to delete it", "choose another name or output.dir")
    return None


def check_target(cfg: ExperimentConfig, run_dir: Path, resume: bool, force: bool) -> int | None:
    """Raise the UserError `execute` would raise for this target, before anything runs (a sweep
    checks all its members first); the stored budget when ``--resume`` would extend the run."""
    return _check_target(extended_config(cfg, run_dir, resume) or cfg, run_dir, resume, force)


def extended_config(cfg: ExperimentConfig, run_dir: Path, resume: bool) -> ExperimentConfig | None:
    """With ``--resume``: the stored config when it is ``cfg`` with more trials in the last phase
    and the run's ``extensions`` record an extension from ``cfg``'s budget — the run was extended
    since it was started (or last extended) with ``cfg`` — so that command continues it as it is
    stored (with ``cfg``'s executor); else None. A smaller budget the run never had is refused
    as before (`_check_target`)."""
    if not resume or not is_run(run_dir):
        return None
    import yaml

    from varisk_cli.config import resolve

    try:
        store = RunStore.open(run_dir, repair=True)
        stored = parse(yaml.safe_load(store.config_yaml))
        budgets = {int(e.get("from_budget", -1)) for e in json.loads(str(store.attrs.get("extensions", "[]")))}
    except (UserError, ValueError, TypeError, AttributeError):
        return None  # `_check_target` says what is wrong with it
    given = _extension(cfg.comparable(), stored.comparable())  # cfg's budget, if stored = cfg + trials
    if given is None or given not in budgets:
        return None
    return resolve(parse({**stored.to_dict(), "executor": cfg.to_dict()["executor"]}))


def _extension(old: dict[str, Any], new: dict[str, Any]) -> int | None:
    """The stored total budget when ``new`` differs from ``old`` only by more trials in the last
    phase — a run extended that way is the run of the larger budget (the phases before are the
    same, and a proposal depends only on the history, the seed and the decision index) — else None."""
    po, pn = old["algorithm"]["phases"], new["algorithm"]["phases"]
    if len(po) != len(pn) or not po or int(pn[-1]["trials"]) <= int(po[-1]["trials"]):
        return None
    grown = json.loads(json.dumps(old))
    grown["algorithm"]["phases"][-1]["trials"] = pn[-1]["trials"]
    return sum(int(p["trials"]) for p in po) if grown == new else None


def _check_batch_extension(old: dict[str, Any]) -> None:
    """An extension is the run of the larger budget only if the old last phase ended on a full
    batch: otherwise that run would have proposed a larger batch at the old last decision."""
    q = int(old["algorithm"].get("batch", 1) or 1)
    last = old["algorithm"]["phases"][-1]
    if q > 1 and last["criterion"] != "random" and int(last["trials"]) % q:
        raise UserError("--resume", f"the last phase's {last['trials']} trials end inside a batch of algorithm.batch={q}, "
                        "so the extended run would not be the run of the larger budget from the start (that run "
                        "proposes a full batch where this one proposed a cut one)",
                        f"start a new run with the larger budget, or extend a run whose last phase has a multiple of {q} trials")


def _first_difference(a: Any, b: Any, path: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in [*a, *(k for k in b if k not in a)]:  # the config's own order: task before algorithm
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{path}.{k}" if path else k)
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if x != y:
                return _first_difference(x, y, f"{path}.{i}")
    return f"{path}: stored {a!r}, given {b!r}"


def _phase_at(phases: list[PhaseSpec], trial: int) -> tuple[PhaseSpec, int] | None:
    """The phase containing trial index ``trial`` and the number of trials left in it."""
    start = 0
    for ph in phases:
        if trial < start + ph.trials:
            return ph, start + ph.trials - trial
        start += ph.trials
    return None


def _rows(trials: list[int], proposals: list[Proposal], rollouts: list[Rollout], seeds: list[int], phase: int,
          decision: int, batch_size: int, weights: dict[str, float], term_names: list[str], seconds: float) -> dict[str, np.ndarray]:
    n = len(trials)
    terms = np.array([[r.terms.get(t, math.nan) for t in term_names] for r in rollouts], dtype=float).reshape(n, len(term_names))
    cost = np.array([total_cost(dict(zip(term_names, row, strict=True)), weights) for row in terms])
    return {
        "trial": np.array(trials, dtype=np.int64),
        "theta": np.array([p.theta for p in proposals], dtype=float),
        "cost": cost,
        "terms": terms,
        "failed": np.array([r.failed for r in rollouts], dtype=np.uint8),
        "diverged": np.array([r.diverged for r in rollouts], dtype=np.uint8),
        "seed": np.array(seeds, dtype=np.uint64),
        "phase": np.full(n, phase, dtype=np.int64),
        "decision": np.full(n, decision, dtype=np.int64),
        "batch_size": np.full(n, batch_size, dtype=np.int64),
        "criterion": np.array([p.criterion for p in proposals], dtype=object),
        "kappa": np.array([p.kappa for p in proposals], dtype=float),
        "wall_time": np.full(n, seconds / max(n, 1)),
        "error": np.array([r.error for r in rollouts], dtype=object),
        "info": np.array([json.dumps(_jsonable(p.info)) for p in proposals], dtype=object),
        "rollout_info": np.array([json.dumps(_jsonable(r.info)) for r in rollouts], dtype=object),
    }


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, np.generic):
            out[k] = v.item()
        else:
            out[k] = v
    return out


def _series(r: Rollout, keep: bool) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in r.series.items()} if keep else {}


def execute(cfg: ExperimentConfig, run_dir: Path, *, resume: bool = False, force: bool = False,
            executor: Executor | None = None, progress: Progress | None = None, note: Note | None = None,
            wait: float = 0.0, invocation: dict[str, str] | None = None) -> RunResult:
    """Run (or resume) the experiment into ``run_dir``. Raises UserError for bad targets.

    ``note`` receives what the user should be told (a stale lock taken over, a damaged shard
    quarantined); ``wait`` is how many seconds to wait for another writer's run lock;
    ``invocation``: provenance entries of the command that started the run (command line,
    overrides), stored with the rest of the provenance when the run is created.
    """
    started = time.time()
    if cfg.task.name == "external":
        raise UserError("task.name", "an `external` task's trials are run outside varisk, so `varisk run` cannot "
                        "execute them", "use `varisk ask CONFIG` to get the next trial and `varisk tell RUN TRIAL "
                        "--term NAME=VALUE ...` to record it (README: Running trials on a robot)")
    grown = extended_config(cfg, run_dir, resume)
    if grown is not None:
        (note or (lambda msg: None))(
            f"{run_dir} was extended to {sum(p.trials for p in phase_specs(grown))} trials since it was started with "
            f"this config's {sum(p.trials for p in phase_specs(cfg))}: resuming it as stored")
        cfg = grown
    _check_target(cfg, run_dir, resume, force)  # checked again under the run lock (`_execute`)
    # Everything that can still reject the input is built before anything touches the disk.
    spec = task_spec(cfg)
    task = build_task(spec)
    policy = make_policy(cfg.to_dict()["policy"])
    algorithm = make_algorithm(cfg, policy)
    weights = dict(cfg.cost.weights or {})
    term_names = list(weights)
    own = executor is None
    ex = executor or make_executor(cfg.executor.kind, cfg.executor.workers, cfg.executor.address)
    try:
        check = getattr(ex, "check", None)
        if check is not None:  # e.g. every Dask worker can build the task, before anything is written
            check(spec)
        return _execute(cfg, run_dir, resume, force, ex, spec, task, policy, algorithm, weights, term_names,
                        progress, note or (lambda msg: None), wait, started, invocation or {})
    finally:
        if own:
            ex.close()


def _execute(cfg: ExperimentConfig, run_dir: Path, resume: bool, force: bool, ex: Executor, spec: Any,
             task: Any, policy: Any, algorithm: Algorithm, weights: dict[str, float], term_names: list[str],
             progress: Progress | None, note: Note, wait: float, started: float,
             invocation: dict[str, str]) -> RunResult:
    made = make_run_dir(run_dir)
    command = "varisk run --resume" if resume else "varisk run --force" if force else "varisk run"
    with RunLock(run_dir / LOCK, wait=wait, command=command, note=note), _STOP.installed():
        try:
            # again: another writer may have changed it meanwhile
            extends = _check_target(cfg, run_dir, resume, force)
            if force or _leftovers_only(run_dir):
                with RunStore(run_dir).lock:
                    _clear(run_dir)
            if resume:
                store = RunStore.open(run_dir, repair=True)
                resumed_from, notes = store.rebuild_index(list(policy.names), term_names, weights,
                                                          lambda: _fallback_attrs(cfg, task, invocation))
                for msg in notes:
                    note(msg)
                if extends is not None:
                    _record_extension(cfg, store, extends, invocation)
            else:
                store = create_store(cfg, run_dir, task, policy, invocation)
                resumed_from = 0
        except UserError:
            # Refused under our lock before anything was written: leave no folder behind.
            if made and all(c.name in (LOCK, INDEX_LOCK) for c in run_dir.iterdir()):
                shutil.rmtree(run_dir, ignore_errors=True)
            raise
        _loop(cfg, store, algorithm, spec, policy, ex, weights, term_names, progress)
        _check_not_all_failed(store)
        selections = finish(cfg, store, algorithm, ex, spec, progress)
        if store.attrs.get("status") != "complete":
            store.set_status("complete")
    return RunResult(run_dir, store.n_trials, resumed_from, selections, time.time() - started, extends)


def create_store(cfg: ExperimentConfig, run_dir: Path, task: Any, policy: Any, invocation: dict[str, str],
                 status: str = "running") -> RunStore:
    """The new run's store: resolved config, provenance (the task's, the command's, a start policy's)."""
    weights = dict(cfg.cost.weights or {})
    return RunStore.create(
        run_dir, name=cfg.name, config_yaml=cfg.to_yaml(), config_hash=cfg.digest(), seed=cfg.seed,
        task=cfg.task.name, algorithm=cfg.algorithm.name, theta_names=list(policy.names),
        term_names=list(weights), weights=weights, status=status,
        provenance=provenance(task.provenance() | invocation | start_provenance(cfg.to_dict()["algorithm"].get("start"))),
    )


def _fallback_attrs(cfg: ExperimentConfig, task: Any, invocation: dict[str, str]) -> dict[str, Any]:
    """Root attributes for a schema-1 run whose run.h5 is lost (it has no run.json): what the
    config says, and this command's provenance."""
    import varisk_cli
    from varisk_cli.store.run import now_iso
    from varisk_cli.store.schema import SCHEMA_NAME, SCHEMA_VERSION

    prov = provenance(task.provenance() | invocation | start_provenance(cfg.to_dict()["algorithm"].get("start")))
    return {"schema": SCHEMA_NAME, "schema_version": SCHEMA_VERSION, "varisk_version": varisk_cli.__version__,
            "created": now_iso(), "name": cfg.name, "config": cfg.to_yaml(), "config_hash": cfg.digest(), "seed": cfg.seed,
            "task": cfg.task.name, "algorithm": cfg.algorithm.name, "status": "running", "n_trials": 0,
            "provenance": json.dumps(dict(prov)), **{f"prov_{k}": v for k, v in prov.items()}}


def _record_extension(cfg: ExperimentConfig, store: RunStore, budget: int, invocation: dict[str, str]) -> None:
    """Store the larger config and append to the ``extensions`` attribute (JSON list: budget before
    and after, trials, selections and end-of-run steps at that moment, time, command), and clear
    the end-of-run step markers, in one index swap: the end-of-run steps (model, selections,
    evaluation) are then all done again on the larger data (`finish`), each once, so a kill
    during them is resumed like any other run's."""
    from varisk_cli.store.run import now_iso

    ext = json.loads(str(store.attrs.get("extensions", "[]")))
    ext.append({"from_budget": budget, "to_budget": sum(p.trials for p in phase_specs(cfg)), "n_trials": store.n_trials,
                "selections_before": max(store.selection_ids(), default=-1), "end_steps_before": store.end_steps(),
                "at": now_iso(), "command": invocation.get("command", ""), "cwd": invocation.get("cwd", "")})
    store.update_attrs({"config": cfg.to_yaml(), "config_hash": cfg.digest(), "status": "running",
                        "extensions": json.dumps(ext), END_STEPS: "{}"})


def _check_not_all_failed(store: RunStore) -> None:
    """A run none of whose trials gave a cost ends `failed`, with the first error as its reason."""
    t = store.trials()
    if len(t["trial"]) == 0 or np.isfinite(np.asarray(t["cost"], dtype=float)).any():
        return
    errors = [str(e) for e in t["error"] if str(e)]
    first = errors[0] if errors else "no cost was finite"
    store.set_status("failed", failure=first)
    raise UserError("task", f"all {len(t['trial'])} trials failed, so nothing can be learned or selected; the first "
                    f"error: {first}", "fix the task (or its function), then start again with --force")


def _loop(cfg: ExperimentConfig, store: RunStore, algorithm: Algorithm, spec: Any, policy: Any, ex: Executor,
          weights: dict[str, float], term_names: list[str], progress: Progress | None) -> None:
    phases = phase_specs(cfg)
    total = sum(p.trials for p in phases)
    done = store.n_trials
    rows = store.trials()
    pending: tuple[int, int] | None = None  # (decision, batch size) of a batch cut short
    if done:
        d, bs = int(rows["decision"][-1]), int(rows["batch_size"][-1])
        if d + bs > done:
            pending = (d, bs)
    decision = pending[0] if pending else done
    restore_algorithm(algorithm, store, decision)
    if progress:
        progress(done, total, "resumed" if done else "started")
    while done < total:
        decision = pending[0] if pending else done
        made = propose_decision(cfg, store, algorithm, policy, decision, decision)
        assert made is not None
        phase, proposals, snapshot = made
        batch = len(proposals)
        first_new = done - decision
        pending = None
        for start in range(first_new, batch, cfg.output.shard_size):
            stop = min(batch, start + cfg.output.shard_size)
            trials = list(range(decision + start, decision + stop))
            chunk = proposals[start:stop]
            seeds = [rollout_seed(cfg.seed, i) for i in trials]
            t0 = time.time()
            rollouts = ex.map(spec, np.array([p.theta for p in chunk]), seeds, trials)
            secs = time.time() - t0
            models = {decision: snapshot} if (start == 0 and snapshot is not None) else {}
            record_trials(cfg, store, weights, term_names, trials, chunk, rollouts, seeds, phase.index, decision, batch,
                          secs, models)
            done = decision + stop
            if progress:
                progress(done, total, f"phase {phase.index} ({phase.criterion})")
            _STOP.check()


def restore_algorithm(algorithm: Algorithm, store: RunStore, decision: int) -> None:
    """Give the algorithm the state it had when it made decision ``decision``: the last model
    snapshot stored by a decision before it (`--resume`, and every `varisk ask`)."""
    snap = store.latest_snapshot(before=decision)
    if snap is not None:
        algorithm.restore(snap[1])


def propose_decision(cfg: ExperimentConfig, store: RunStore, algorithm: Algorithm, policy: Any, decision: int,
                     counted: int, pending: np.ndarray | None = None,
                     batch: int | None = None) -> tuple[PhaseSpec, list[Proposal], dict[str, Any] | None] | None:
    """The proposals of decision ``decision`` (the trial index of its first member) and the model
    snapshot they were made with; None once the budget is proposed.

    ``counted``: the trials that count against the budget before it (``decision`` for `varisk run`;
    an external run does not count abandoned trials). The proposal depends on the history before
    ``decision``, the run seed and ``decision`` alone (plus, for an external run, ``pending`` (k, D):
    outstanding trials entered as fantasies, and ``batch``: a larger q that `ask -n Q` asks for).
    """
    where = _phase_at(phase_specs(cfg), counted)
    if where is None:
        return None
    phase, left = where
    history: History = store.history(upto=decision)
    extra: dict[str, Any] = {"pending": pending} if pending is not None and len(pending) else {}
    q_cfg = getattr(algorithm, "batch", None)
    if batch is not None and isinstance(q_cfg, int) and batch > q_cfg:
        algorithm.batch = batch  # type: ignore[attr-defined]  # the one batch rule, asked for more
    try:
        proposals = algorithm.propose(history, phase, left, proposal_rng(cfg.seed, decision), **extra)
    finally:
        if isinstance(q_cfg, int):
            algorithm.batch = q_cfg  # type: ignore[attr-defined]
    if not 1 <= len(proposals) <= left:
        raise RuntimeError(f"{algorithm.name} proposed {len(proposals)} points with {left} left in phase {phase.index}")
    for p in proposals:
        why = policy.violation(p.theta)
        if why:
            raise RuntimeError(f"{algorithm.name} proposed an infeasible θ: {why}")
    return phase, proposals, algorithm.snapshot()


def record_trials(cfg: ExperimentConfig, store: RunStore, weights: dict[str, float], term_names: list[str],
                  trials: list[int], proposals: list[Proposal],
                  rollouts: list[Rollout], seeds: list[int], phase: int, decision: int, batch_size: int,
                  seconds: float, models: dict[int, Any], status: str = "running", answered: list[int] | None = None) -> None:
    """Store trials of one decision as one shard (Alg. 1/2/3 step d: append to the data);
    ``answered``: the pending records of an external run they answer, unlinked in the same swap."""
    store.append_shard(
        _rows(trials, proposals, rollouts, seeds, phase, decision, batch_size, weights, term_names, seconds),
        {i: _series(r, cfg.output.series) for i, r in zip(trials, rollouts, strict=True)}, models,
        status=status, answered=answered or [],
    )


def finish(cfg: ExperimentConfig, store: RunStore, algorithm: Algorithm, ex: Executor | None, spec: Any,
           progress: Progress | None, evaluate: Callable[[int], None] | None = None) -> list[int]:
    """The end of a run as steps, each done once: ``model`` (the fit on all N trials), ``final``
    (the algorithm's own pick, e.g. BO's greedy PI), ``selection`` (CB per κ of `evaluation`) and
    ``evaluation`` (new rollouts of those picks).

    Each step stores its result and its completion marker (root attribute ``end_steps``) in one
    swap of the index, so after a kill at any instant `--resume` runs exactly the missing steps —
    with the same inputs, hence the same results as an uninterrupted run. ``evaluate(selection)``
    replaces the rollouts of the ``evaluation`` step (an external run hands them out as pending
    trials; the step is marked done when they are all told).
    """
    from varisk_cli.offline import evaluate_selection, reselect_run

    if store.attrs.get("status") == "complete":
        return []  # nothing left to do (an extension sets the status back to running)
    steps = store.end_steps()
    history = store.history()
    if "model" not in steps:
        _store_final_model(cfg, store, history)
        _STOP.check()
    if "final" not in steps:
        final = algorithm.finalize(history, proposal_rng(cfg.seed, len(history) + 1))
        if final:
            store.add_selection(_selection_record("final", final, store.weights) | {"n_trials": len(history)}, step="final")
        else:
            store.mark_step("final", "skipped")
        _STOP.check()
    if cfg.evaluation.kappas:
        if "selection" not in steps:
            reselect_run(store, kappas=list(cfg.evaluation.kappas), criterion=cfg.evaluation.criterion,
                         label="evaluation", seed=cfg.seed, step="selection",
                         spread=None if cfg.evaluation.spread == "total" else cfg.evaluation.spread)
            _STOP.check()
        sid = int(store.end_steps()["selection"])
        if cfg.evaluation.repeats > 0 and "evaluation" not in steps:
            if evaluate is not None:
                evaluate(sid)
                return []
            assert ex is not None
            evaluate_selection(store, sid, repeats=cfg.evaluation.repeats, executor=ex, spec=spec, seed=cfg.seed,
                               step="evaluation", progress=progress, check=_STOP.check)
    done = store.end_steps()
    return [int(done[k]) for k in ("final", "selection") if isinstance(done.get(k), int)]


#: Fitting a cost model costs O(N³): a run with more trials than this (a ground-truth grid) gets no
#: end-of-run model; `varisk reselect` would fit one on demand.
FINAL_MODEL_MAX_TRIALS = 1000


def _store_final_model(cfg: ExperimentConfig, store: RunStore, history: History) -> None:
    """Fit the run's model on all N trials once, so `varisk reselect` rebuilds it instantly.

    Model-based algorithms store the model that proposed each batch, fitted on the trials before
    it; the last trial is in none of them. Skipped for runs without a model-capable history.
    """
    from varisk_cli.errors import UserError as _UserError
    from varisk_cli.offline import model_settings
    from varisk_cli.selection import refit_or_rebuild

    n = len(history)
    if n in store.model_trials():
        store.mark_step("model", n)
        return
    if n > FINAL_MODEL_MAX_TRIALS:
        store.mark_step("model", "skipped")
        return
    latest = store.latest_snapshot()
    policy = make_policy(cfg.to_dict()["policy"])
    try:
        model = refit_or_rebuild(history, policy, model_settings(cfg), None if latest is None else latest[1],
                                 rng=proposal_rng(cfg.seed, n))
    except _UserError:
        store.mark_step("model", "skipped")
        return
    store.add_model(n, model.state(), step="model")


def _selection_record(label: str, rows: list[dict[str, Any]], weights: dict[str, float]) -> dict[str, Any]:
    return {
        "label": label,
        "criterion": json.dumps([str(r["criterion"]) for r in rows]),
        "kappa": np.array([float(r.get("kappa", math.nan)) for r in rows]),
        "theta": np.array([np.asarray(r["theta"], dtype=float) for r in rows]),
        "pred_mean": np.array([float(r.get("pred_mean", math.nan)) for r in rows]),
        "pred_sd": np.array([float(r.get("pred_sd", math.nan)) for r in rows]),
        "weights": json.dumps(weights),
        "local": False,
    }
