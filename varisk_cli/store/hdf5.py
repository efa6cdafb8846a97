"""All HDF5 input/output of a run (the only module that imports h5py).

Crash rules (HDF5 is not journaled; a killed writer can corrupt the file it is writing): every
file is written under a temporary name, flushed, fsynced and renamed into place, then the folder
is fsynced. The index ``run.h5`` is never written in place: the current index is copied to a
temporary file, extended, fsynced and renamed over the old one. ``kill -9`` at any instant thus
leaves the previous index and every finished shard intact; at most the shard in flight is lost.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from varisk_cli.store.schema import TMP_SUFFIX, TRIAL_COLUMNS

STR = h5py.string_dtype()


class CorruptStore(Exception):
    """A file that is not a readable varisk HDF5 file."""


def _fsync_dir(path: Path) -> None:
    fd = os.open(str(path), os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _commit(tmp: Path, final: Path) -> None:
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, final)
    _fsync_dir(final.parent)


def _col_dtype(name: str) -> Any:
    kind = TRIAL_COLUMNS[name][0]
    return STR if kind == "str" else np.dtype(kind)


def _write_columns(group: h5py.Group, rows: Mapping[str, np.ndarray], resizable: bool) -> None:
    for name, (_kind, desc) in TRIAL_COLUMNS.items():
        data = np.asarray(rows[name])
        if _col_dtype(name) is STR:
            data = np.asarray([str(x) for x in data], dtype=object)
        maxshape = (None, *data.shape[1:]) if resizable else None
        chunks = (max(1, min(1024, max(len(data), 64))), *data.shape[1:]) if resizable else None
        ds = group.create_dataset(name, data=data, dtype=_col_dtype(name), maxshape=maxshape, chunks=chunks)
        ds.attrs["description"] = desc


def _put_value(group: h5py.Group, key: str, value: Any) -> None:
    if isinstance(value, np.ndarray) or (isinstance(value, (list, tuple)) and value and not isinstance(value[0], str)):
        group.create_dataset(key, data=np.asarray(value))
    elif isinstance(value, (list, tuple)):
        group.attrs[key] = json.dumps(list(value))
    elif isinstance(value, dict):
        group.attrs[key] = json.dumps(value)
    elif value is None:
        group.attrs[key] = "null"
    else:
        group.attrs[key] = value


def _get_group(group: h5py.Group) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in group.attrs.items():
        out[k] = v.decode() if isinstance(v, bytes) else (v.item() if isinstance(v, np.generic) else v)
    for k, ds in group.items():
        if isinstance(ds, h5py.Dataset):
            out[k] = ds[()]
    return out


def write_shard(path: Path, rows: Mapping[str, np.ndarray], rollouts: Mapping[int, Mapping[str, np.ndarray]],
                models: Mapping[int, Mapping[str, Any]]) -> None:
    """Write one shard: trial rows (columns of TRIAL_COLUMNS), rollout series, model snapshots."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    with h5py.File(tmp, "w") as f:
        f.attrs["kind"] = "varisk-shard"
        _write_columns(f.create_group("trials"), rows, resizable=False)
        rg = f.create_group("rollouts")
        for trial, series in rollouts.items():
            g = rg.create_group(str(trial))
            for name, arr in series.items():
                g.create_dataset(name, data=np.asarray(arr))
        mg = f.create_group("models")
        for trial, snap in models.items():
            g = mg.create_group(str(trial))
            for key, value in snap.items():
                _put_value(g, key, value)
    _commit(tmp, path)


def read_shard_rows(path: Path) -> dict[str, np.ndarray]:
    try:
        with h5py.File(path, "r") as f:
            return _read_columns(f["trials"])
    except (OSError, KeyError) as exc:
        raise CorruptStore(f"{path}: {exc}") from None


def shard_model_trials(path: Path) -> list[int]:
    with h5py.File(path, "r") as f:
        return sorted(int(k) for k in f["models"])


def _read_columns(group: h5py.Group) -> dict[str, np.ndarray]:
    out = {}
    for name in TRIAL_COLUMNS:
        ds = group[name]
        data = ds[()]
        if _col_dtype(name) is STR:
            data = np.asarray([x.decode() if isinstance(x, bytes) else str(x) for x in data], dtype=object)
        out[name] = data
    return out


def create_index(path: Path, attrs: Mapping[str, Any], theta_names: list[str], term_names: list[str],
                 weights: Mapping[str, float]) -> None:
    """Write an empty index (no trials yet) atomically."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    with h5py.File(tmp, "w") as f:
        for k, v in attrs.items():
            f.attrs[k] = v
        dim, n_terms = len(theta_names), len(term_names)
        empty: dict[str, np.ndarray] = {}
        for name in TRIAL_COLUMNS:
            shape: tuple[int, ...] = (0, dim) if name == "theta" else (0, n_terms) if name == "terms" else (0,)
            empty[name] = np.zeros(shape, dtype=object if _col_dtype(name) is STR else _col_dtype(name))
        g = f.create_group("trials")
        _write_columns(g, empty, resizable=True)
        g["theta"].attrs["names"] = theta_names
        g["terms"].attrs["names"] = term_names
        g["terms"].attrs["weights"] = np.array([weights[t] for t in term_names], dtype=float)
        for name in ("rollouts", "models", "selections", "evaluations"):
            f.create_group(name)
    _commit(tmp, path)


def append_index(path: Path, rows: Mapping[str, np.ndarray], shard_rel: str, model_trials: list[int],
                 attrs: Mapping[str, Any]) -> None:
    """Copy the index, append trial rows + links to one shard, update attrs, swap it in."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    shutil.copyfile(path, tmp)
    with h5py.File(tmp, "r+") as f:
        g = f["trials"]
        n_new = len(rows["trial"])
        for name in TRIAL_COLUMNS:
            ds = g[name]
            n = ds.shape[0]
            ds.resize(n + n_new, axis=0)
            data = rows[name]
            if _col_dtype(name) is STR:
                data = np.asarray([str(x) for x in data], dtype=object)
            ds[n:] = data
        for trial in rows["trial"]:
            f["rollouts"][str(int(trial))] = h5py.ExternalLink(shard_rel, f"/rollouts/{int(trial)}")
        for trial in model_trials:
            if str(trial) in f["models"]:  # an extended run's end-of-run model (the file stays in models/)
                del f["models"][str(trial)]
            f["models"][str(trial)] = h5py.ExternalLink(shard_rel, f"/models/{trial}")
        for k, v in attrs.items():
            f.attrs[k] = v
    _commit(tmp, path)


def add_link(path: Path, group: str, key: str, target_rel: str, target_obj: str) -> None:
    """Add one external link to the index (copy, extend, swap)."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    shutil.copyfile(path, tmp)
    with h5py.File(tmp, "r+") as f:
        f.require_group(group)[key] = h5py.ExternalLink(target_rel, target_obj)
    _commit(tmp, path)


def read_index(path: Path) -> dict[str, Any]:
    """Root attrs, trial columns and link names of an index (raises CorruptStore)."""
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            cols = _read_columns(f["trials"])
            meta = {
                "theta_names": [str(x) for x in f["trials/theta"].attrs["names"]],
                "term_names": [str(x) for x in f["trials/terms"].attrs["names"]],
                "weights": np.asarray(f["trials/terms"].attrs["weights"], dtype=float),
            }
            links = {g: sorted((k for k in f[g]), key=_natural) for g in ("rollouts", "models", "selections", "evaluations") if g in f}
    except (OSError, KeyError, ValueError) as exc:
        raise CorruptStore(f"{path}: {exc}") from None
    return {"attrs": attrs, "trials": cols, "links": links, **meta}


def _natural(key: str) -> tuple[int, str]:
    return (int(key), "") if key.isdigit() else (1 << 62, key)


def read_group(path: Path, obj: str) -> dict[str, Any]:
    """Attributes and datasets of one group reached through the index (links followed)."""
    try:
        with h5py.File(path, "r") as f:
            return _get_group(f[obj])
    except (OSError, KeyError) as exc:
        raise CorruptStore(f"{path}:{obj}: {exc}") from None


def read_rollout(path: Path, trial: int) -> dict[str, np.ndarray]:
    return {k: v for k, v in read_group(path, f"rollouts/{trial}").items() if isinstance(v, np.ndarray)}


def write_record(path: Path, root: str, record: Mapping[str, Any],
                 rollouts: Mapping[str, Mapping[str, np.ndarray]] | None = None) -> None:
    """Write a selection or evaluation file: one group of attrs/datasets (+ optional rollouts)."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    with h5py.File(tmp, "w") as f:
        g = f.create_group(root)
        for key, value in record.items():
            _put_value(g, key, value)
        for key, series in (rollouts or {}).items():
            rg = g.require_group("rollouts").create_group(key)
            for name, arr in series.items():
                rg.create_dataset(name, data=np.asarray(arr))
    _commit(tmp, path)


def is_hdf5(path: Path) -> bool:
    try:
        return bool(h5py.is_hdf5(str(path)))
    except OSError:
        return False
