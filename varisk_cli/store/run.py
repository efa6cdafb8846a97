"""A run folder: create, open, append trials shard by shard, rebuild after a crash, read back.

Only `varisk_cli.store.hdf5` touches HDF5; this module knows the folder layout (schema.py) and
turns what is stored into `History` and plain dicts for the rest of varisk.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.algorithms.base import History
from varisk_cli.errors import UserError
from varisk_cli.store import hdf5
from varisk_cli.store.lock import IndexLock, run_lock_held
from varisk_cli.store.schema import (
    END_STEPS,
    EVALUATIONS,
    INDEX,
    INDEX_LOCK,
    LOCK,
    MODELS,
    PENDING,
    PENDING_ASKED,
    QUARANTINE,
    SCHEMA_NAME,
    SCHEMA_VERSION,
    SELECTIONS,
    SHARDS,
    SIDECAR,
    TMP_SUFFIX,
)

_SHARD_RE = re.compile(r"^shard_(\d{6})\.h5$")


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _not_a_run(path: Path, why: str) -> UserError:
    return UserError("RUN", f"{path} is not a readable varisk run: {why}",
                     "give the folder `varisk run` wrote (it holds run.h5); `varisk ls` lists runs")


def _damaged_index(path: Path, why: str) -> UserError:
    return UserError("RUN", f"the index {path / INDEX} of this run is damaged: {why}",
                     f"`varisk repair {path}` rebuilds it from the shards and record files (so does "
                     "`varisk run CONFIG --resume`, which then also runs what is missing)")


def _sidecar_digest(data: Mapping[str, Any]) -> str:
    body = {k: v for k, v in data.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, ensure_ascii=False).encode()).hexdigest()


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON to ``path`` by temporary file, fsync, rename, folder fsync (a full disk raises
    `StoreFull` and leaves the old file)."""
    from varisk_cli.errors import StoreFull

    tmp = path.with_name(path.name + TMP_SUFFIX)
    try:
        with open(tmp, "w") as fh:
            json.dump(data, fh, indent=1, sort_keys=True, ensure_ascii=False)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.errno in (28, 122):  # ENOSPC, EDQUOT
            raise StoreFull(path) from None
        raise
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


#: (folder, index group, root object in the file, file prefix) of the record files of a run.
_RECORDS = ((MODELS, "models", "/model", "model"), (SELECTIONS, "selections", "/selection", "sel"),
            (EVALUATIONS, "evaluations", "/evaluation", "eval"))


class RunStore:
    """A run folder (see schema.py). Construct with `create` or `open`."""

    def __init__(self, run_dir: Path) -> None:
        self.dir = Path(run_dir)
        self.index_path = self.dir / INDEX
        self._index: dict[str, Any] | None = None
        self._next_shard: int | None = None
        self._n: int | None = None
        self._attrs_only: dict[str, Any] | None = None
        self._weight_vec: list[float] | None = None
        self.lock = IndexLock(self.dir / INDEX_LOCK)

    # -- lifecycle -------------------------------------------------------------------------
    @classmethod
    def create(cls, run_dir: Path, *, name: str, config_yaml: str, config_hash: str, seed: int,
               task: str, algorithm: str, theta_names: list[str], term_names: list[str],
               weights: Mapping[str, float], provenance: Mapping[str, str], status: str = "running") -> RunStore:
        import varisk_cli

        store = cls(run_dir)
        (store.dir / SHARDS).mkdir(parents=True, exist_ok=True)
        attrs: dict[str, Any] = {
            "schema": SCHEMA_NAME, "schema_version": SCHEMA_VERSION, "varisk_version": varisk_cli.__version__,
            "created": now_iso(), "name": name, "config": config_yaml, "config_hash": config_hash,
            "seed": seed, "task": task, "algorithm": algorithm, "status": status, "n_trials": 0,
            "provenance": json.dumps(dict(provenance)),
        }
        for k, v in provenance.items():
            attrs[f"prov_{k}"] = v
        with store.lock:
            store._write_sidecar(attrs, (theta_names, term_names, [weights[t] for t in term_names]))
            hdf5.create_index(store.index_path, attrs, theta_names, term_names, weights)
        return store

    @classmethod
    def open(cls, run_dir: str | Path, *, repair: bool = False) -> RunStore:
        """Open an existing run for reading (raises UserError for anything that is not one).

        With ``repair`` (what `--resume` uses) a damaged trials table is accepted as long as the
        root attributes read; `rebuild_index` then re-creates the table from the shards.
        """
        path = Path(run_dir)
        if path.is_file() and path.name == INDEX:
            path = path.parent
        if not path.exists():
            raise UserError("RUN", f"{path} does not exist", "give the folder of a run; `varisk ls` lists runs")
        store = cls(path)
        why = ""
        attrs: dict[str, Any] = {}
        if not store.index_path.is_file():
            why = "there is no run.h5 in it"
        elif not hdf5.is_hdf5(store.index_path):
            why = "run.h5 is truncated or is not an HDF5 file"
        else:
            try:
                # the version first: a newer schema may check its attributes differently
                attrs = hdf5.read_attrs(store.index_path, verify=False)
            except hdf5.CorruptStore as exc:
                why = f"run.h5 is truncated or corrupted ({str(exc).removeprefix(f'{store.index_path}: ')})"
        if not why:
            _check_version(path, attrs)
            try:
                attrs = hdf5.read_attrs(store.index_path)
            except hdf5.CorruptStore as exc:
                why = f"run.h5 is corrupted ({str(exc).removeprefix(f'{store.index_path}: ')})"
        if why:
            if not store.repairable():
                raise _not_a_run(path, why)
            if not repair:
                raise UserError("RUN", f"the index {store.index_path} of this run is damaged: {why}",
                                f"`varisk repair {path}` rebuilds it from the shards, record files and run.json "
                                "(or `varisk run CONFIG --resume`, which then also runs what is missing)")
            side = store.read_sidecar()
            attrs = dict(side["attrs"]) if side else {"schema": SCHEMA_NAME, "schema_version": SCHEMA_VERSION}
            _check_version(path, attrs)
            store._attrs_only = attrs
        if store._attrs_only is not None:
            return store
        try:
            store.index()
        except hdf5.CorruptStore as exc:
            if not repair:
                raise _damaged_index(path, str(exc).removeprefix(f"{store.index_path}: ")) from None
            store._attrs_only = attrs
        return store

    def repairable(self) -> bool:
        """Whether a run whose run.h5 is missing or unreadable can be rebuilt: it has run.json
        (schema 2) or shard files."""
        return (self.dir / SIDECAR).is_file() or bool(self.shard_paths())

    # -- run.json: the root attributes a lost run.h5 is rebuilt from ----------------------------
    def read_sidecar(self) -> dict[str, Any] | None:
        """run.json if it reads and its checksum matches, else None."""
        try:
            data = json.loads((self.dir / SIDECAR).read_text())
        except (OSError, ValueError):
            return None
        if not isinstance(data, dict) or data.get("sha256") != _sidecar_digest(data) or not isinstance(data.get("attrs"), dict):
            return None
        return data

    def _write_sidecar(self, attrs: Mapping[str, Any], names: tuple[list[str], list[str], list[float]]) -> None:
        """Under the index lock, *before* the index swap that sets ``attrs``: so run.json is never
        behind run.h5 (ahead by one swap after a kill, which a rebuild reconciles with the files)."""
        data: dict[str, Any] = {"schema": SCHEMA_NAME, "attrs": {k: _jsonable(v) for k, v in attrs.items()},
                                "theta_names": list(names[0]), "term_names": list(names[1]),
                                "weights": [float(w) for w in names[2]]}
        data["sha256"] = _sidecar_digest(data)
        write_json_atomic(self.dir / SIDECAR, data)

    def _swap_attrs(self, updates: Mapping[str, Any]) -> None:
        """run.json gets the index's root attributes with ``updates`` (under the index lock)."""
        names = hdf5.read_names(self.index_path)
        if names is None:
            return
        self._write_sidecar({**hdf5.read_attrs(self.index_path), **updates}, names)

    def index(self, refresh: bool = False) -> dict[str, Any]:
        if self._index is None or refresh:
            self._index = hdf5.read_index(self.index_path)
        return self._index

    # -- attributes ------------------------------------------------------------------------
    @property
    def attrs(self) -> dict[str, Any]:
        if self._attrs_only is not None:
            return dict(self._attrs_only)
        return dict(self.index()["attrs"])

    def status(self) -> str:
        """The run's status as every reader shows it: the stored one, except that a stored
        ``running`` with no live process holding the run lock reads ``interrupted`` (its writer
        was stopped: Ctrl-C, kill -9, a crash). Other stored states (``complete``, ``failed``,
        ``waiting`` between the asks of an external run) are shown as stored."""
        stored = str(self.attrs.get("status", ""))
        if stored != "running":
            return stored
        if run_lock_held(self.dir / LOCK):
            return "running"
        # A writer sets its final status before it lets the lock go: read it again, so a run
        # that finished between the two reads is not called interrupted.
        if self._attrs_only is None:
            self._index = None
        again = str(self.attrs.get("status", ""))
        return "interrupted" if again == "running" else again

    def resume_command(self) -> str:
        """The command that continues this run: the last `varisk run` that wrote it (an
        extension's, else the first one's), with ``--resume``; else one built from the stored
        config file and overrides."""
        import shlex

        ext = json.loads(str(self.attrs.get("extensions", "[]")))
        prov = self.provenance()
        for command, cwd in ([(e.get("command", ""), e.get("cwd", "")) for e in reversed(ext)]
                             + [(prov.get("command", ""), prov.get("cwd", ""))]):
            try:
                argv = shlex.split(str(command))
            except ValueError:
                continue
            if len(argv) >= 3 and Path(argv[0]).name == "varisk" and argv[1] == "run":
                argv = ["varisk", *[a for a in argv[1:] if a not in ("--force", "--resume")], "--resume"]
                return shlex.join(_absolute_paths(argv, str(cwd), prov.get("config_file", ""), self.dir))
        overrides = json.loads(prov.get("overrides", "[]")) if prov.get("overrides") else []
        return shlex.join(["varisk", "run", prov.get("config_file", "CONFIG"), *map(str, overrides),
                           "--out", str(self.dir), "--resume"])

    def end_steps(self) -> dict[str, Any]:
        """The end-of-run steps done so far: step name -> id of what it stored, or "skipped"."""
        return _steps_of(self.attrs)

    @property
    def config_yaml(self) -> str:
        return str(self.attrs["config"])

    @property
    def n_trials(self) -> int:
        return len(self.index()["trials"]["trial"])

    def provenance(self) -> dict[str, str]:
        return dict(json.loads(self.attrs.get("provenance", "{}")))

    # -- writing trials ----------------------------------------------------------------------
    def shard_paths(self) -> list[tuple[int, Path]]:
        out = []
        for p in sorted((self.dir / SHARDS).glob("shard_*.h5")):
            m = _SHARD_RE.match(p.name)
            if m:
                out.append((int(m.group(1)), p))
        return out

    def append_shard(self, rows: Mapping[str, np.ndarray], rollouts: Mapping[int, Mapping[str, np.ndarray]],
                     models: Mapping[int, Mapping[str, Any]], status: str = "running",
                     answered: Sequence[int] = ()) -> None:
        """Write the next shard, then extend the index with its rows and links; ``answered``: the
        pending records (trial ids) the rows answer, unlinked in the same swap."""
        if self._next_shard is None or self._n is None:
            shards = self.shard_paths()
            self._next_shard = shards[-1][0] + 1 if shards else 0
            self._n = self.n_trials
        k = self._next_shard
        rows = dict(rows)
        rows["shard"] = np.full(len(rows["trial"]), k, dtype=np.int64)
        rel = f"{SHARDS}/shard_{k:06d}.h5"
        if self._weight_vec is None:
            self._weight_vec = [float(w) for w in self.index()["weights"]]
        hdf5.write_shard(self.dir / rel, rows, rollouts, models, self._weight_vec)
        n = self._n + len(rows["trial"])
        with self.lock:
            hdf5.append_index(self.index_path, rows, rel, sorted(models), {"n_trials": n, "status": status},
                              remove=[(PENDING, str(int(t))) for t in answered])
            self._drop_answered(answered)
        # Only this process writes the run (lock), so counters kept here stay true and the index
        # need not be read back after every shard (that made long runs quadratic).
        self._next_shard, self._n = k + 1, n
        self._index = None

    def set_status(self, status: str, **extra: str) -> None:
        self.update_attrs({"status": status, **extra})

    def update_attrs(self, attrs: Mapping[str, Any]) -> None:
        """Set root attributes of the index in one atomic swap (e.g. the config of an extended run)."""
        with self.lock:
            new = {**attrs, "updated": now_iso()}
            self._swap_attrs(new)
            hdf5.set_attrs(self.index_path, new)
        self._index = None

    def rebuild_index(self, theta_names: list[str] | None = None, term_names: list[str] | None = None,
                      weights: Mapping[str, float] | None = None,
                      fallback_attrs: Callable[[], Mapping[str, Any]] | None = None) -> tuple[int, list[str]]:
        """After a crash or damage: re-create the index from the files on disk, then swap it in.

        Temporary files are deleted (their writers are gone: every writer holds the run lock or
        the index lock). The trials come from the shards in order; the first shard that does not
        read or verify (a checksum, a Fletcher-32 filter, cost ≠ Σ w·terms), or whose trials do
        not continue the sequence (a shard deleted or damaged by hand), is moved with every shard
        after it into ``quarantine/`` — its trials are then run again by `--resume`, and the move
        is reported, so it happens once and never silently. Record files (models, selections,
        evaluations) linked by the old index are kept; an unreadable one is quarantined; one the
        old index did not link (its writer died before linking it) was never committed and is
        deleted. The new index is written to a temporary file and only swapped in when complete,
        so a failure leaves the old one as it was.

        When run.h5 is missing or unreadable its root attributes and column names come from
        run.json, else (a schema-1 run) the column names from the arguments and the attributes
        from ``fallback_attrs`` (what `--resume` knows from the config); every readable record
        file is then linked. When only its trials table is damaged, the attributes and links
        come from it. Returns (trials recovered, notes for the user).
        """
        notes: list[str] = []
        with self.lock:
            names: tuple[list[str], list[str], list[float]] | None
            attrs: dict[str, Any] | None
            try:
                idx = hdf5.read_index(self.index_path)
                attrs, old_links = dict(idx["attrs"]), idx["links"]
                names = (list(idx["theta_names"]), list(idx["term_names"]), [float(w) for w in idx["weights"]])
            except hdf5.CorruptStore as exc:
                why = str(exc).removeprefix(f"{self.index_path}: ")
                try:
                    attrs = hdf5.read_attrs(self.index_path)
                    old_links = hdf5.read_links(self.index_path)
                    names = hdf5.read_names(self.index_path)
                    source = "the shards"
                except hdf5.CorruptStore:
                    attrs, old_links, names = None, None, None
                side = self.read_sidecar()
                if side is not None and (attrs is None or names is None):
                    attrs = attrs if attrs is not None else dict(side["attrs"])
                    names = names or (list(side["theta_names"]), list(side["term_names"]), list(side["weights"]))
                    source = "the shards, record files and run.json"
                if names is None and theta_names is not None and term_names is not None and weights is not None:
                    names = (list(theta_names), list(term_names), [float(weights[t]) for t in term_names])
                if attrs is None and fallback_attrs is not None and names is not None:
                    attrs = dict(fallback_attrs())
                    source = "the shards, record files and the config (run.json was missing: the provenance is now this command's)"
                if attrs is None or names is None:
                    raise UserError("RUN", f"the index {self.index_path} of this run is damaged ({why}) and it has no "
                                    f"readable {SIDECAR} to rebuild its attributes from (a run started before schema 2)",
                                    "`varisk run CONFIG --resume` with the run's config rebuilds it from the shards "
                                    "(its provenance then becomes the resume's)") from None
                assert attrs is not None
                what = "was missing" if not self.index_path.exists() else \
                    f"was damaged ({why})" if old_links is None else f"had a damaged trials table ({why})"
                notes.append(f"run.h5 {what}; rebuilt it from {source}")
            theta_names, term_names = names[0], names[1]
            weights = dict(zip(term_names, names[2], strict=True))
            for folder in (self.dir, self.dir / SHARDS, *(self.dir / sub for sub, *_ in _RECORDS)):
                for tmp in folder.glob(f"*{TMP_SUFFIX}"):
                    tmp.unlink(missing_ok=True)
            parts: list[dict[str, np.ndarray]] = []
            links: list[hdf5.Link] = []
            to_move: list[Path] = []  # moved to quarantine/ only once the new index no longer links them
            n = 0
            shards = self.shard_paths()
            for i, (k, path) in enumerate(shards):
                why = ""
                expected = shards[i - 1][0] + 1 if i else 0
                try:
                    rows = hdf5.read_shard_rows(path)
                    models = hdf5.shard_model_trials(path)
                    problems = hdf5.verify_file(path, names[2])[0]
                    if problems:
                        raise hdf5.CorruptStore(problems[0])
                except hdf5.CorruptStore as exc:
                    why = f"{path.name} is damaged: it does not read or verify ({str(exc).removeprefix(f'{path}: ')})"
                else:
                    m = len(rows["trial"])
                    if m == 0 or not np.array_equal(rows["trial"], np.arange(n, n + m)):
                        first = int(rows["trial"][0]) if m else -1
                        why = f"{path.name} is damaged: its trials start at {first}, where trial {n} was expected"
                        if k != expected:
                            why = f"shard_{expected:06d}.h5 is missing (the trials of {path.name} start at {first})"
                    elif rows["theta"].shape[1] != len(theta_names) or rows["terms"].shape[1] != len(term_names):
                        why = f"{path.name} is damaged: its θ or cost-term columns do not match the run's"
                if why:
                    to_move += [p for _k, p in shards[i:]]
                    notes.append(f"{why}. {len(shards) - i} shard file(s) from {path.name} on were moved to "
                                 f"{self.dir / QUARANTINE}; their trials (from {n} on) will be run again")
                    break
                rows["shard"] = np.full(m, k, dtype=np.int64)
                parts.append(rows)
                links += [("models", str(t), f"{SHARDS}/{path.name}", f"/models/{t}") for t in models]
                n += m
            rows_all = {c: np.concatenate([p[c] for p in parts]) for c in parts[0]} if parts else None
            indexed = len((old_links or {}).get("rollouts", []))
            if n < indexed and not to_move:  # e.g. the last shard deleted: say so before running them again
                notes.append(f"run.h5 indexed {indexed} trials but the shards hold {n}: a shard file is missing; "
                             f"trials {n} to {indexed - 1} will be run again")
            self._attrs_only = attrs
            steps = self._rebuild_records(old_links, links, notes, to_move)
            links += self._rebuild_pending(n, notes, to_move)
            lost_step = set(self.end_steps()) - set(steps)
            attrs.update({"n_trials": n, END_STEPS: json.dumps(steps), "schema_version": SCHEMA_VERSION})
            if to_move or lost_step:
                attrs["status"] = "running"  # trials or end-of-run steps to do again
            self._write_sidecar(attrs, names)
            hdf5.write_index(self.index_path, attrs, theta_names, term_names, weights, rows_all, links)
            for p in to_move:
                self._quarantine(p)
        self._next_shard, self._n, self._index, self._attrs_only = None, None, None, None
        return n, notes

    def _rebuild_records(self, old_links: Mapping[str, list[str]] | None, links: list[hdf5.Link],
                         notes: list[str], to_move: list[Path]) -> dict[str, Any]:
        """Links of the record files to keep (appended to ``links``); returns the end-step markers
        whose records survived."""
        kept: dict[str, set[str]] = {}
        for sub, group, root, prefix in _RECORDS:
            kept[group] = set()
            linked = set((old_links or {}).get(group, []))
            from_shards = {key for g, key, _rel, _obj in links if g == group}
            on_disk = {p.stem.split("_")[-1].lstrip("0") or "0" for p in (self.dir / sub).glob("*.h5")}
            # a model snapshot that lived in a lost shard is the shard's loss, noted with its trials
            in_shards = {k for k, f in hdf5.link_targets(self.index_path, group).items()
                         if Path(f).parts[:1] == (SHARDS,)}
            for key in sorted(linked - on_disk - from_shards - in_shards, key=_natural_key):
                notes.append(f"{sub}/{prefix}_{int(key):06d}.h5 is missing (run.h5 linked it as {group}/{key}): its "
                             "record is lost, and an end-of-run step it held is done again")
            for p in sorted((self.dir / sub).glob("*.h5")):
                key = p.stem.split("_")[-1].lstrip("0") or "0"
                if key in from_shards:
                    # an extended run's end-of-run model at the old N yields to the proposal snapshot
                    # its first new decision stored in a shard (both were fitted on the same trials);
                    # the file stays in models/, unlinked, as `append_index` left it
                    continue
                if old_links is not None and key not in linked:
                    p.unlink()  # written, never linked: its writer died before committing it
                elif not hdf5.record_ok(p, root):
                    to_move.append(p)
                    notes.append(f"{sub}/{p.name} does not read; moved it to {self.dir / QUARANTINE}")
                else:
                    links.append((group, key, f"{sub}/{p.name}", root))
                    kept[group].add(key)
            kept[group] |= from_shards  # an end-of-run step may name a model a shard holds (`_store_final_model`)
        steps = self.end_steps()
        group_of = {"model": "models", "final": "selections", "selection": "selections", "evaluation": "evaluations"}
        return {step: v for step, v in steps.items()
                if v == "skipped" or str(v) in kept.get(group_of.get(step, ""), set())}

    def _rebuild_pending(self, n: int, notes: list[str], to_move: list[Path]) -> list[hdf5.Link]:
        """Links of the pending records to keep: those the old index linked that still read, but for
        the trials the shards hold now (their answers reached a shard before a crash)."""
        out: list[hdf5.Link] = []
        for key, rel in sorted(hdf5.link_targets(self.index_path, PENDING).items()):
            path = self.dir / rel
            if int(key) < n:
                continue
            if not hdf5.record_ok(path, "/pending"):
                to_move.append(path)
                notes.append(f"{rel} (pending trial {key}) does not read; moved it to {self.dir / QUARANTINE}")
                continue
            out.append((PENDING, key, rel, "/pending"))
        return out

    def _quarantine(self, path: Path) -> Path:
        (self.dir / QUARANTINE).mkdir(exist_ok=True)
        target = self.dir / QUARANTINE / path.name
        k = 1
        while target.exists():
            target = self.dir / QUARANTINE / f"{path.stem}.{k}{path.suffix}"
            k += 1
        os.replace(path, target)
        return target

    def _clean_orphans(self, sub: str, group: str) -> None:
        """Under the index lock: delete temporary and never-linked files of one record folder."""
        folder = self.dir / sub
        folder.mkdir(exist_ok=True)
        links = hdf5.read_links(self.index_path)
        linked = set((links or {}).get(group, []))
        for p in folder.glob(f"*{TMP_SUFFIX}"):
            p.unlink(missing_ok=True)
        if links is None:
            return
        for p in folder.glob("*.h5"):
            key = p.stem.split("_")[-1].lstrip("0") or "0"
            if key not in linked:
                p.unlink(missing_ok=True)

    # -- reading ------------------------------------------------------------------------------
    def trials(self) -> dict[str, np.ndarray]:
        return dict(self.index()["trials"])

    @property
    def theta_names(self) -> list[str]:
        return list(self.index()["theta_names"])

    @property
    def term_names(self) -> list[str]:
        return list(self.index()["term_names"])

    @property
    def weights(self) -> dict[str, float]:
        idx = self.index()
        return {t: float(w) for t, w in zip(idx["term_names"], idx["weights"], strict=True)}

    def history(self, weights: Mapping[str, float] | None = None, upto: int | None = None) -> History:
        """The trials as a `History`; with ``weights``, every cost is recomputed from the stored
        term integrals, J = Σ_k w_k·term_k (eq. 5.17)."""
        t = self.trials()
        n = len(t["trial"]) if upto is None else upto
        terms = np.asarray(t["terms"], dtype=float)[:n]
        if weights is None:
            cost = np.asarray(t["cost"], dtype=float)[:n]
        else:
            w = np.array([float(weights.get(name, 0.0)) for name in self.term_names])
            cost = terms @ w if len(terms) else np.zeros(0)
        return History(
            theta=np.asarray(t["theta"], dtype=float)[:n], cost=cost, terms=terms,
            term_names=tuple(self.term_names), failed=np.asarray(t["failed"], dtype=bool)[:n],
            phase=np.asarray(t["phase"], dtype=int)[:n],
            info=[json.loads(s) if s else {} for s in t["info"][:n]],
        )

    def rollout(self, trial: int) -> dict[str, np.ndarray]:
        if not 0 <= trial < self.n_trials:
            raise self.missing_trial(trial)
        return hdf5.read_rollout(self.index_path, trial)

    def missing_trial(self, trial: int) -> UserError:
        """The error for a ``--trial`` that is no row of the trials table (`show`, `render`): the
        rows there are, or for a run without any what gives it its first (`no_trials_yet`); for
        an external run's pending trial, what it waits for."""
        run = self.dir
        if self._external() and trial in self.pending_ids():
            rec = self.pending(trial)
            if str(rec.get("kind")) == "evaluation":
                return UserError("--trial", f"trial {trial} is an evaluation rollout, which becomes no row of the "
                                 "trials table: its answer is stored with its evaluation",
                                 f"`varisk tell {run} {trial} ...` records it; `varisk report {run}` shows the evaluation")
            if int(rec.get("told_flag", 0)):
                before = [i for i in self.pending_ids() if i < trial and not int(self.pending(i).get("told_flag", 0))]
                return UserError("--trial", f"trial {trial} is told and becomes a row once every trial before it is "
                                 f"told", f"tell trial{'s' if len(before) > 1 else ''} {', '.join(map(str, before))} "
                                 f"first (`varisk tell {run} {before[0] if before else 'TRIAL'} {self._term_args()}`)")
            if trial not in self._asked_ids():
                return UserError("--trial", f"trial {trial} is proposed and not handed out yet",
                                 f"`varisk ask {run} -n N` hands out more trials at once")
            return UserError("--trial", f"trial {trial} is handed out and not told yet",
                             f"record it with `varisk tell {run} {trial} {self._term_args()}`, then show it")
        if self.n_trials == 0:
            return UserError("--trial", "the run has no trials yet", self.no_trials_yet())
        return UserError("--trial", f"the run has trials 0..{self.n_trials - 1}",
                         f"pick one of those (`varisk trials {run}` lists them)", trial)

    def no_trials_yet(self) -> str:
        """What gives a run without trials its first one, as one sentence (`show --trial`,
        `trials`, `report` on an empty run)."""
        run = self.dir
        if self._external():
            asked = self._asked_ids()
            if asked:
                which = f"trials {', '.join(map(str, asked))} are" if len(asked) > 1 else f"trial {asked[0]} is"
                return f"{which} handed out and not told yet (`varisk tell {run} {asked[0]} {self._term_args()}` records it)"
            return f"`varisk ask {run}` hands out the first and `varisk tell {run} TRIAL ...` records it"
        status = self.status()
        if status == "interrupted":
            return f"it was interrupted before its first trial was stored; continue it with `{self.resume_command()}`"
        return f"it is {status}; its first trial is not stored yet"

    def _external(self) -> bool:
        return str(self.attrs.get("task")) == "external"  # an ask/tell run (varisk_cli.asktell)

    def _asked_ids(self) -> list[int]:
        """An external run's trials handed out by `varisk ask` and not told, ascending."""
        try:
            asked = json.loads(str(self.attrs.get(PENDING_ASKED, "{}")))
        except ValueError:
            return []
        return sorted(int(k) for k in asked) if isinstance(asked, dict) else []

    def _term_args(self) -> str:
        return " ".join(f"--term {t}=VALUE" for t in self.term_names)

    def model_trials(self) -> list[int]:
        return [int(k) for k in self.index()["links"].get("models", [])]

    def model_snapshot(self, trial: int) -> dict[str, Any]:
        return hdf5.read_group(self.index_path, f"models/{trial}")

    def latest_snapshot(self, before: int | None = None) -> tuple[int, dict[str, Any]] | None:
        """The last stored model snapshot (optionally of a decision before trial ``before``)."""
        keys = [k for k in self.model_trials() if before is None or k < before]
        if not keys:
            return None
        return keys[-1], self.model_snapshot(keys[-1])

    def add_model(self, trial: int, snapshot: Mapping[str, Any], step: str | None = None) -> None:
        """Store a model fitted outside the learning loop (the end-of-run fit on all N trials);
        ``step`` marks an end-of-run step done in the same index swap."""
        rel = f"{MODELS}/model_{trial:06d}.h5"
        with self.lock:
            self._clean_orphans(MODELS, "models")
            hdf5.write_record(self.dir / rel, "model", snapshot)
            self._link(("models", str(trial), rel, "/model"), self._step_attrs(step, trial))
        self._index = None

    def mark_step(self, step: str, value: Any) -> None:
        """Record an end-of-run step that stored nothing (e.g. a model that could not be fitted)."""
        with self.lock:
            attrs = self._step_attrs(step, value)
            self._swap_attrs(attrs)
            hdf5.set_attrs(self.index_path, attrs)
        self._index = None

    def _link(self, link: hdf5.Link, attrs: Mapping[str, Any]) -> None:
        """Under the index lock: link a record file (and set ``attrs``, run.json first)."""
        if attrs:
            self._swap_attrs(attrs)
        hdf5.add_link(self.index_path, *link, attrs)

    def _step_attrs(self, step: str | None, value: Any) -> dict[str, Any]:
        if step is None:
            return {}
        steps = _steps_of(hdf5.read_attrs(self.index_path))
        steps[step] = value
        return {END_STEPS: json.dumps(steps)}

    # -- pending trials (an external run: `varisk ask` / `varisk tell`) ---------------------------
    def pending_ids(self) -> list[int]:
        """Trial ids of the pending records (asked, or told but not yet in a shard), ascending."""
        return sorted(int(k) for k in self.index()["links"].get(PENDING, []))

    def pending(self, trial: int) -> dict[str, Any]:
        """One pending record: attrs (trial, kind, seed, ...) and ``theta`` (D,) (+ ``terms`` once told)."""
        return hdf5.read_group(self.index_path, f"{PENDING}/{trial}")

    def pending_series(self, trial: int) -> dict[str, np.ndarray]:
        """The time series a `tell --series` attached to a pending record."""
        group = hdf5.read_group(self.index_path, f"{PENDING}/{trial}/rollouts/series")
        return {k: v for k, v in group.items() if isinstance(v, np.ndarray)}

    def add_pending(self, records: Sequence[Mapping[str, Any]], models: Mapping[int, Mapping[str, Any]],
                    attrs: Mapping[str, Any]) -> None:
        """Store proposals as pending records, the model snapshot of their decision (``models/<d>``,
        what a later decision restores) and root ``attrs``, linked in one index swap."""
        with self.lock:
            self._clean_pending()
            self._clean_orphans(MODELS, "models")
            add: list[hdf5.Link] = []
            for rec in records:
                rel = f"{PENDING}/trial_{int(rec['trial']):06d}.h5"
                hdf5.write_record(self.dir / rel, "pending", rec, {"series": {}})
                add.append((PENDING, str(int(rec["trial"])), rel, "/pending"))
            for d, snap in models.items():
                rel = f"{MODELS}/model_{d:06d}.h5"
                hdf5.write_record(self.dir / rel, "model", snap)
                add.append(("models", str(d), rel, "/model"))
            new = {**attrs, "updated": now_iso()}
            self._swap_attrs(new)
            hdf5.update_links(self.index_path, add, (), new)
        self._index = None

    def answer_pending(self, record: Mapping[str, Any], series: Mapping[str, np.ndarray],
                       attrs: Mapping[str, Any]) -> None:
        """Replace a pending record by its told version (same trial id), in one index swap."""
        trial = int(record["trial"])
        rel = f"{PENDING}/told_{trial:06d}.h5"
        with self.lock:
            self._clean_pending()
            hdf5.write_record(self.dir / rel, "pending", record, {"series": series})
            new = {**attrs, "updated": now_iso()}
            self._swap_attrs(new)
            hdf5.update_links(self.index_path, [(PENDING, str(trial), rel, "/pending")], (), new)
        self._index = None

    def _drop_answered(self, answered: Sequence[int]) -> None:
        """The files of pending records the index no longer links (a kill before this leaves them
        to `_clean_pending`)."""
        for t in answered:
            for prefix in ("trial", "told"):
                (self.dir / PENDING / f"{prefix}_{int(t):06d}.h5").unlink(missing_ok=True)

    def _clean_pending(self) -> None:
        """Under the index lock: delete temporary files of ``pending/`` and the files no link points to
        (written by an ask or tell killed before its index swap, or answered and flushed)."""
        folder = self.dir / PENDING
        folder.mkdir(exist_ok=True)
        for p in folder.glob(f"*{TMP_SUFFIX}"):
            p.unlink(missing_ok=True)
        if hdf5.read_links(self.index_path) is None:
            return
        linked = {Path(f).name for f in hdf5.link_targets(self.index_path, PENDING).values()}
        for p in folder.glob("*.h5"):
            if p.name not in linked:
                p.unlink(missing_ok=True)

    def settle(self) -> None:
        """What an external run's writer does first, under the run lock: drop the files a killed ask
        or tell left (shards the index does not link: their answers are still in pending records)."""
        with self.lock:
            self._clean_pending()
            linked = set(int(k) for k in np.asarray(self.index(refresh=True)["trials"]["shard"]).tolist())
            top = max(linked, default=-1)
            for k, path in self.shard_paths():
                if k > top:
                    path.unlink(missing_ok=True)
            for tmp in (self.dir / SHARDS).glob(f"*{TMP_SUFFIX}"):
                tmp.unlink(missing_ok=True)
        self._next_shard, self._n, self._index = None, None, None

    # -- selections and evaluations -------------------------------------------------------------
    def _next_id(self, group: str) -> int:
        """One past the highest id the index links in ``group`` (read fresh, under the lock)."""
        ids = [int(k) for k in (hdf5.read_links(self.index_path) or {}).get(group, []) if k.isdigit()]
        return max(ids) + 1 if ids else 0

    def add_selection(self, record: Mapping[str, Any], step: str | None = None) -> int:
        """Store a selection under the next free id (allocated under the index lock, so
        concurrent reselects never share one); ``step`` marks an end-of-run step done."""
        with self.lock:
            self._clean_orphans(SELECTIONS, "selections")
            sid = self._next_id("selections")
            rel = f"{SELECTIONS}/sel_{sid:06d}.h5"
            hdf5.write_record(self.dir / rel, "selection", {"id": sid, "created": now_iso(), **record})
            self._link(("selections", str(sid), rel, "/selection"), self._step_attrs(step, sid))
        self._index = None
        return sid

    def selection_ids(self) -> list[int]:
        return [int(k) for k in self.index()["links"].get("selections", [])]

    def selection(self, sid: int) -> dict[str, Any]:
        if sid not in self.selection_ids():
            known = ", ".join(map(str, self.selection_ids())) or "none yet (run `varisk reselect`)"
            raise UserError("--selection", f"run has no selection {sid}", f"known selections: {known}", sid)
        return hdf5.read_group(self.index_path, f"selections/{sid}")

    def add_evaluation(self, record: Mapping[str, Any], rollouts: Mapping[str, Mapping[str, np.ndarray]],
                       step: str | None = None, eid: int | None = None, answered: Sequence[int] = (),
                       attrs: Mapping[str, Any] | None = None) -> int:
        """Store an evaluation under the next free id, or under ``eid`` (an external run reserves its
        id when it hands out the rollouts, whose seeds derive from it); ``answered``: the pending
        records it completes, unlinked in the same swap, with root ``attrs`` set."""
        with self.lock:
            self._clean_orphans(EVALUATIONS, "evaluations")
            if eid is None:
                eid = self._next_id("evaluations")
            rel = f"{EVALUATIONS}/eval_{eid:06d}.h5"
            hdf5.write_record(self.dir / rel, "evaluation", {"id": eid, "created": now_iso(), **record}, rollouts)
            new_attrs = {**self._step_attrs(step, eid), **(attrs or {})}
            if new_attrs:
                self._swap_attrs(new_attrs)
            hdf5.update_links(self.index_path, [("evaluations", str(eid), rel, "/evaluation")],
                              [(PENDING, str(int(t))) for t in answered], new_attrs)
            self._drop_answered(answered)
        self._index = None
        return eid

    def start_evaluation(self) -> tuple[int, hdf5.RolloutWriter]:
        """The next evaluation's id and a writer its rollouts go to as they come (bounded memory).
        The caller holds the run lock, so the id stays free until `finish_evaluation`."""
        with self.lock:
            self._clean_orphans(EVALUATIONS, "evaluations")
            eid = self._next_id("evaluations")
        return eid, hdf5.RolloutWriter(self.dir / EVALUATIONS / f"eval_{eid:06d}.h5", "evaluation")

    def finish_evaluation(self, eid: int, writer: hdf5.RolloutWriter, record: Mapping[str, Any],
                          step: str | None = None) -> int:
        """Write the evaluation's record next to its rollouts, commit the file and link it."""
        with self.lock:
            writer.finish({"id": eid, "created": now_iso(), **record})
            self._link(("evaluations", str(eid), f"{EVALUATIONS}/eval_{eid:06d}.h5", "/evaluation"),
                       self._step_attrs(step, eid))
        self._index = None
        return eid

    def evaluation_ids(self) -> list[int]:
        return [int(k) for k in self.index()["links"].get("evaluations", [])]

    def evaluation(self, eid: int) -> dict[str, Any]:
        return hdf5.read_group(self.index_path, f"evaluations/{eid}")


def verify_run(run_dir: Path) -> tuple[list[str], list[str], int, int]:
    """Check every file of a run: every dataset read (Fletcher-32), every checksum (row CRCs,
    sha256s of attributes, run.json), cost == Σ w·terms, and the index against the files — every
    indexed row equals its shard's, every link resolves, every end-of-run step's record exists.

    Returns (problems, notes, files checked, checksums checked). Problems are damage (a
    mismatch, a missing or unreadable file); notes are states a writer leaves on the way that the
    next `--resume` or writer settles (a shard not yet indexed, a record never linked, temporary
    files, quarantined files).
    """
    store = RunStore(run_dir)
    problems: list[str] = []
    notes: list[str] = []
    files = 0
    checks = 0
    idx: dict[str, Any] | None = None
    if not store.index_path.is_file():
        problems.append(f"{store.index_path} is missing (`varisk repair {run_dir}` rebuilds it)")
    else:
        found, n = hdf5.verify_file(store.index_path)
        files, checks = 1, n
        problems += found
        if not found:
            try:
                idx = hdf5.read_index(store.index_path)
            except hdf5.CorruptStore as exc:
                problems.append(str(exc))
    side = store.read_sidecar()
    if side is None:
        if (run_dir / SIDECAR).exists():
            problems.append(f"{run_dir / SIDECAR} does not read or its checksum does not match")
        elif idx is not None and int(idx["attrs"].get("schema_version", 1)) < 2:
            notes.append(f"a schema-1 run: its files carry no checksums and it has no {SIDECAR} (a `--resume` "
                         "or `varisk repair` adds both to the files it writes)")
        else:
            problems.append(f"{run_dir / SIDECAR} is missing (`varisk repair {run_dir}` writes it again)")
    else:
        files, checks = files + 1, checks + 1
        if idx is not None:
            differ = sorted(k for k in set(side["attrs"]) | set(idx["attrs"])
                            if k not in ("n_trials", "updated") and side["attrs"].get(k) != _jsonable(idx["attrs"].get(k)))
            if differ:
                problems.append(f"{run_dir / SIDECAR} differs from run.h5's root attributes in {', '.join(differ)}")
    if idx is None:
        weights = None if side is None else list(side["weights"])
    else:
        weights = [float(w) for w in idx["weights"]]
    shards = dict(store.shard_paths())
    for _k, path in sorted(shards.items()):
        found, n = hdf5.verify_file(path, weights)
        files, checks = files + 1, checks + n
        problems += found
    if idx is not None:
        rows = idx["trials"]
        targets = hdf5.read_link_targets(store.index_path) or {}
        if int(idx["attrs"].get("n_trials", -1)) != len(rows["trial"]):
            problems.append(f"run.h5 says n_trials={idx['attrs'].get('n_trials')} but holds {len(rows['trial'])} rows")
        for k in sorted(set(int(x) for x in rows["shard"])):
            path = run_dir / SHARDS / f"shard_{k:06d}.h5"
            if k not in shards:
                problems.append(f"{path.name} is missing (run.h5 indexes trials in it; `--resume` runs them again)")
                continue
            try:
                srows = hdf5.read_shard_rows(path)
            except hdf5.CorruptStore:
                continue  # reported by verify_file above
            mine = np.asarray(rows["shard"]) == k
            for col in srows:
                a, b = np.asarray(rows[col])[mine], np.asarray(srows[col])
                same = a.shape == b.shape and (list(a) == list(b) if a.dtype == object else
                                               bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f")))
                if not same:
                    problems.append(f"run.h5's trials column {col!r} differs from {path.name}'s")
                    break
        indexed = set(int(x) for x in rows["shard"])
        for k in sorted(set(shards) - indexed):
            if k > max(indexed, default=-1):
                notes.append(f"{shards[k].name} is not indexed yet (a run in progress, or `--resume` recovers it)")
            else:
                problems.append(f"{shards[k].name} is on disk but run.h5 does not index it")
        for t, shard in zip(rows["trial"], rows["shard"], strict=True):
            got = targets.get("rollouts", {}).get(str(int(t)))
            if got is None or got[0] != f"{SHARDS}/shard_{int(shard):06d}.h5":
                problems.append(f"run.h5's rollouts/{int(t)} does not link trial {int(t)}'s shard")
                break
        seen: set[str] = set()
        for group in ("models", "selections", "evaluations", PENDING):
            for key, (rel, _obj) in targets.get(group, {}).items():
                path = run_dir / rel
                if not path.is_file():
                    problems.append(f"run.h5's {group}/{key} links {rel}, which is missing")
                elif rel not in seen and not rel.startswith(SHARDS):
                    seen.add(rel)
                    found, n = hdf5.verify_file(path)
                    files, checks = files + 1, checks + n
                    problems += found
        for sub, _group, _root, _prefix in _RECORDS:
            for p in sorted((run_dir / sub).glob("*.h5")):
                if f"{sub}/{p.name}" not in seen:
                    notes.append(f"{sub}/{p.name} is not linked (never committed: the next writer of {sub}/ deletes it)")
        group_of = {"model": "models", "final": "selections", "selection": "selections", "evaluation": "evaluations"}
        for step, value in _steps_of(idx["attrs"]).items():
            if value != "skipped" and str(value) not in targets.get(group_of.get(step, ""), {}):
                problems.append(f"the end-of-run step {step!r} names {group_of.get(step)}/{value}, which run.h5 does not link")
    for p in sorted(run_dir.rglob(f"*{TMP_SUFFIX}")):
        notes.append(f"{p.relative_to(run_dir)} is a temporary file (a writer in progress, or one killed: the next one deletes it)")
    if (run_dir / QUARANTINE).is_dir() and any((run_dir / QUARANTINE).iterdir()):
        notes.append(f"{run_dir / QUARANTINE} holds {len(list((run_dir / QUARANTINE).iterdir()))} file(s) moved aside by a repair")
    return problems, notes, files, checks


def _natural_key(key: str) -> tuple[int, str]:
    return (int(key), "") if key.isdigit() else (1 << 62, key)


def _check_version(path: Path, attrs: Mapping[str, Any]) -> None:
    if attrs.get("schema") != SCHEMA_NAME:
        raise _not_a_run(path, "run.h5 was not written by varisk")
    version = attrs.get("schema_version")
    try:
        version_ok = float(version) == int(version)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        version_ok = False
    if not version_ok:
        raise _not_a_run(path, f"its schema_version {version!r} is not a whole number")
    if int(version) > SCHEMA_VERSION:  # type: ignore[arg-type]
        raise UserError("RUN", f"{path} uses run-store schema {version}, newer than this varisk ({SCHEMA_VERSION})",
                        "upgrade varisk to read it")


def _steps_of(attrs: Mapping[str, Any]) -> dict[str, Any]:
    try:
        steps = json.loads(attrs.get(END_STEPS, "{}"))
    except (TypeError, ValueError):
        return {}
    return dict(steps) if isinstance(steps, dict) else {}


def is_run(path: Path) -> bool:
    return (path / INDEX).is_file()


#: The entries of a run folder that belong to the store (an output path must not replace them).
_STORE_ENTRIES = (INDEX, SIDECAR, SHARDS, SELECTIONS, EVALUATIONS, MODELS, PENDING, QUARANTINE, ".lock", INDEX_LOCK)


def check_output_path(path: Path, field: str) -> None:
    """Refuse an output file that would replace or sit among a run's own store files (run.h5,
    run.json, shards/, selections/, ...): writing there, even with --force, destroys the run."""
    target = Path(os.path.abspath(path))
    for folder in target.parents:
        if (folder / INDEX).is_file() or (folder / SIDECAR).is_file():
            first = target.relative_to(folder).parts[0]
            if first in _STORE_ENTRIES or first.removesuffix(TMP_SUFFIX) in _STORE_ENTRIES:
                raise UserError(field, f"{path} is part of the run store of {folder} (writing it would destroy the run)",
                                f"write it outside the run, or under {folder / 'report'}", str(path))
            return


def is_damaged_run(path: Path) -> bool:
    """A run folder without a run.h5 that `varisk repair` or `--resume` can rebuild one for."""
    return path.is_dir() and not is_run(path) and RunStore(path).repairable()


def _absolute_paths(argv: list[str], cwd: str, config_file: str, run_dir: Path) -> list[str]:
    """``varisk run`` argv with the config file and the run (or, with ``-m``, the sweep) folder
    absolute: the config resolved against the folder the command ran in (``cwd``, stored since
    2026-12-24), the folder where the run is now (a run folder's default, ``output.dir``, may be
    relative to that cwd too). The resume command then works from any folder. Older runs' commands,
    without a stored cwd, come back as typed."""
    if not cwd or not Path(cwd).is_absolute():
        return argv
    sweep = "-m" in argv or "--multirun" in argv
    folder = str(run_dir.resolve().parent if sweep else run_dir.resolve())
    out = list(argv)
    has_out = False
    for i, a in enumerate(out[2:], start=2):
        if out[i - 1] == "--out" and not a.startswith("-"):
            out[i], has_out = folder, True
        elif a.startswith("--out="):
            out[i], has_out = "--out=" + folder, True
        elif config_file and not a.startswith("-") and out[i - 1] != "--out" \
                and Path(cwd, a).resolve() == Path(config_file).resolve():
            out[i] = config_file
    if not has_out:
        out[-1:-1] = ["--out", folder]  # before the final --resume
    return out
