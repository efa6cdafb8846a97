"""All HDF5 input/output of a run (the only module that imports h5py).

Crash rules (HDF5 is not journaled; a killed writer can corrupt the file it is writing): every
file is written under a temporary name, flushed, fsynced and renamed into place, then the folder
is fsynced. The index ``run.h5`` is never written in place: the current index is copied to a
temporary file, extended, fsynced and renamed over the old one. ``kill -9`` at any instant thus
leaves the previous index and every finished shard intact; at most the shard in flight is lost.

Checksums (schema 2, docs/run-store.md): numeric datasets carry HDF5's Fletcher-32 filter (HDF5
itself refuses a flipped bit in them, for every reader); each trials table has a CRC-32 per row
over every column (``trials/crc32``: it also covers the strings, which live in HDF5's global heap,
outside any filter); run.h5's root attributes and every record or model group carry a sha256 of
their attributes and datasets (attribute ``sha256``). Readers here check all of them, and
``cost == Σ w·terms`` wherever both are finite. A file without them is accepted only when it says
it is older than schema 2.

Writes never go through HDF5's own file driver: HDF5 writes into `_Sink`, a file object whose
first failed write (a full disk) is remembered and the rest skipped, so the library closes
cleanly (its own driver turns ENOSPC into hundreds of errors at deallocation, then a segfault)
and the writer raises `StoreFull` after deleting its temporary file.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import shutil
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from varisk_cli.errors import StoreFull
from varisk_cli.store.schema import DIGEST, ROW_CRC, SCHEMA_VERSION, TMP_SUFFIX, TRIAL_COLUMNS

STR = h5py.string_dtype()
#: Groups of external links an index holds (``pending``: the trials an external run waits for).
LINK_GROUPS = ("rollouts", "models", "selections", "evaluations", "pending")
#: What h5py raises for a damaged file: besides OSError/KeyError, a RuntimeError ("Link iteration
#: failed") from a flipped byte in a group's links, ValueError/TypeError from odd objects.
H5_ERRORS = (OSError, KeyError, ValueError, TypeError, RuntimeError)


#: HDF5 file format: 1.10's (read by HDF5 >= 1.10, 2017). Its single-chunk index makes a small
#: chunked dataset — and Fletcher-32 needs chunks — no larger than a contiguous one (with 1.8's
#: B-tree index a pendulum rollout's 5 series took 27 KB instead of 16.5), and its object headers
#: carry their own checksums.
LIBVER = ("v110", "latest")


class CorruptStore(Exception):
    """A file that is not a readable varisk HDF5 file, or whose checksums do not match."""


class _Sink(io.RawIOBase):
    """The file object HDF5 writes through: after the first failed write or flush (ENOSPC) it
    remembers the error and skips every later write, so HDF5 finishes and closes without errors;
    the writer then deletes the file and raises (`_writing`)."""

    def __init__(self, path: Path, mode: str) -> None:
        super().__init__()
        self.path = path
        self._fh: io.BufferedRandom = open(path, mode)  # type: ignore[assignment]  # closed in close()
        self.error: OSError | None = None

    def readable(self) -> bool:
        return True

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._fh.seek(offset, whence)

    def tell(self) -> int:
        return self._fh.tell()

    def readinto(self, buf: Any) -> int:
        return self._fh.readinto(buf)

    def write(self, data: Any) -> int:
        n = len(memoryview(data).cast("B"))
        if self.error is None:
            try:
                return self._fh.write(data)
            except OSError as exc:
                self.error = exc
        self._fh.seek(n, 1)
        return n

    def truncate(self, size: int | None = None) -> int:
        if self.error is None:
            try:
                return self._fh.truncate(size)
            except OSError as exc:
                self.error = exc
        return self._fh.tell() if size is None else size

    def flush(self) -> None:
        if self.error is None and not self._fh.closed:
            try:
                self._fh.flush()
            except OSError as exc:
                self.error = exc

    def close(self) -> None:
        if not self._fh.closed:
            self.flush()
            try:
                self._fh.close()
            except OSError as exc:
                self.error = self.error or exc
        super().close()


def _raise_write_error(exc: OSError, path: Path) -> None:
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        raise StoreFull(path) from None
    raise exc


@contextmanager
def _writing(tmp: Path, mode: str = "w") -> Iterator[h5py.File]:
    """An HDF5 file written through a `_Sink` at ``tmp`` ("w": new, "r+": change a copy). On any
    failure the temporary file is deleted; a full disk raises `StoreFull`."""
    sink = _Sink(tmp, "wb+" if mode == "w" else "rb+")
    try:
        try:
            with h5py.File(sink, mode, libver=LIBVER) as f:
                yield f
        finally:
            sink.close()
    except BaseException:
        tmp.unlink(missing_ok=True)
        if sink.error is not None:
            _raise_write_error(sink.error, tmp.with_name(tmp.name.removesuffix(TMP_SUFFIX)))
        raise
    if sink.error is not None:
        tmp.unlink(missing_ok=True)
        _raise_write_error(sink.error, tmp.with_name(tmp.name.removesuffix(TMP_SUFFIX)))


def _copy(src: Path, tmp: Path) -> None:
    try:
        shutil.copyfile(src, tmp)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        _raise_write_error(exc, src)


def _numeric(arr: np.ndarray) -> bool:
    return arr.dtype.kind in "biufc"


def _dataset(group: h5py.Group, name: str, data: Any, **kw: Any) -> h5py.Dataset:
    """A dataset with Fletcher-32 wherever HDF5 allows it (numeric, not scalar)."""
    arr = data if isinstance(data, np.ndarray) else np.asarray(data)
    if arr.ndim > 0 and _numeric(arr) and kw.get("dtype") is not STR:
        kw.setdefault("fletcher32", True)
    return group.create_dataset(name, data=arr, **kw)


def _canon(value: Any) -> bytes:
    """Bytes of one attribute or dataset value, as h5py reads it back (for a digest)."""
    if isinstance(value, bytes):
        return b"b" + value
    if isinstance(value, str):
        return b"s" + value.encode()
    arr = np.asarray(value)
    if arr.dtype.kind in "OSU":
        items = [x if isinstance(x, bytes) else str(x).encode() for x in arr.ravel()]
        return b"a" + repr(arr.shape).encode() + b"\0".join(items)
    arr = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<"))
    return b"n" + arr.dtype.str.encode() + repr(arr.shape).encode() + arr.tobytes()


def _digest(attrs: Any, datasets: Mapping[str, Any] | None = None, extra: Sequence[tuple[str, Any]] = ()) -> str:
    h = hashlib.sha256()
    for k in sorted(attrs):
        if k != DIGEST:
            h.update(k.encode() + b"\0" + _canon(attrs[k]) + b"\1")
    for k in sorted(datasets or {}):
        h.update(b"ds:" + k.encode() + b"\0" + _canon((datasets or {})[k]) + b"\1")
    for k, v in extra:
        h.update(b"x:" + k.encode() + b"\0" + _canon(v) + b"\1")
    return h.hexdigest()


def _group_digest(g: h5py.Group) -> str:
    """sha256 of a group's attributes and direct datasets (subgroups have their own checks)."""
    datasets = {k: v[()] for k, v in g.items() if isinstance(v, h5py.Dataset)}
    return _digest(g.attrs, datasets)


def _index_digest(f: h5py.File) -> str:
    """sha256 of run.h5's root attributes."""
    return _digest(f.attrs)


def _names_digest(g: h5py.Group) -> str:
    """sha256 of a trials table's column names and weights (attributes of theta and terms)."""
    extra = []
    for col, keys in (("theta", ("names",)), ("terms", ("names", "weights"))):
        ds = g.get(col)
        if isinstance(ds, h5py.Dataset):
            extra += [(f"{col}.{k}", ds.attrs[k]) for k in keys if k in ds.attrs]
    return _digest({}, None, extra)


def _check_names(g: h5py.Group, where: str) -> None:
    stored = g.attrs.get(DIGEST)
    if stored is None:
        if _file_version(g.file) >= 2:
            raise CorruptStore(f"{where}: the checksum of the trials' column names ({DIGEST}) is missing")
    elif _plain(stored) != _names_digest(g):
        raise CorruptStore(f"{where}: checksum mismatch in the trials' column names or weights")


def _file_version(f: h5py.File) -> int:
    try:
        return int(f.attrs.get("schema_version", 1))
    except (TypeError, ValueError):
        return 1


def row_crc32(rows: Mapping[str, np.ndarray]) -> np.ndarray:
    """One CRC-32 per trial row over every column of TRIAL_COLUMNS (in their stored dtypes,
    strings as UTF-8): shape (N,), uint32."""
    n = len(rows["trial"])
    blocks, strings = [], []
    for name in TRIAL_COLUMNS:
        if _col_dtype(name) is STR:
            strings.append([str(x).encode() + b"\0" for x in rows[name]])
            continue
        a = np.asarray(rows[name], dtype=np.dtype(_col_dtype(name)).newbyteorder("<"))
        width = int(np.prod(a.shape[1:], dtype=int)) * a.dtype.itemsize
        blocks.append(np.ascontiguousarray(a).view(np.uint8).reshape(n, width))
    mat = np.concatenate(blocks, axis=1) if blocks else np.zeros((n, 0), np.uint8)
    out = np.empty(n, dtype=np.uint32)
    for i in range(n):
        c = zlib.crc32(mat[i].tobytes())
        for col in strings:
            c = zlib.crc32(col[i], c)
        out[i] = c
    return out


def check_costs(cols: Mapping[str, np.ndarray], weights: np.ndarray, where: str) -> None:
    """cost == Σ_k w_k·terms_k (eq. 5.17) for every row where both are finite (raises CorruptStore)."""
    cost, terms = np.asarray(cols["cost"], float), np.asarray(cols["terms"], float)
    if not len(cost) or terms.shape[1] != len(weights):
        return
    with np.errstate(invalid="ignore", over="ignore"):
        parts = terms * weights
        ok = np.isfinite(cost) & np.isfinite(parts).all(axis=1)
        bad = np.flatnonzero(ok & (np.abs(cost - parts.sum(axis=1)) > 1e-9 * (1.0 + np.abs(parts).sum(axis=1))))
    if len(bad):
        i = int(bad[0])
        raise CorruptStore(f"{where}: trial {int(cols['trial'][i])}'s cost {cost[i]!r} is not Σ w·terms "
                           f"= {float(parts[i].sum())!r} ({len(bad)} row(s) disagree)")


def _fsync_dir(path: Path) -> None:
    fd = os.open(str(path), os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _commit(tmp: Path, final: Path) -> None:
    try:
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
    except OSError as exc:  # delayed allocation: a full disk can show only here
        tmp.unlink(missing_ok=True)
        _raise_write_error(exc, final)
    os.replace(tmp, final)
    _fsync_dir(final.parent)


def _col_dtype(name: str) -> Any:
    kind = TRIAL_COLUMNS[name][0]
    return STR if kind == "str" else np.dtype(kind)


def _write_columns(group: h5py.Group, rows: Mapping[str, np.ndarray], resizable: bool) -> None:
    for name, (_kind, desc) in TRIAL_COLUMNS.items():
        data = np.asarray(rows[name])
        string = _col_dtype(name) is STR
        if string:
            data = np.asarray([str(x) for x in data], dtype=object)
        maxshape = (None, *data.shape[1:]) if resizable else None
        chunks = (max(1, min(1024, max(len(data), 64))), *data.shape[1:]) if resizable else None
        ds = group.create_dataset(name, data=data, dtype=_col_dtype(name), maxshape=maxshape, chunks=chunks,
                                  fletcher32=not string and (resizable or data.size > 0))
        ds.attrs["description"] = desc
    crc = row_crc32(rows)
    ds = group.create_dataset(ROW_CRC, data=crc, maxshape=(None,) if resizable else None,
                              chunks=(max(1, min(1024, max(len(crc), 64))),) if resizable else None,
                              fletcher32=resizable or crc.size > 0)
    ds.attrs["description"] = "CRC-32 of each row over every column (varisk_cli.store.hdf5.row_crc32)"


def _put_value(group: h5py.Group, key: str, value: Any) -> None:
    if isinstance(value, np.ndarray) or (isinstance(value, (list, tuple)) and value and not isinstance(value[0], str)):
        _dataset(group, key, np.asarray(value))
    elif isinstance(value, (list, tuple)):
        group.attrs[key] = json.dumps(list(value))
    elif isinstance(value, dict):
        group.attrs[key] = json.dumps(value)
    elif value is None:
        group.attrs[key] = "null"
    else:
        group.attrs[key] = value


def _check_group(group: h5py.Group, where: str) -> None:
    """A group's sha256 matches (a group of a schema-2 file must have one; rollouts have
    Fletcher-32 on every series instead)."""
    stored = group.attrs.get(DIGEST)
    if stored is None:
        if _file_version(group.file) >= 2 and _sealed(group):
            raise CorruptStore(f"{where}: its checksum (attribute {DIGEST}) is missing")
        return
    stored = stored.decode() if isinstance(stored, bytes) else str(stored)
    if stored != _group_digest(group):
        raise CorruptStore(f"{where}: checksum mismatch (a flipped bit or an edit outside varisk)")


def _sealed(group: h5py.Group) -> bool:
    """Whether a schema-2 file must hold a sha256 on this group: a record file's root group, a
    shard's model snapshot (rollout series have Fletcher-32 instead)."""
    parent = group.parent.name
    if parent == "/models":
        return True
    return parent == "/" and group.name.lstrip("/") in _RECORD_ROOTS and "trials" not in group.file  # not an index's


def _seal(group: h5py.Group) -> None:
    group.attrs[DIGEST] = _group_digest(group)


def _get_group(group: h5py.Group) -> dict[str, Any]:
    _check_group(group, group.name)
    out: dict[str, Any] = {}
    for k, v in group.attrs.items():
        out[k] = v.decode() if isinstance(v, bytes) else (v.item() if isinstance(v, np.generic) else v)
    for k, ds in group.items():
        if isinstance(ds, h5py.Dataset):
            out[k] = ds[()]
    out.pop(DIGEST, None)
    return out


def write_shard(path: Path, rows: Mapping[str, np.ndarray], rollouts: Mapping[int, Mapping[str, np.ndarray]],
                models: Mapping[int, Mapping[str, Any]], weights: Sequence[float] | None = None) -> None:
    """Write one shard: trial rows (columns of TRIAL_COLUMNS), rollout series, model snapshots;
    ``weights`` (K,), the run's cost weights, let a reader check cost == Σ w·terms."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    with _writing(tmp) as f:
        f.attrs["kind"] = "varisk-shard"
        f.attrs["schema_version"] = SCHEMA_VERSION
        tg = f.create_group("trials")
        _write_columns(tg, rows, resizable=False)
        if weights is not None:
            tg["terms"].attrs["weights"] = np.asarray(weights, dtype=float)
        rg = f.create_group("rollouts")
        for trial, series in rollouts.items():
            g = rg.create_group(str(trial))
            for name, arr in series.items():
                _dataset(g, name, np.asarray(arr))
        mg = f.create_group("models")
        for trial, snap in models.items():
            g = mg.create_group(str(trial))
            for key, value in snap.items():
                _put_value(g, key, value)
            _seal(g)
    _commit(tmp, path)


def read_shard_rows(path: Path) -> dict[str, np.ndarray]:
    """The trial rows of a shard, checked column by column (raises CorruptStore)."""
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("kind") != "varisk-shard":
                raise CorruptStore(f"{path}: not a varisk shard (attribute kind is {f.attrs.get('kind')!r})")
            cols = _read_columns(f["trials"], str(path), crc_required=_file_version(f) >= 2)
            w = f["trials/terms"].attrs.get("weights")
            if w is not None:
                check_costs(cols, np.asarray(w, dtype=float), str(path))
            return cols
    except H5_ERRORS as exc:
        raise CorruptStore(f"{path}: {exc}") from None


def shard_model_trials(path: Path) -> list[int]:
    try:
        with h5py.File(path, "r") as f:
            return sorted(int(k) for k in f["models"])
    except H5_ERRORS as exc:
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


def _read_columns(group: h5py.Group, where: str = "", crc_required: bool = True) -> dict[str, np.ndarray]:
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
        try:
            data = ds[()]
        except OSError as exc:
            raise CorruptStore(f"{where}: column {name!r} does not read: its Fletcher-32 checksum does not match "
                               f"(a flipped bit) or the file is damaged ({exc})") from None
        if _col_dtype(name) is STR:
            data = np.asarray([x.decode() if isinstance(x, bytes) else str(x) for x in data], dtype=object)
        else:
            data = np.asarray(data, dtype=_col_dtype(name))
        out[name] = data
    crc = group.get(ROW_CRC)
    if crc is None:
        if crc_required:
            raise CorruptStore(f"{where}: the trials table's row checksums ({ROW_CRC}) are missing")
        return out
    crc = np.asarray(crc[()])
    if crc.shape != (n or 0,):
        raise CorruptStore(f"{where}: trials/{ROW_CRC} has shape {crc.shape}, the table {n or 0} rows")
    bad = np.flatnonzero(crc != row_crc32(out))
    if len(bad):
        raise CorruptStore(f"{where}: checksum mismatch in trial row {int(bad[0])} ({len(bad)} row(s) differ from "
                           "what was written: a flipped bit or an edit outside varisk)")
    return out


def _empty_rows(dim: int, n_terms: int) -> dict[str, np.ndarray]:
    empty: dict[str, np.ndarray] = {}
    for name in TRIAL_COLUMNS:
        shape: tuple[int, ...] = (0, dim) if name == "theta" else (0, n_terms) if name == "terms" else (0,)
        empty[name] = np.zeros(shape, dtype=object if _col_dtype(name) is STR else _col_dtype(name))
    return empty


Link = tuple[str, str, str, str]  # (group, key, target file relative to the run, target object)


def _set_root(f: h5py.File, attrs: Mapping[str, Any]) -> None:
    for k, v in attrs.items():
        f.attrs[k] = v
    f.attrs[DIGEST] = _index_digest(f)


def write_index(path: Path, attrs: Mapping[str, Any], theta_names: list[str], term_names: list[str],
                weights: Mapping[str, float], rows: Mapping[str, np.ndarray] | None = None,
                links: Sequence[Link] = ()) -> None:
    """Write a whole index in one go (a new run, or `--resume`'s rebuild) and swap it in atomically.

    ``rows`` are the trial rows (with their ``shard`` column); every trial gets a rollout link to
    its shard; ``links`` are the other external links (models, selections, evaluations).
    """
    tmp = path.with_name(path.name + TMP_SUFFIX)
    tmp.unlink(missing_ok=True)
    with _writing(tmp) as f:
        g = f.create_group("trials")
        _write_columns(g, rows if rows is not None else _empty_rows(len(theta_names), len(term_names)), resizable=True)
        g["theta"].attrs["names"] = theta_names
        g["terms"].attrs["names"] = term_names
        g["terms"].attrs["weights"] = np.array([weights[t] for t in term_names], dtype=float)
        g.attrs[DIGEST] = _names_digest(g)
        for name in LINK_GROUPS:
            f.create_group(name)
        if rows is not None:
            for trial, shard in zip(rows["trial"], rows["shard"], strict=True):
                f["rollouts"][str(int(trial))] = h5py.ExternalLink(f"shards/shard_{int(shard):06d}.h5", f"/rollouts/{int(trial)}")
        for group, key, rel, obj in links:
            f.require_group(group)[key] = h5py.ExternalLink(rel, obj)
        _set_root(f, {**attrs, "schema_version": SCHEMA_VERSION})
    _commit(tmp, path)


def create_index(path: Path, attrs: Mapping[str, Any], theta_names: list[str], term_names: list[str],
                 weights: Mapping[str, float]) -> None:
    """Write an empty index (no trials yet) atomically."""
    write_index(path, attrs, theta_names, term_names, weights)


@contextmanager
def _changing(path: Path) -> Iterator[h5py.File]:
    """Copy the index, let the caller change the copy, reseal its root checksum, swap it in."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    _copy(path, tmp)
    with _writing(tmp, "r+") as f:
        yield f
        f.attrs[DIGEST] = _index_digest(f)
    _commit(tmp, path)


def append_index(path: Path, rows: Mapping[str, np.ndarray], shard_rel: str, model_trials: list[int],
                 attrs: Mapping[str, Any], remove: Sequence[tuple[str, str]] = ()) -> None:
    """Copy the index, append trial rows + links to one shard, update attrs, drop the ``remove``
    links ``(group, key)`` (the pending records the rows answer), swap it in."""
    with _changing(path) as f:
        g = f["trials"]
        n_new = len(rows["trial"])
        for name, data in [*((c, rows[c]) for c in TRIAL_COLUMNS), (ROW_CRC, row_crc32(rows))]:
            ds = g[name]
            n = ds.shape[0]
            ds.resize(n + n_new, axis=0)
            if name in TRIAL_COLUMNS and _col_dtype(name) is STR:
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


def _drop_links(f: h5py.File, remove: Sequence[tuple[str, str]]) -> None:
    for group, key in remove:
        if group in f and key in f[group]:
            del f[group][key]


def update_links(path: Path, add: Sequence[Link] = (), remove: Sequence[tuple[str, str]] = (),
                 attrs: Mapping[str, Any] | None = None) -> None:
    """Drop links ``(group, key)``, then add (or replace) external links ``(group, key, file, object)``
    and set root attributes, all in one copy-change-swap of the index."""
    with _changing(path) as f:
        _drop_links(f, remove)
        for group, key, rel, obj in add:
            g = f.require_group(group)
            if key in g:
                del g[key]
            g[key] = h5py.ExternalLink(rel, obj)
        for k, v in (attrs or {}).items():
            f.attrs[k] = v


def add_link(path: Path, group: str, key: str, target_rel: str, target_obj: str,
             attrs: Mapping[str, Any] | None = None) -> None:
    """Add one external link (and set root attributes) in one copy-extend-swap of the index."""
    with _changing(path) as f:
        f.require_group(group)[key] = h5py.ExternalLink(target_rel, target_obj)
        for k, v in (attrs or {}).items():
            f.attrs[k] = v


def set_attrs(path: Path, attrs: Mapping[str, Any]) -> None:
    """Set root attributes of the index (copy, change, swap)."""
    with _changing(path) as f:
        for k, v in attrs.items():
            f.attrs[k] = v


def _plain(v: Any) -> Any:
    return v.decode() if isinstance(v, bytes) else v


def _root_attrs(f: h5py.File, where: Path, verify: bool = True) -> dict[str, Any]:
    """Root attributes of an index, its checksum checked (required from schema 2 on)."""
    attrs = {k: _plain(v) for k, v in f.attrs.items()}
    stored = attrs.pop(DIGEST, None)
    if not verify:
        return attrs
    if stored is None:
        if _file_version(f) >= 2:
            raise CorruptStore(f"{where}: the checksum of its root attributes ({DIGEST}) is missing")
    elif str(stored) != _index_digest(f):
        raise CorruptStore(f"{where}: checksum mismatch in its root attributes or column names (a flipped bit or "
                           "an edit outside varisk)")
    return attrs


def read_attrs(path: Path, verify: bool = True) -> dict[str, Any]:
    """Root attributes of an index alone (what `--resume` needs to rebuild a damaged trials table);
    ``verify=False`` skips the checksum (to read the schema version first)."""
    try:
        with h5py.File(path, "r") as f:
            return _root_attrs(f, path, verify)
    except H5_ERRORS as exc:
        raise CorruptStore(f"{path}: {exc}") from None


def read_names(path: Path) -> tuple[list[str], list[str], list[float]] | None:
    """(θ names, term names, weights) of an index whose trials columns may be damaged, or None."""
    try:
        with h5py.File(path, "r") as f:
            _root_attrs(f, path)
            _check_names(f["trials"], str(path))
            return ([str(_plain(x)) for x in f["trials/theta"].attrs["names"]],
                    [str(_plain(x)) for x in f["trials/terms"].attrs["names"]],
                    [float(w) for w in f["trials/terms"].attrs["weights"]])
    except (*H5_ERRORS, CorruptStore):
        return None


def read_links(path: Path) -> dict[str, list[str]] | None:
    """The link names per group of an index, or None if the index cannot be read."""
    try:
        with h5py.File(path, "r") as f:
            return {g: sorted(f[g], key=_natural) for g in LINK_GROUPS if g in f}
    except H5_ERRORS:
        return None


def read_link_targets(path: Path) -> dict[str, dict[str, tuple[str, str]]] | None:
    """Per group, link name -> (file relative to the run, object) of an index's external links."""
    try:
        with h5py.File(path, "r") as f:
            out: dict[str, dict[str, tuple[str, str]]] = {}
            for g in LINK_GROUPS:
                out[g] = {}
                for k in f.get(g, {}):
                    link = f[g].get(k, getlink=True)
                    if isinstance(link, h5py.ExternalLink):
                        out[g][k] = (str(link.filename), str(link.path))
            return out
    except H5_ERRORS:
        return None


def link_target(path: Path, obj: str) -> tuple[str, str] | None:
    """(file, object) an external link of the index points to, or None."""
    try:
        with h5py.File(path, "r") as f:
            link = f.get(obj, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                return str(link.filename), str(link.path)
    except H5_ERRORS:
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
    except H5_ERRORS:
        return {}
    return out


def record_ok(path: Path, root: str) -> bool:
    """Whether a selection/evaluation/model file opens, holds its root group, and every dataset
    and checksum in it verifies."""
    try:
        with h5py.File(path, "r") as f:
            if not isinstance(f.get(root), h5py.Group):
                return False
    except H5_ERRORS:
        return False
    return not verify_file(path)[0]


def read_index(path: Path) -> dict[str, Any]:
    """Root attrs, trial columns and link names of an index (raises CorruptStore)."""
    try:
        with h5py.File(path, "r") as f:
            attrs = _root_attrs(f, path)
            cols = _read_columns(f["trials"], f"{path}", crc_required=_file_version(f) >= 2)
            _check_names(f["trials"], str(path))
            meta: dict[str, Any] = {
                "theta_names": [str(_plain(x)) for x in f["trials/theta"].attrs["names"]],
                "term_names": [str(_plain(x)) for x in f["trials/terms"].attrs["names"]],
                "weights": np.asarray(f["trials/terms"].attrs["weights"], dtype=float),
            }
            links = {g: sorted((k for k in f[g]), key=_natural) for g in LINK_GROUPS if g in f}
    except H5_ERRORS as exc:
        raise CorruptStore(f"{path}: {exc}") from None
    if cols["theta"].shape[1] != len(meta["theta_names"]) or cols["terms"].shape[1] != len(meta["term_names"]) \
            or len(meta["weights"]) != len(meta["term_names"]):
        raise CorruptStore(f"{path}: trials/theta or trials/terms does not match its column names")
    check_costs(cols, meta["weights"], str(path))
    return {"attrs": attrs, "trials": cols, "links": links, **meta}


def _natural(key: str) -> tuple[int, str]:
    return (int(key), "") if key.isdigit() else (1 << 62, key)


def read_group(path: Path, obj: str) -> dict[str, Any]:
    """Attributes and datasets of one group reached through the index (links followed), its
    checksum checked."""
    try:
        with h5py.File(path, "r") as f:
            return _get_group(f[obj])
    except (*H5_ERRORS, CorruptStore) as exc:
        target = link_target(path, obj)
        where = f"{path.parent / target[0]} (linked as {obj})" if target else f"{path}:{obj}"
        raise CorruptStore(f"{where}: {str(exc).removeprefix('/' + obj.split('/')[-1] + ': ')}") from None


def read_rollout(path: Path, trial: int) -> dict[str, np.ndarray]:
    return {k: v for k, v in read_group(path, f"rollouts/{trial}").items() if isinstance(v, np.ndarray)}


def _record_file(f: h5py.File, root: str, record: Mapping[str, Any]) -> h5py.Group:
    f.attrs["schema_version"] = SCHEMA_VERSION
    g = f.create_group(root)
    for key, value in record.items():
        _put_value(g, key, value)
    _seal(g)
    return g


def _put_series(g: h5py.Group, key: str, series: Mapping[str, np.ndarray]) -> None:
    rg = g.require_group("rollouts").create_group(key)
    for name, arr in series.items():
        _dataset(rg, name, np.asarray(arr))


def write_record(path: Path, root: str, record: Mapping[str, Any],
                 rollouts: Mapping[str, Mapping[str, np.ndarray]] | None = None) -> None:
    """Write a selection or evaluation file: one group of attrs/datasets (+ optional rollouts)."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    with _writing(tmp) as f:
        g = _record_file(f, root, record)
        for key, series in (rollouts or {}).items():
            _put_series(g, key, series)
    _commit(tmp, path)


class RolloutWriter:
    """The rollouts of a record written as they come (`varisk evaluate`'s batches), so memory holds
    one batch, not every rollout: ``add(key, series)`` per rollout, then ``finish(record)`` writes
    the record's group and commits the file, or ``abort()`` deletes it. The file is a temporary
    one until ``finish`` (nothing links it; the next writer of the folder deletes a leftover)."""

    def __init__(self, path: Path, root: str) -> None:
        self.path, self.root = path, root
        self._tmp = path.with_name(path.name + TMP_SUFFIX)
        self._tmp.unlink(missing_ok=True)
        self._ctx = _writing(self._tmp)
        self._f = self._ctx.__enter__()
        self._staged = self._f.create_group("staged")

    def add(self, key: str, series: Mapping[str, np.ndarray]) -> None:
        _put_series(self._staged, key, series)

    def finish(self, record: Mapping[str, Any]) -> None:
        try:
            g = _record_file(self._f, self.root, record)
            if "rollouts" in self._staged:
                self._f.move("staged/rollouts", f"{g.name}/rollouts")
            del self._f["staged"]
        except BaseException as exc:
            self._ctx.__exit__(type(exc), exc, exc.__traceback__)
            raise
        self._ctx.__exit__(None, None, None)
        _commit(self._tmp, self.path)

    def abort(self) -> None:
        try:
            self._ctx.__exit__(None, None, None)
        finally:
            self._tmp.unlink(missing_ok=True)


def is_hdf5(path: Path) -> bool:
    try:
        return bool(h5py.is_hdf5(str(path)))
    except OSError:
        return False


def verify_file(path: Path, weights: Sequence[float] | None = None) -> tuple[list[str], int]:
    """Read every dataset of one store file (Fletcher-32), check every checksum in it (row CRCs,
    group sha256s) and cost == Σ w·terms; external links are not followed. Returns (problems, checks
    passed)."""
    problems: list[str] = []
    checks = [0]
    try:
        with h5py.File(path, "r") as f:
            version = _file_version(f)
            if "trials" in f:
                if f.attrs.get("kind") != "varisk-shard":
                    try:
                        _root_attrs(f, path)
                        _check_names(f["trials"], str(path))
                        checks[0] += 2 if DIGEST in f.attrs else 0
                    except CorruptStore as exc:
                        problems.append(str(exc))
                try:
                    cols = _read_columns(f["trials"], str(path), crc_required=version >= 2)
                    checks[0] += len(cols["trial"]) if ROW_CRC in f["trials"] else 0
                    w = f["trials/terms"].attrs.get("weights", weights)
                    if w is not None:
                        check_costs(cols, np.asarray(w, dtype=float), str(path))
                except (*H5_ERRORS, CorruptStore) as exc:
                    problems.append(str(exc) if isinstance(exc, CorruptStore) else f"{path}: trials: {exc}")

            def visit(name: str, obj: Any) -> None:
                try:
                    if isinstance(obj, h5py.Dataset):
                        obj[()]
                        checks[0] += 1 if obj.fletcher32 else 0
                    elif isinstance(obj, h5py.Group) and name != "trials" and (
                            DIGEST in obj.attrs or (version >= 2 and _sealed(obj))):
                        _check_group(obj, f"{path}:/{name}")
                        checks[0] += 1
                except (*H5_ERRORS, CorruptStore) as exc:
                    problems.append(str(exc) if isinstance(exc, CorruptStore) else f"{path}:/{name}: {exc}")

            _visit_local(f, visit)
    except H5_ERRORS as exc:
        problems.append(f"{path}: does not read ({exc})")
    return problems, checks[0]


#: The root group of each record file (selections, evaluations, end-of-run models).
_RECORD_ROOTS = ("selection", "evaluation", "model", "pending")


def _visit_local(f: h5py.File, fn: Callable[[str, Any], None]) -> None:
    """Call ``fn(name, object)`` for every object of the file reached by hard links (external links
    of an index are checked where they point)."""
    def walk(g: h5py.Group, prefix: str) -> None:
        for k in g:
            if isinstance(g.get(k, getlink=True), (h5py.ExternalLink, h5py.SoftLink)):
                continue
            obj = g[k]
            name = f"{prefix}{k}"
            fn(name, obj)
            if isinstance(obj, h5py.Group):
                walk(obj, name + "/")
    walk(f, "")
