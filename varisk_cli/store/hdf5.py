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
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from varisk_cli.store.schema import TMP_SUFFIX, TRIAL_COLUMNS

STR = h5py.string_dtype()
#: Groups of external links an index holds (``pending``: the trials an external run waits for).
LINK_GROUPS = ("rollouts", "models", "selections", "evaluations", "pending")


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
    """The trial rows of a shard, checked column by column (raises CorruptStore)."""
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("kind") != "varisk-shard":
                raise CorruptStore(f"{path}: not a varisk shard (attribute kind is {f.attrs.get('kind')!r})")
            return _read_columns(f["trials"], str(path))
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise CorruptStore(f"{path}: {exc}") from None


def shard_model_trials(path: Path) -> list[int]:
    try:
        with h5py.File(path, "r") as f:
            return sorted(int(k) for k in f["models"])
    except (OSError, KeyError, ValueError) as exc:
        raise CorruptStore(f"{path}: {exc}") from None


def _check_dtype(name: str, ds: h5py.Dataset, where: str) -> None:
    kind = TRIAL_COLUMNS[name][0]
    got = ds.dtype
    if kind == "str":
        ok = h5py.check_string_dtype(got) is not None
    else:
        want = np.dtype(kind)
        ok = got.kind == want.kind or (want.kind in "iu" and got.kind in "iu" and got.itemsize <= want.itemsize) \
            or (want.kind == "f" and got.kind in "iuf")
        ok = ok and not (want.kind in "iu" and got.kind == "f")
    if not ok:
        raise CorruptStore(f"{where}: column {name!r} has dtype {got}, expected {'string' if kind == 'str' else np.dtype(kind)}")


def _read_columns(group: h5py.Group, where: str = "") -> dict[str, np.ndarray]:
    out = {}
    n: int | None = None
    for name in TRIAL_COLUMNS:
        if name not in group:
            raise CorruptStore(f"{where}: trials column {name!r} is missing")
        ds = group[name]
        if not isinstance(ds, h5py.Dataset):
            raise CorruptStore(f"{where}: trials/{name} is not a dataset")
        _check_dtype(name, ds, where)
        want_ndim = 2 if name in ("theta", "terms") else 1
        if ds.ndim != want_ndim:
            raise CorruptStore(f"{where}: column {name!r} has {ds.ndim} dimensions, expected {want_ndim}")
        if n is None:
            n = ds.shape[0]
        elif ds.shape[0] != n:
            raise CorruptStore(f"{where}: column {name!r} has {ds.shape[0]} rows, column 'trial' has {n}")
        data = ds[()]
        if _col_dtype(name) is STR:
            data = np.asarray([x.decode() if isinstance(x, bytes) else str(x) for x in data], dtype=object)
        else:
            data = np.asarray(data, dtype=_col_dtype(name))
        out[name] = data
    return out


def _empty_rows(dim: int, n_terms: int) -> dict[str, np.ndarray]:
    empty: dict[str, np.ndarray] = {}
    for name in TRIAL_COLUMNS:
        shape: tuple[int, ...] = (0, dim) if name == "theta" else (0, n_terms) if name == "terms" else (0,)
        empty[name] = np.zeros(shape, dtype=object if _col_dtype(name) is STR else _col_dtype(name))
    return empty


Link = tuple[str, str, str, str]  # (group, key, target file relative to the run, target object)


def write_index(path: Path, attrs: Mapping[str, Any], theta_names: list[str], term_names: list[str],
                weights: Mapping[str, float], rows: Mapping[str, np.ndarray] | None = None,
                links: Sequence[Link] = ()) -> None:
    """Write a whole index in one go (a new run, or `--resume`'s rebuild) and swap it in atomically.

    ``rows`` are the trial rows (with their ``shard`` column); every trial gets a rollout link to
    its shard; ``links`` are the other external links (models, selections, evaluations).
    """
    tmp = path.with_name(path.name + TMP_SUFFIX)
    tmp.unlink(missing_ok=True)
    with h5py.File(tmp, "w") as f:
        for k, v in attrs.items():
            f.attrs[k] = v
        g = f.create_group("trials")
        _write_columns(g, rows if rows is not None else _empty_rows(len(theta_names), len(term_names)), resizable=True)
        g["theta"].attrs["names"] = theta_names
        g["terms"].attrs["names"] = term_names
        g["terms"].attrs["weights"] = np.array([weights[t] for t in term_names], dtype=float)
        for name in LINK_GROUPS:
            f.create_group(name)
        if rows is not None:
            for trial, shard in zip(rows["trial"], rows["shard"], strict=True):
                f["rollouts"][str(int(trial))] = h5py.ExternalLink(f"shards/shard_{int(shard):06d}.h5", f"/rollouts/{int(trial)}")
        for group, key, rel, obj in links:
            f.require_group(group)[key] = h5py.ExternalLink(rel, obj)
    _commit(tmp, path)


def create_index(path: Path, attrs: Mapping[str, Any], theta_names: list[str], term_names: list[str],
                 weights: Mapping[str, float]) -> None:
    """Write an empty index (no trials yet) atomically."""
    write_index(path, attrs, theta_names, term_names, weights)


def append_index(path: Path, rows: Mapping[str, np.ndarray], shard_rel: str, model_trials: list[int],
                 attrs: Mapping[str, Any], remove: Sequence[tuple[str, str]] = ()) -> None:
    """Copy the index, append trial rows + links to one shard, update attrs, drop the ``remove``
    links ``(group, key)`` (the pending records the rows answer), swap it in."""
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
        _drop_links(f, remove)
        for k, v in attrs.items():
            f.attrs[k] = v
    _commit(tmp, path)


def _drop_links(f: h5py.File, remove: Sequence[tuple[str, str]]) -> None:
    for group, key in remove:
        if group in f and key in f[group]:
            del f[group][key]


def update_links(path: Path, add: Sequence[Link] = (), remove: Sequence[tuple[str, str]] = (),
                 attrs: Mapping[str, Any] | None = None) -> None:
    """Drop links ``(group, key)``, then add (or replace) external links ``(group, key, file, object)``
    and set root attributes, all in one copy-change-swap of the index."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    shutil.copyfile(path, tmp)
    with h5py.File(tmp, "r+") as f:
        _drop_links(f, remove)
        for group, key, rel, obj in add:
            g = f.require_group(group)
            if key in g:
                del g[key]
            g[key] = h5py.ExternalLink(rel, obj)
        for k, v in (attrs or {}).items():
            f.attrs[k] = v
    _commit(tmp, path)


def add_link(path: Path, group: str, key: str, target_rel: str, target_obj: str,
             attrs: Mapping[str, Any] | None = None) -> None:
    """Add one external link (and set root attributes) in one copy-extend-swap of the index."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    shutil.copyfile(path, tmp)
    with h5py.File(tmp, "r+") as f:
        f.require_group(group)[key] = h5py.ExternalLink(target_rel, target_obj)
        for k, v in (attrs or {}).items():
            f.attrs[k] = v
    _commit(tmp, path)


def set_attrs(path: Path, attrs: Mapping[str, Any]) -> None:
    """Set root attributes of the index (copy, change, swap)."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    shutil.copyfile(path, tmp)
    with h5py.File(tmp, "r+") as f:
        for k, v in attrs.items():
            f.attrs[k] = v
    _commit(tmp, path)


def read_attrs(path: Path) -> dict[str, Any]:
    """Root attributes of an index alone (what `--resume` needs to rebuild a damaged trials table)."""
    try:
        with h5py.File(path, "r") as f:
            return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    except (OSError, KeyError, ValueError) as exc:
        raise CorruptStore(f"{path}: {exc}") from None


def read_links(path: Path) -> dict[str, list[str]] | None:
    """The link names per group of an index, or None if the index cannot be read."""
    try:
        with h5py.File(path, "r") as f:
            return {g: sorted(f[g], key=_natural) for g in LINK_GROUPS if g in f}
    except (OSError, KeyError, ValueError):
        return None


def link_target(path: Path, obj: str) -> tuple[str, str] | None:
    """(file, object) an external link of the index points to, or None."""
    try:
        with h5py.File(path, "r") as f:
            link = f.get(obj, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                return str(link.filename), str(link.path)
    except (OSError, KeyError, ValueError):
        pass
    return None


def link_targets(path: Path, group: str) -> dict[str, str]:
    """``key -> file`` of the external links in one group of an index ({} if it does not read)."""
    out: dict[str, str] = {}
    try:
        with h5py.File(path, "r") as f:
            if group in f:
                for key in f[group]:
                    link = f[group].get(key, getlink=True)
                    if isinstance(link, h5py.ExternalLink):
                        out[str(key)] = str(link.filename)
    except (OSError, KeyError, ValueError):
        return {}
    return out


def record_ok(path: Path, root: str) -> bool:
    """Whether a selection/evaluation/model file opens and holds its root group."""
    try:
        with h5py.File(path, "r") as f:
            return isinstance(f.get(root), h5py.Group)
    except (OSError, KeyError, ValueError):
        return False


def read_index(path: Path) -> dict[str, Any]:
    """Root attrs, trial columns and link names of an index (raises CorruptStore)."""
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            cols = _read_columns(f["trials"], f"{path}")
            meta: dict[str, Any] = {
                "theta_names": [str(x) for x in f["trials/theta"].attrs["names"]],
                "term_names": [str(x) for x in f["trials/terms"].attrs["names"]],
                "weights": np.asarray(f["trials/terms"].attrs["weights"], dtype=float),
            }
            links = {g: sorted((k for k in f[g]), key=_natural) for g in LINK_GROUPS if g in f}
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise CorruptStore(f"{path}: {exc}") from None
    if cols["theta"].shape[1] != len(meta["theta_names"]) or cols["terms"].shape[1] != len(meta["term_names"]) \
            or len(meta["weights"]) != len(meta["term_names"]):
        raise CorruptStore(f"{path}: trials/theta or trials/terms does not match its column names")
    return {"attrs": attrs, "trials": cols, "links": links, **meta}


def _natural(key: str) -> tuple[int, str]:
    return (int(key), "") if key.isdigit() else (1 << 62, key)


def read_group(path: Path, obj: str) -> dict[str, Any]:
    """Attributes and datasets of one group reached through the index (links followed)."""
    try:
        with h5py.File(path, "r") as f:
            return _get_group(f[obj])
    except (OSError, KeyError, ValueError, TypeError) as exc:
        target = link_target(path, obj)
        where = f"{path.parent / target[0]} (linked as {obj})" if target else f"{path}:{obj}"
        raise CorruptStore(f"{where}: {exc}") from None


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
