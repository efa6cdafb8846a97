"""Trials run outside varisk (task ``external``): `varisk ask` proposes, `varisk tell` records.

The learning loop of `varisk_cli.runner` (propose → execute → store) is cut at the store. ``ask``
is the runner's `propose_decision` with its proposals stored as *pending records*
(``pending/<trial>``: θ, seed, phase, decision, criterion, κ, the proposal's info) and the
decision's model snapshot stored as ``models/<decision>``, in one index swap; ``tell`` stores the
answer in the record (``told_<trial>.h5`` replaces ``trial_<trial>.h5`` in one swap), and then
every told record that continues the trials table goes into a shard through the runner's
`record_trials` — the very rows `varisk run` would write. Nothing lives in memory between the
two: every ask restores the algorithm from the store as `--resume` does (`restore_algorithm`),
so a crash between them loses nothing, and an ask after a crash hands out the same pending trial.

Decisions. A decision proposes what `varisk run` proposes at that trial index: a random phase's
trials at once, a model phase's batch of ``algorithm.batch`` (or of Q when `ask -n Q` asks for
more: the same batch machinery), with the rng of (seed, decision). ``ask`` hands out the
outstanding trials first (asked ones, then proposed ones, by id); only when it needs more does
it make a new decision, with the outstanding trials entered as fantasies (bo, vbo; a random
phase needs no data). An algorithm that needs the answers first (RSSGD's update, CMA-ES's
generation) gets none until they are told. So a loop of one ask and one tell gives the trials
table of `varisk run` with the same config and seed.

Abandoned trials (`tell --abandon`) become error rows (NaN cost, ``failed``, the note in
``error``) that do not count against the budget: the phase proposes a replacement at the next
decision. Once the learning trials are told, the runner's `finish` makes the end-of-run steps;
its ``evaluation`` step hands out the rollouts of the picks as pending records of kind
``evaluation`` (ids after the learning trials, seeds of `offline.evaluation_seeds`), stored as an
ordinary evaluation when all are told. `varisk evaluate` on an external run does the same.

Writers. ``ask``, ``tell`` and ``evaluate`` hold the run lock while they write (seconds at most:
a proposal fits a model), and wait `LOCK_WAIT_S` for it, so two tells at once both succeed, one
after the other. Every change of ``run.h5`` is one atomic swap under the index lock, so readers
(`report`, `reselect`, `ls`) see the run before or after a tell, never half of one, and a kill
at any instant leaves the previous state (`RunStore.settle` then drops what a killed writer left).
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.store.schema import PENDING_ASKED

EXTERNAL = "external"
#: Seconds ask/tell wait for another writer of the run (a tell, an ask fitting a model, evaluate).
LOCK_WAIT_S = 120.0
#: Root attribute: JSON ``{trial id: time handed out}`` of the trials asked and not yet told.
ASKED = PENDING_ASKED
#: Root attribute: one past the highest trial id a pending record ever had.
NEXT_ID = "next_trial_id"
WAITING, COMPLETE = "waiting", "complete"

Note = Callable[[str], None]


@dataclass
class Pending:
    """One pending record as `ask` hands it out (see docs/external-trials.md)."""

    trial: int
    kind: str  # learning | evaluation
    theta: np.ndarray  # (D,), physical units
    seed: int
    phase: int | None
    criterion: str
    kappa: float
    label: str | None
    told: bool = False
    abandoned: bool = False
    asked: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self, theta_names: Sequence[str]) -> dict[str, Any]:
        out: dict[str, Any] = {"trial": self.trial, "theta": dict(zip(theta_names, map(float, self.theta), strict=True)),
                               "seed": self.seed, "kind": self.kind, "phase": self.phase, "criterion": self.criterion,
                               "label": self.label, "status": "pending"}
        if self.kind == "evaluation":
            out.update({"selection": self.extra["selection"], "evaluation": self.extra["evaluation"],
                        "kappa": None if math.isnan(self.kappa) else self.kappa,
                        "repeat": self.extra["repeat"] + 1, "repeats": self.extra["repeats"]})
        return out


def _pending_of(rec: Mapping[str, Any], asked: Mapping[str, str]) -> Pending:
    kind = str(rec["kind"])
    extra = {k: int(rec[k]) for k in ("decision", "batch_size", "evaluation", "selection", "policy", "repeat", "repeats")
             if k in rec}
    label = str(rec.get("label", "")) or None
    return Pending(trial=int(rec["trial"]), kind=kind, theta=np.asarray(rec["theta"], dtype=float), seed=int(rec["seed"]),
                   phase=int(rec["phase"]) if kind == "learning" else None, criterion=str(rec["criterion"]),
                   kappa=float(rec["kappa"]), label=label, told=bool(int(rec.get("told_flag", 0))),
                   abandoned=bool(int(rec.get("abandoned", 0))), asked=asked.get(str(int(rec["trial"]))), extra=extra)


def _asked(store: Any) -> dict[str, str]:
    try:
        out = json.loads(str(store.attrs.get(ASKED, "{}")))
    except ValueError:
        return {}
    return {str(k): str(v) for k, v in out.items()} if isinstance(out, dict) else {}


def is_external(store: Any) -> bool:
    return str(store.attrs.get("task")) == EXTERNAL


def pending_summary(store: Any) -> dict[str, Any]:
    """``{"pending": trials asked and not told, "oldest": when the oldest was asked, "age_s": its age}``."""
    import datetime as dt

    asked = _asked(store)
    if not asked:
        return {"pending": 0, "oldest": None, "age_s": None}
    oldest = min(asked.values())
    try:
        age = (dt.datetime.now(dt.timezone.utc) - dt.datetime.fromisoformat(oldest)).total_seconds()
    except ValueError:
        age = math.nan
    return {"pending": len(asked), "oldest": oldest, "age_s": age}


def format_age(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "?"
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if seconds >= size:
            return f"{seconds / size:.1f} {unit}"
    return f"{seconds:.0f} s"


class ExternalRun:
    """An external run opened by a writer that holds its run lock: the store and what the config builds."""

    def __init__(self, store: Any) -> None:
        from varisk_cli.factory import make_algorithm, make_policy, phase_specs
        from varisk_cli.offline import stored_config

        self.store = store
        self.cfg = stored_config(store)
        self.policy = make_policy(self.cfg.to_dict()["policy"])
        self.algorithm = make_algorithm(self.cfg, self.policy)
        self.phases = phase_specs(self.cfg)
        self.budget = sum(p.trials for p in self.phases)
        self.weights = dict(self.cfg.cost.weights or {})
        self.term_names = list(self.weights)
        self.params = self.cfg.to_dict()["task"]["params"]
        self.why_none = ""  # why an ask handed out fewer trials than asked for

    def records(self) -> dict[int, dict[str, Any]]:
        return {i: self.store.pending(i) for i in self.store.pending_ids()}

    def counted_rows(self) -> int:
        """Rows of the trials table that count against the budget (abandoned ones do not)."""
        return sum(1 for s in self.store.trials()["rollout_info"] if not json.loads(s or "{}").get("abandoned"))

    def next_id(self, records: Mapping[int, Any]) -> int:
        stored = int(self.store.attrs.get(NEXT_ID, 0))
        return max([stored, self.store.n_trials, *(i + 1 for i in records)])


# -- ask ---------------------------------------------------------------------------------------

def ask(run_dir: Path, n: int = 1, *, cfg: Any = None, wait: float = LOCK_WAIT_S, note: Note | None = None,
        invocation: dict[str, str] | None = None) -> tuple[list[Pending], Any]:
    """Hand out up to ``n`` trials of the external run in ``run_dir`` (created from ``cfg`` when it
    does not exist yet); returns (trials in id order, the store). No trials: the run is complete,
    or (``why_none``) its algorithm needs the outstanding trials told first."""
    from varisk_cli.store.lock import RunLock
    from varisk_cli.store.schema import LOCK

    if n < 1:
        raise UserError("-n", "ask for at least one trial", "e.g. -n 4", n)
    made = _make_folder(run_dir, cfg)
    try:
        with RunLock(run_dir / LOCK, wait=wait, command="varisk ask", note=note):
            run = _open(run_dir, cfg, invocation or {})
            made = False
            problem = advance(run)
            if problem:
                raise UserError("task", f"no trial can be learned from: {problem}",
                                "check what the trials report, then start a new run under another name")
            out = _hand_out(run, n)
            if not out and run.store.attrs.get("status") != COMPLETE and not run.why_none:
                run.why_none = "no trial is left to propose"
            return out, run
    finally:
        if made:
            _remove_if_empty(run_dir)


def ask_open(run_dir: Path, cfg: Any, *, wait: float = LOCK_WAIT_S, invocation: dict[str, str] | None = None) -> Any:
    """The store of the external run of ``cfg`` at ``run_dir``, created (status ``waiting``) when new."""
    from varisk_cli.store.lock import RunLock
    from varisk_cli.store.schema import LOCK

    made = _make_folder(run_dir, cfg)
    try:
        with RunLock(run_dir / LOCK, wait=wait, command="varisk ask", note=None):
            run = _open(run_dir, cfg, invocation or {})
            made = False
            return run.store
    finally:
        if made:
            _remove_if_empty(run_dir)


def _make_folder(run_dir: Path, cfg: Any) -> bool:
    from varisk_cli.store.run import is_run

    if cfg is None:
        if not is_run(run_dir):
            raise UserError("RUN", f"{run_dir} is not a varisk run", "give the run folder, or the config to start it: "
                            "varisk ask CONFIG")
        return False
    if cfg.task.name != EXTERNAL:
        raise UserError("task.name", f"`varisk ask` hands out the trials of an `external` task; this config's task "
                        f"is {cfg.task.name!r}, which varisk runs itself", "use `varisk run CONFIG`")
    from varisk_cli.runner import _check_writable, make_run_dir

    _check_writable(run_dir)
    return make_run_dir(run_dir)


def _remove_if_empty(run_dir: Path) -> None:
    import shutil

    from varisk_cli.store.schema import INDEX_LOCK, LOCK

    if run_dir.is_dir() and all(c.name in (LOCK, INDEX_LOCK) for c in run_dir.iterdir()):
        shutil.rmtree(run_dir, ignore_errors=True)


def _open(run_dir: Path, cfg: Any, invocation: dict[str, str]) -> ExternalRun:
    """Under the run lock: open the run, or create it from ``cfg`` on first use."""
    import yaml

    from varisk_cli.config import parse
    from varisk_cli.factory import build_task, make_policy, task_spec
    from varisk_cli.runner import _first_difference, _leftovers_only, create_store
    from varisk_cli.store.run import RunStore, is_run

    if not is_run(run_dir):
        if cfg is None:
            raise UserError("RUN", f"{run_dir} is not a varisk run", "give the config to start it: varisk ask CONFIG")
        if any(run_dir.iterdir()) and not _leftovers_only(run_dir):
            raise UserError("output", f"{run_dir} is a folder that is not empty and holds no run",
                            "change `name`/output.dir (or --out)")
        policy = make_policy(cfg.to_dict()["policy"])
        store = create_store(cfg, run_dir, build_task(task_spec(cfg)), policy, invocation, status=WAITING)
        return ExternalRun(store)
    store = RunStore.open(run_dir)
    if not is_external(store):
        raise UserError("RUN", f"{run_dir} is a run of task {store.attrs.get('task')!r}, which varisk runs itself; "
                        "ask and tell serve `external` runs", "use `varisk run CONFIG --resume` for it")
    if cfg is not None:
        old = parse(yaml.safe_load(store.config_yaml)).comparable()
        if old != cfg.comparable():
            raise UserError("CONFIG", f"the config differs from the one stored in {run_dir} (first difference: "
                            f"{_first_difference(old, cfg.comparable())})",
                            "ask with the run folder (varisk ask RUN), or start a new run under another name")
    return ExternalRun(store)


def _hand_out(run: ExternalRun, n: int) -> list[Pending]:
    asked = _asked(run.store)
    while True:
        records = run.records()
        untold = [_pending_of(r, asked) for r in records.values() if not int(r.get("told_flag", 0))]
        order = sorted(untold, key=lambda p: (p.asked is None, p.trial))
        if len(order) >= n or not _propose(run, n - len(order), records):
            break
    chosen = sorted(order[:n], key=lambda p: p.trial)
    new = [p for p in chosen if p.asked is None]
    if new:
        from varisk_cli.store.run import now_iso

        stamp = now_iso()
        for p in new:
            p.asked = stamp
            asked[str(p.trial)] = stamp
        run.store.update_attrs({ASKED: json.dumps(asked)})
    return chosen


def _propose(run: ExternalRun, need: int, records: Mapping[int, Mapping[str, Any]]) -> bool:
    """Make the next learning decision (pending records + its snapshot, one swap); False when none
    can be made now (budget proposed, learning over, or the algorithm waits for answers)."""
    from varisk_cli.runner import _jsonable, _phase_at, propose_decision, restore_algorithm
    from varisk_cli.seeding import rollout_seed
    from varisk_cli.store.run import now_iso

    store = run.store
    if any(str(r["kind"]) == "evaluation" for r in records.values()) or store.end_steps():
        return False
    learning = [r for r in records.values() if str(r["kind"]) == "learning"]
    decision = store.n_trials + len(learning)
    counted = run.counted_rows() + sum(1 for r in learning if not int(r.get("abandoned", 0)))
    where = _phase_at(run.phases, counted)
    if where is None:
        return False
    phase = where[0]
    outstanding = [r for r in learning if not int(r.get("abandoned", 0))]
    if outstanding and not (run.algorithm.takes_pending or phase.criterion == "random"):
        ids = ", ".join(str(int(r["trial"])) for r in outstanding)
        run.why_none = (f"{run.algorithm.name} proposes its next trial from the costs of trial(s) {ids}: "
                        "tell them first")
        return False
    restore_algorithm(run.algorithm, store, decision)
    fantasies = np.array([np.asarray(r["theta"], dtype=float) for r in outstanding]) if outstanding else None
    # Trials of earlier decisions still pending enter as fantasies with the config's lie (the
    # batch machinery keeps every member apart from them and from each other, fantasies.py).
    made = propose_decision(run.cfg, store, run.algorithm, run.policy, decision, counted, fantasies, batch=need)
    assert made is not None
    phase, proposals, snapshot = made
    stamp = now_iso()
    recs = [{"trial": decision + i, "kind": "learning", "theta": np.asarray(p.theta, dtype=float),
             "seed": rollout_seed(run.cfg.seed, decision + i), "phase": phase.index, "decision": decision,
             "batch_size": len(proposals), "criterion": p.criterion, "kappa": float(p.kappa),
             "info": json.dumps(_jsonable(p.info)), "label": "", "proposed": stamp, "told_flag": 0}
            for i, p in enumerate(proposals)]
    store.add_pending(recs, {decision: snapshot} if snapshot is not None else {},
                      {NEXT_ID: max(run.next_id(records), decision + len(recs)), "status": WAITING})
    return True


# -- tell --------------------------------------------------------------------------------------

def tell(run_dir: Path, trial: int, *, terms: Mapping[str, float] | None = None, cost: float | None = None,
         failed: bool = False, abandon: bool = False, note_text: str = "",
         series: Mapping[str, np.ndarray] | Path | None = None,
         wait: float = LOCK_WAIT_S, note: Note | None = None) -> tuple[dict[str, Any], Any]:
    """Record the answer to pending trial ``trial`` (or abandon it); returns (what was told, store).

    ``series``: name -> array (T,), or a CSV/NPZ file (`read_series`). A run whose config has
    ``output.series: false`` stores none: the series is then neither read nor checked, the
    terms are recorded all the same, ``series_stored`` in the result is false and ``note`` says
    why — a trial's measured terms are never refused for a series the run was not set up to keep.

    Raises UserError, with nothing written, for a trial that is not asked and untold, for terms
    that are unknown, missing, NaN or inf, and for series the config does not declare."""
    from varisk_cli.offline import stored_config
    from varisk_cli.store.lock import RunLock
    from varisk_cli.store.run import RunStore, now_iso
    from varisk_cli.store.schema import LOCK

    store = RunStore.open(run_dir)
    if not is_external(store):
        raise UserError("RUN", f"{run_dir} is a run of task {store.attrs.get('task')!r}; `varisk tell` records the "
                        "trials of an `external` run", "give the folder of a run started with `varisk ask CONFIG`")
    given = isinstance(series, Path) or bool(series)
    if abandon and (terms or cost is not None or failed or given):
        raise UserError("--abandon", "an abandoned trial produced no cost, so it takes no --term, --cost, --failed "
                        "or --series", "give only --abandon [--note TEXT]")
    keeps = bool(stored_config(store).output.series)  # fixed when the run started
    data = (read_series(series) if isinstance(series, Path) else dict(series or {})) if given and keeps else {}
    with RunLock(store.dir / LOCK, wait=wait, command="varisk tell", note=note):
        run = ExternalRun(RunStore.open(run_dir))
        run.store.settle()
        rec = _told_target(run, trial)
        values = {} if abandon else _check_terms(run, terms, cost)
        kept = {} if abandon else _check_series(run, data)
        is_failed = bool(failed)
        failure_term = str(run.params.get("failure_term") or "")
        if failure_term and not abandon and values[failure_term] != 0:
            is_failed = True
        asked = _asked(run.store)
        told = {**rec, "told_flag": 1, "told": now_iso(), "asked": asked.pop(str(trial), ""),
                "terms": np.array([values.get(t, math.nan) for t in run.term_names], dtype=float),
                "failed": int(is_failed or abandon), "abandoned": int(abandon), "note": note_text}
        run.store.answer_pending(told, kept, {ASKED: json.dumps(asked)})
        problem = advance(run)
        out: dict[str, Any] = {"trial": trial, "status": "abandoned" if abandon else "told", "kind": str(rec["kind"]),
               "failed": bool(is_failed or abandon), "run_status": str(run.store.attrs.get("status"))}
        if not abandon:
            out["terms"] = values
            out["cost"] = float(sum(run.weights[t] * values[t] for t in run.term_names))
        if given:
            out["series_stored"] = keeps
        if problem:
            out["problem"] = problem
    if given and not keeps and note is not None:
        what = f"--series {series}" if isinstance(series, Path) else "the series"
        note(f"{what} was not stored: the run's config has output.series: false (fixed when the run started), so "
             f"tell neither reads nor keeps series; trial {trial}'s terms are recorded. A run that keeps series "
             "starts from a config with output.series: true")
    return out, run.store


def _told_target(run: ExternalRun, trial: int) -> dict[str, Any]:
    store = run.store
    if trial not in store.pending_ids():
        if 0 <= trial < store.n_trials:
            raise UserError("TRIAL", f"trial {trial} was told already (it is row {trial} of the trials table)",
                            f"`varisk show {store.dir} --trial {trial}` shows what was recorded; a trial is told once")
        if trial in _evaluated_ids(store):
            raise UserError("TRIAL", f"evaluation rollout {trial} was told already", "a trial is told once")
        raise UserError("TRIAL", f"trial {trial} was never asked", f"`varisk ask {store.dir}` hands out the next trial")
    rec = store.pending(trial)
    if int(rec.get("told_flag", 0)):
        raise UserError("TRIAL", f"trial {trial} was told already (its answer waits for an earlier trial's to be "
                        "stored in order)", "a trial is told once; tell the earlier pending trials")
    if str(trial) not in _asked(store):
        raise UserError("TRIAL", f"trial {trial} was proposed but not asked yet",
                        f"`varisk ask {store.dir} -n N` hands out more trials at once")
    return rec


def _evaluated_ids(store: Any) -> set[int]:
    ids: set[int] = set()
    for eid in store.evaluation_ids():
        ev = store.evaluation(eid)
        if "trials" in ev:
            ids |= {int(i) for i in np.asarray(ev["trials"]).ravel()}
    return ids


def _check_terms(run: ExternalRun, terms: Mapping[str, float] | None, cost: float | None) -> dict[str, float]:
    names = run.term_names
    if cost is not None:
        if terms:
            raise UserError("--cost", "give either --cost or --term NAME=VALUE, not both", f"e.g. --term {names[0]}=1.5")
        if len(names) != 1:
            raise UserError("--cost", f"the task reports {len(names)} terms ({', '.join(names)}), so one --cost "
                            "cannot say which", "give each as --term NAME=VALUE")
        terms = {names[0]: cost}
    terms = dict(terms or {})
    for k in terms:
        if k not in names:
            raise UserError(f"--term {k}", f"the run has no cost term {k!r}", f"its terms (task.params.terms): {', '.join(names)}")
    for k in names:
        if k not in terms:
            raise UserError(f"--term {k}", f"term {k!r} is missing", "give every term: " + " ".join(f"--term {t}=VALUE" for t in names))
        v = terms[k]
        if not isinstance(v, numbers.Real) or isinstance(v, (bool, np.bool_)) or not math.isfinite(float(v)):
            raise UserError("--cost" if cost is not None else f"--term {k}", f"the value of {k!r} must be a finite number, not {v!r}",
                            "a trial that gave no cost is told with --abandon; a failed episode with its terms and --failed")
    return {k: float(terms[k]) for k in names}


def _check_series(run: ExternalRun, series: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    declared = list(run.params.get("series") or [])
    out: dict[str, np.ndarray] = {}
    for k, v in series.items():
        if not isinstance(k, str) or not k.strip() or "/" in k or k.strip(".") == "":
            # each column is a dataset rollouts/<trial>/<name>: '/' would nest groups, '' and '.' fail
            raise UserError("--series", f"column name {k!r} cannot name a stored series",
                            "name every column with letters, digits, '_', '-' or '.' (no '/'), e.g. t,current")
        if declared and k not in declared:
            raise UserError("--series", f"column {k!r} is not a declared series", f"task.params.series: {', '.join(declared)}")
        out[k] = np.asarray(v)
        if out[k].dtype.kind not in "biuf" or out[k].ndim < 1:
            raise UserError("--series", f"column {k!r} is not an array of numbers (dtype {out[k].dtype}, shape "
                            f"{out[k].shape})", "give each column as a 1-D array of numbers, one per sample")
    if series:
        for k in declared:
            if k not in out:
                raise UserError("--series", f"series {k!r} (declared in task.params.series) is missing from the file",
                                f"give every column: {', '.join(declared)}")
    lengths = {k: len(v) for k, v in out.items()}
    if len(set(lengths.values())) > 1:  # columns of one log: one value per sample each
        raise UserError("--series", "the columns have different lengths (" + ", ".join(f"{k}: {n}" for k, n in
                        lengths.items()) + ")", "give every column one value per sample of the trial's log")
    return out


def read_series(path: Path) -> dict[str, np.ndarray]:
    """Named columns of a CSV file (a header row, then numbers) or arrays of an NPZ file."""
    if not path.is_file():
        raise UserError("--series", f"{path} is not a file", "give a CSV file with a header row, or an NPZ file")
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                out = {k: np.asarray(z[k]) for k in z.files}
        except (OSError, ValueError) as exc:
            raise UserError("--series", f"{path} does not read as NPZ: {exc}", "save it with numpy.savez") from None
    else:
        import csv

        try:
            with open(path, newline="") as fh:
                rows = list(csv.reader(fh))
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError("--series", f"{path} does not read as CSV: {exc}", "give a text CSV file") from None
        if not rows or not rows[0]:
            raise UserError("--series", f"{path} has no header row", "the first row names the columns, e.g. t,current")
        header = [h.strip() for h in rows[0]]
        twice = sorted({h for h in header if header.count(h) > 1})
        if twice:
            raise UserError("--series", f"{path}: the header names {', '.join(map(repr, twice))} more than once",
                            "name every column once")
        try:
            data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float).reshape(-1, len(header))
        except ValueError as exc:
            raise UserError("--series", f"{path}: every row after the header must hold {len(header)} numbers ({exc})",
                            "fix the file") from None
        out = {h: data[:, i] for i, h in enumerate(header)}
    if not out:
        raise UserError("--series", f"{path} holds no columns", "give at least one named column")
    for k, v in out.items():
        if v.dtype.kind not in "biuf":
            raise UserError("--series", f"column {k!r} of {path} is not numeric", "store numbers only")
    return out


# -- settling: what every ask and tell does first and last -----------------------------------------

def advance(run: ExternalRun) -> str:
    """Store every told record that continues the trials table, complete the evaluations whose
    rollouts are all told, make the end-of-run steps once learning is told, set the status.
    Returns a problem to report ('' when none)."""
    store = run.store
    store.settle()
    _flush(run)
    _complete_evaluations(run)
    problem = ""
    records = run.records()
    learning_left = any(str(r["kind"]) == "learning" for r in records.values())
    if not learning_left and run.counted_rows() >= run.budget and store.attrs.get("status") != COMPLETE:
        problem = _finish(run)
        records = run.records()
    if problem:
        return problem
    done = not records and run.counted_rows() >= run.budget and _end_done(run)
    status = COMPLETE if done else WAITING
    if store.attrs.get("status") != status:
        store.set_status(status)
    return ""


def _end_done(run: ExternalRun) -> bool:
    steps = run.store.end_steps()
    need = ["model", "final"]
    if run.cfg.evaluation.kappas:
        need.append("selection")
        if run.cfg.evaluation.repeats > 0:
            need.append("evaluation")
    return all(k in steps for k in need)


def _finish(run: ExternalRun) -> str:
    from varisk_cli.runner import _check_not_all_failed, finish, restore_algorithm

    try:
        _check_not_all_failed(run.store)
    except UserError as exc:
        return exc.message
    restore_algorithm(run.algorithm, run.store, run.store.n_trials)
    finish(run.cfg, run.store, run.algorithm, None, None, None,
           evaluate=lambda sid: _request_end_evaluation(run, sid))
    return ""


def _flush(run: ExternalRun) -> None:
    """Told learning records that continue the trials table → shards, one per decision."""
    from varisk_cli.algorithms.base import Proposal
    from varisk_cli.runner import record_trials

    store = run.store
    while True:
        n = store.n_trials
        group: list[dict[str, Any]] = []
        ids = set(store.pending_ids())
        k = n
        while k in ids:
            rec = store.pending(k)
            if str(rec["kind"]) != "learning" or not int(rec.get("told_flag", 0)):
                break
            if group and int(rec["decision"]) != int(group[0]["decision"]):
                break
            group.append(rec)
            k += 1
        if not group:
            return
        proposals = [Proposal(theta=np.asarray(r["theta"], dtype=float), criterion=str(r["criterion"]),
                              kappa=float(r["kappa"]), info=json.loads(str(r["info"]) or "{}")) for r in group]
        rollouts = [_rollout(run, r) for r in group]
        seconds = sum(_seconds(r) for r in group)
        first = group[0]
        record_trials(run.cfg, store, run.weights, run.term_names, [int(r["trial"]) for r in group], proposals,
                      rollouts, [int(r["seed"]) for r in group], int(first["phase"]), int(first["decision"]),
                      int(first["batch_size"]), seconds, {}, status=WAITING, answered=[int(r["trial"]) for r in group])


def _rollout(run: ExternalRun, rec: Mapping[str, Any]) -> Any:
    from varisk_cli.tasks.base import Rollout

    terms = np.asarray(rec["terms"], dtype=float)
    note = str(rec.get("note", ""))
    abandoned = bool(int(rec.get("abandoned", 0)))
    info: dict[str, Any] = {}
    if abandoned:
        info["abandoned"] = True
    if note:
        info["note"] = note
    series = run.store.pending_series(int(rec["trial"]))
    return Rollout(terms=dict(zip(run.term_names, map(float, terms), strict=True)), series=series,
                   failed=bool(int(rec["failed"])), error=f"abandoned: {note or 'no cost'}" if abandoned else "",
                   info=info)


def _seconds(rec: Mapping[str, Any]) -> float:
    import datetime as dt

    try:
        a = dt.datetime.fromisoformat(str(rec.get("asked") or rec["proposed"]))
        b = dt.datetime.fromisoformat(str(rec["told"]))
    except (KeyError, ValueError):
        return 0.0
    return max(0.0, (b - a).total_seconds())


# -- evaluation rollouts --------------------------------------------------------------------------

def _request_end_evaluation(run: ExternalRun, sid: int) -> None:
    """The ``evaluation`` end-of-run step of an external run: its rollouts as pending records (once)."""
    if any(str(r.get("step", "")) == "evaluation" for r in run.records().values()):
        return
    request_evaluation(run, sid=sid, repeats=run.cfg.evaluation.repeats, step="evaluation")


def request_evaluation(run: ExternalRun, *, sid: int | None = None, thetas: np.ndarray | None = None,
                       labels: list[str] | None = None, repeats: int, weights: Mapping[str, float] | None = None,
                       step: str = "") -> tuple[int, list[int]]:
    """Pending evaluation rollouts of a selection's policies (or of ``thetas`` (P, D)), ``repeats``
    each, with the seeds `varisk evaluate` would use; returns (evaluation id, trial ids)."""
    from varisk_cli.offline import END_EVALUATION_KEY, check_thetas, evaluation_seeds, selection_policies
    from varisk_cli.store.run import now_iso

    store = run.store
    records = run.records()
    if sid is not None:
        thetas, labels, weights = selection_policies(store, sid, weights)
        sel = store.selection(sid)
        crit = json.loads(str(sel.get("criterion", "[]")))
        kappas = np.atleast_1d(np.asarray(sel.get("kappa", np.full(len(thetas), np.nan)), dtype=float))
    else:
        assert thetas is not None and labels is not None
        check_thetas(store, thetas)
        crit, kappas = [], np.full(len(thetas), np.nan)
    eid = max([*store.evaluation_ids(), *(int(r["evaluation"]) for r in records.values() if "evaluation" in r)],
              default=-1) + 1
    # an end-of-run evaluation's seeds are those of evaluation 0, as the runner's (offline.END_EVALUATION_KEY)
    seeds = evaluation_seeds(run.cfg.seed, END_EVALUATION_KEY if step else eid, len(thetas), repeats)
    first = run.next_id(records)
    stamp = now_iso()
    recs = []
    for p in range(len(thetas)):
        for j in range(repeats):
            recs.append({"trial": first + p * repeats + j, "kind": "evaluation", "theta": np.asarray(thetas[p], dtype=float),
                         "seed": seeds[p * repeats + j], "phase": -1, "evaluation": eid,
                         "selection": -1 if sid is None else int(sid), "policy": p, "repeat": j, "repeats": repeats,
                         "label": labels[p], "labels": json.dumps(labels),
                         "criterion": str(crit[p]) if p < len(crit) else "given",
                         "kappa": float(kappas[p]), "step": step, "weights": json.dumps(dict(weights or {})),
                         "info": "{}", "proposed": stamp, "told_flag": 0})
    store.add_pending(recs, {}, {NEXT_ID: first + len(recs), "status": WAITING})
    return eid, [int(r["trial"]) for r in recs]


def _complete_evaluations(run: ExternalRun) -> None:
    """Store each evaluation whose rollouts are all told; hand out again those abandoned."""
    from varisk_cli.offline import evaluation_record
    from varisk_cli.store.run import now_iso

    store = run.store
    records = run.records()
    by_eid: dict[int, list[dict[str, Any]]] = {}
    for r in records.values():
        if str(r["kind"]) == "evaluation":
            by_eid.setdefault(int(r["evaluation"]), []).append(r)
    for eid, recs in sorted(by_eid.items()):
        first = recs[0]
        repeats, labels = int(first["repeats"]), json.loads(str(first["labels"]))
        slots: dict[tuple[int, int], list[dict[str, Any]]] = {}
        for r in sorted(recs, key=lambda r: int(r["trial"])):
            slots.setdefault((int(r["policy"]), int(r["repeat"])), []).append(r)
        again = []
        answer: dict[tuple[int, int], dict[str, Any]] = {}
        for key, rs in slots.items():
            live = [r for r in rs if not int(r.get("abandoned", 0))]
            if not live:
                again.append({**{k: v for k, v in rs[-1].items() if k not in _TOLD_KEYS}, "told_flag": 0,
                              "proposed": now_iso()})
            elif int(live[-1].get("told_flag", 0)):
                answer[key] = live[-1]
        if again:
            nxt = run.next_id(records)
            for i, r in enumerate(again):
                r["trial"] = nxt + i
            store.add_pending(again, {}, {NEXT_ID: nxt + len(again)})
            records = run.records()
            continue
        if len(answer) < len(labels) * repeats:
            continue
        order = [answer[(p, j)] for p in range(len(labels)) for j in range(repeats)]
        thetas = np.array([np.asarray(answer[(p, 0)]["theta"], dtype=float) for p in range(len(labels))])
        rollouts = [_rollout(run, r) for r in order]
        weights = json.loads(str(first.get("weights", "{}"))) or None
        sid = int(first["selection"])
        record, series = evaluation_record(store, thetas, labels, repeats, rollouts, [int(r["seed"]) for r in order],
                                           None if sid < 0 else sid, weights)
        record["trials"] = np.array([int(r["trial"]) for r in order], dtype=np.int64).reshape(len(labels), repeats)
        record["abandoned"] = json.dumps([{"trial": int(r["trial"]), "policy": int(r["policy"]), "repeat": int(r["repeat"]),
                                           "note": str(r.get("note", ""))} for r in recs if int(r.get("abandoned", 0))])
        record["external"] = True
        step = str(first.get("step", "")) or None
        store.add_evaluation(record, series if run.cfg.output.series else {}, step=step, eid=eid,
                             answered=[int(r["trial"]) for r in recs])


_TOLD_KEYS = ("told", "asked", "terms", "failed", "abandoned", "note", "told_flag")

