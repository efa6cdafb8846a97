"""A run folder: create, open, append trials shard by shard, rebuild after a crash, read back.

Only `varisk_cli.store.hdf5` touches HDF5; this module knows the folder layout (schema.py) and
turns what is stored into `History` and plain dicts for the rest of varisk.
"""

from __future__ import annotations

import datetime as _dt
import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.algorithms.base import History
from varisk_cli.errors import UserError
from varisk_cli.store import hdf5
from varisk_cli.store.schema import (
    EVALUATIONS,
    INDEX,
    MODELS,
    SCHEMA_NAME,
    SCHEMA_VERSION,
    SELECTIONS,
    SHARDS,
    TMP_SUFFIX,
)

_SHARD_RE = re.compile(r"^shard_(\d{6})\.h5$")


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _not_a_run(path: Path, why: str) -> UserError:
    return UserError("RUN", f"{path} is not a readable varisk run: {why}",
                     "give the folder `varisk run` wrote (it holds run.h5); `varisk ls` lists runs")


class RunStore:
    """A run folder (see schema.py). Construct with `create` or `open`."""

    def __init__(self, run_dir: Path) -> None:
        self.dir = Path(run_dir)
        self.index_path = self.dir / INDEX
        self._index: dict[str, Any] | None = None
        self._next_shard: int | None = None
        self._n: int | None = None

    # -- lifecycle -------------------------------------------------------------------------
    @classmethod
    def create(cls, run_dir: Path, *, name: str, config_yaml: str, config_hash: str, seed: int,
               task: str, algorithm: str, theta_names: list[str], term_names: list[str],
               weights: Mapping[str, float], provenance: Mapping[str, str]) -> RunStore:
        import varisk_cli

        store = cls(run_dir)
        (store.dir / SHARDS).mkdir(parents=True, exist_ok=True)
        attrs: dict[str, Any] = {
            "schema": SCHEMA_NAME, "schema_version": SCHEMA_VERSION, "varisk_version": varisk_cli.__version__,
            "created": now_iso(), "name": name, "config": config_yaml, "config_hash": config_hash,
            "seed": seed, "task": task, "algorithm": algorithm, "status": "running", "n_trials": 0,
            "provenance": json.dumps(dict(provenance)),
        }
        for k, v in provenance.items():
            attrs[f"prov_{k}"] = v
        hdf5.create_index(store.index_path, attrs, theta_names, term_names, weights)
        return store

    @classmethod
    def open(cls, run_dir: str | Path) -> RunStore:
        """Open an existing run for reading (raises UserError for anything that is not one)."""
        path = Path(run_dir)
        if path.is_file() and path.name == INDEX:
            path = path.parent
        if not path.exists():
            raise UserError("RUN", f"{path} does not exist", "give the folder of a run; `varisk ls` lists runs")
        store = cls(path)
        if not store.index_path.is_file():
            raise _not_a_run(path, "there is no run.h5 in it")
        if not hdf5.is_hdf5(store.index_path):
            raise _not_a_run(path, "run.h5 is truncated or is not an HDF5 file")
        try:
            idx = store.index()
        except hdf5.CorruptStore as exc:
            raise _not_a_run(path, f"run.h5 is truncated or corrupted ({exc})") from None
        if idx["attrs"].get("schema") != SCHEMA_NAME:
            raise _not_a_run(path, "run.h5 was not written by varisk")
        if int(idx["attrs"].get("schema_version", 0)) > SCHEMA_VERSION:
            raise UserError("RUN", f"{path} uses run-store schema {idx['attrs']['schema_version']}, newer than this varisk ({SCHEMA_VERSION})",
                            "upgrade varisk to read it")
        return store

    def index(self, refresh: bool = False) -> dict[str, Any]:
        if self._index is None or refresh:
            self._index = hdf5.read_index(self.index_path)
        return self._index

    # -- attributes ------------------------------------------------------------------------
    @property
    def attrs(self) -> dict[str, Any]:
        return dict(self.index()["attrs"])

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
                     models: Mapping[int, Mapping[str, Any]], status: str = "running") -> None:
        """Write the next shard, then extend the index with its rows and links."""
        if self._next_shard is None or self._n is None:
            shards = self.shard_paths()
            self._next_shard = shards[-1][0] + 1 if shards else 0
            self._n = self.n_trials
        k = self._next_shard
        rows = dict(rows)
        rows["shard"] = np.full(len(rows["trial"]), k, dtype=np.int64)
        rel = f"{SHARDS}/shard_{k:06d}.h5"
        hdf5.write_shard(self.dir / rel, rows, rollouts, models)
        n = self._n + len(rows["trial"])
        hdf5.append_index(self.index_path, rows, rel, sorted(models), {"n_trials": n, "status": status})
        # Only this process writes the run (lock), so counters kept here stay true and the index
        # need not be read back after every shard (that made long runs quadratic).
        self._next_shard, self._n = k + 1, n
        self._index = None

    def set_status(self, status: str) -> None:
        hdf5.append_index(self.index_path, _empty_rows(self), "", [], {"status": status, "updated": now_iso()})
        self._index = None

    def update_attrs(self, attrs: Mapping[str, Any]) -> None:
        """Set root attributes of the index in one atomic rewrite (e.g. the config of an extended run)."""
        hdf5.append_index(self.index_path, _empty_rows(self), "", [], {**attrs, "updated": now_iso()})
        self._index = None

    def rebuild_index(self) -> int:
        """After a crash: drop temporary files, re-create the index from the shards on disk.

        Shards are complete by construction (renamed into place after fsync). A shard whose
        trials do not continue the sequence (cannot happen unless files were moved by hand) and
        everything after it is left out. Returns the number of trials recovered.
        """
        for tmp in list(self.dir.glob(f"*{TMP_SUFFIX}")) + list((self.dir / SHARDS).glob(f"*{TMP_SUFFIX}")) \
                + list((self.dir / SELECTIONS).glob(f"*{TMP_SUFFIX}")) + list((self.dir / MODELS).glob(f"*{TMP_SUFFIX}")) + list((self.dir / EVALUATIONS).glob(f"*{TMP_SUFFIX}")):
            tmp.unlink(missing_ok=True)
        idx = self.index()
        attrs = idx["attrs"]
        weights = dict(zip(idx["term_names"], idx["weights"], strict=True))
        hdf5.create_index(self.index_path, attrs, idx["theta_names"], idx["term_names"], weights)
        n = 0
        for k, path in self.shard_paths():
            try:
                rows = hdf5.read_shard_rows(path)
                models = hdf5.shard_model_trials(path)
            except (hdf5.CorruptStore, OSError, KeyError):
                break
            if len(rows["trial"]) == 0 or int(rows["trial"][0]) != n:
                break
            rows["shard"] = np.full(len(rows["trial"]), k, dtype=np.int64)
            n += len(rows["trial"])
            hdf5.append_index(self.index_path, rows, f"{SHARDS}/{path.name}", models, {"n_trials": n})
        self._next_shard, self._n = None, None
        for sub, group, root in ((MODELS, "models", "/model"), (SELECTIONS, "selections", "/selection"),
                                 (EVALUATIONS, "evaluations", "/evaluation")):
            linked = set(hdf5.read_index(self.index_path)["links"].get(group, []))
            for p in sorted((self.dir / sub).glob("*.h5")):
                key = p.stem.split("_")[-1].lstrip("0") or "0"
                # an extended run's end-of-run model at the old N yields to the proposal snapshot
                # its first new decision stored in a shard (both were fitted on the same trials)
                if key not in linked:
                    hdf5.add_link(self.index_path, group, key, f"{sub}/{p.name}", root)
        self._index = None
        return n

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
            raise UserError("--trial", f"run has trials 0..{self.n_trials - 1}", "pick one of those", trial)
        return hdf5.read_rollout(self.index_path, trial)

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

    def add_model(self, trial: int, snapshot: Mapping[str, Any]) -> None:
        """Store a model fitted outside the learning loop (the end-of-run fit on all N trials)."""
        (self.dir / MODELS).mkdir(exist_ok=True)
        rel = f"{MODELS}/model_{trial:06d}.h5"
        hdf5.write_record(self.dir / rel, "model", snapshot)
        hdf5.add_link(self.index_path, "models", str(trial), rel, "/model")
        self._index = None

    # -- selections and evaluations -------------------------------------------------------------
    def _next_id(self, sub: str) -> int:
        (self.dir / sub).mkdir(exist_ok=True)
        ids = [int(p.stem.split("_")[-1]) for p in (self.dir / sub).glob("*.h5") if p.stem.split("_")[-1].isdigit()]
        return max(ids) + 1 if ids else 0

    def add_selection(self, record: Mapping[str, Any]) -> int:
        sid = self._next_id(SELECTIONS)
        rel = f"{SELECTIONS}/sel_{sid:06d}.h5"
        hdf5.write_record(self.dir / rel, "selection", {"id": sid, "created": now_iso(), **record})
        hdf5.add_link(self.index_path, "selections", str(sid), rel, "/selection")
        self._index = None
        return sid

    def selection_ids(self) -> list[int]:
        return [int(k) for k in self.index()["links"].get("selections", [])]

    def selection(self, sid: int) -> dict[str, Any]:
        if sid not in self.selection_ids():
            known = ", ".join(map(str, self.selection_ids())) or "none yet (run `varisk reselect`)"
            raise UserError("--selection", f"run has no selection {sid}", f"known selections: {known}", sid)
        return hdf5.read_group(self.index_path, f"selections/{sid}")

    def add_evaluation(self, record: Mapping[str, Any], rollouts: Mapping[str, Mapping[str, np.ndarray]]) -> int:
        eid = self._next_id(EVALUATIONS)
        rel = f"{EVALUATIONS}/eval_{eid:06d}.h5"
        hdf5.write_record(self.dir / rel, "evaluation", {"id": eid, "created": now_iso(), **record}, rollouts)
        hdf5.add_link(self.index_path, "evaluations", str(eid), rel, "/evaluation")
        self._index = None
        return eid

    def evaluation_ids(self) -> list[int]:
        return [int(k) for k in self.index()["links"].get("evaluations", [])]

    def evaluation(self, eid: int) -> dict[str, Any]:
        return hdf5.read_group(self.index_path, f"evaluations/{eid}")


def _empty_rows(store: RunStore) -> dict[str, np.ndarray]:
    from varisk_cli.store.schema import TRIAL_COLUMNS

    d, k = len(store.theta_names), len(store.term_names)
    out: dict[str, np.ndarray] = {}
    for name, (kind, _) in TRIAL_COLUMNS.items():
        shape: tuple[int, ...] = (0, d) if name == "theta" else (0, k) if name == "terms" else (0,)
        out[name] = np.zeros(shape, dtype=object if kind == "str" else np.dtype(kind))
    return out


def is_run(path: Path) -> bool:
    return (path / INDEX).is_file()
