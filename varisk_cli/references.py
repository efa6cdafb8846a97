"""Policies taken from another stored run by reference: ``{run, selection, kappa | row}``.

A run can start from, or a task can execute, a policy selected in another run (thesis 5.3.2: RSSGD
continued from an offline risk-averse selection; 6.4: the switch runs the κ = 2 recovery policy of a
variable-risk run and the bracing stiffness of a bracing run). `resolve` reads the referenced
selection row once, at validation, and returns a `StoredPolicy` that carries θ and where it came
from; its `provenance` goes into the new run's provenance so the reference stays auditable after the
other run changes. `check_compatible` refuses a policy of another kind, dimension or bounds.

A reference is a mapping ``{run: PATH, selection: ID, kappa: K}`` (or ``row: I`` instead of κ; with
neither, the selection must have exactly one row) or the string ``"PATH:ID"`` / ``"PATH:ID:ROW"``.
Relative run paths are taken from ``base_dir`` (the config file's folder or the working directory).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from varisk_cli.errors import UserError

#: Keys a reference mapping may hold.
KEYS = ("run", "selection", "kappa", "row")


@dataclass(frozen=True)
class Reference:
    """Where a stored policy lives: a run folder, a selection id and which of its rows."""

    run: str
    selection: int
    kappa: float | None = None
    row: int | None = None


@dataclass(frozen=True)
class StoredPolicy:
    """One selected policy of a stored run, resolved.

    Attributes:
        run: absolute run folder. selection: selection id. row: row within the selection.
        kappa: the row's κ (NaN if its criterion has none). criterion: the row's criterion.
        label: the selection's label. theta: (D,) physical θ. task: the run's task name.
        policy: the run's resolved policy section (kind, bounds, settings). config_hash: the
        run's config hash.
    """

    run: str
    selection: int
    row: int
    kappa: float
    criterion: str
    label: str
    theta: np.ndarray
    task: str
    policy: dict[str, Any]
    config_hash: str

    def provenance(self, prefix: str) -> dict[str, str]:
        """Flat string entries for a run's provenance, keys prefixed (e.g. ``start.run``)."""
        return {
            f"{prefix}.run": self.run,
            f"{prefix}.selection": str(self.selection),
            f"{prefix}.row": str(self.row),
            f"{prefix}.kappa": repr(self.kappa),
            f"{prefix}.criterion": self.criterion,
            f"{prefix}.theta": repr([float(x) for x in self.theta]),
            f"{prefix}.config_hash": self.config_hash,
        }

    def as_config(self) -> dict[str, Any]:
        """The resolved reference as written into a resolved config (θ included, so a later reader
        sees what ran even if the referenced run is gone)."""
        return {"run": self.run, "selection": self.selection, "row": self.row,
                "kappa": None if math.isnan(self.kappa) else self.kappa,
                "theta": [float(x) for x in self.theta]}


def parse_reference(value: Any, field: str) -> Reference:
    """A `Reference` from a mapping or a ``PATH:ID[:ROW]`` string; UserError naming ``field``."""
    example = "e.g. {run: results/ubot-lift, selection: 2, kappa: 2} or results/ubot-lift:2"
    if isinstance(value, str):
        head, _, last = value.rpartition(":")
        if head and last.strip().isdigit():
            path, _, mid = head.rpartition(":")
            if path and mid.strip().isdigit():  # PATH:ID:ROW
                return Reference(path, int(mid), None, int(last))
            return Reference(head, int(last))  # PATH:ID
        raise UserError(field, "a policy reference must look like RUN:SELECTION", example, value)
    if not isinstance(value, Mapping):
        raise UserError(field, "a policy reference must be a mapping or a RUN:SELECTION string", example, value)
    unknown = sorted(set(value) - set(KEYS))
    if unknown:
        raise UserError(f"{field}.{unknown[0]}", "unknown key in a policy reference",
                        f"known keys: {', '.join(KEYS)}", value[unknown[0]])
    if not isinstance(value.get("run"), str) or not value["run"]:
        raise UserError(f"{field}.run", "a policy reference needs the run folder", example, value.get("run"))
    sel = value.get("selection")
    if isinstance(sel, bool) or not isinstance(sel, int) or sel < 0:
        raise UserError(f"{field}.selection", "the selection id must be a whole number ≥ 0",
                        "`varisk inspect RUN` lists a run's selections", sel)
    kappa, row = value.get("kappa"), value.get("row")
    if kappa is not None and row is not None:
        raise UserError(field, "give either kappa or row, not both", "kappa picks the row selected at that κ", value)
    if kappa is not None:
        if isinstance(kappa, bool) or not isinstance(kappa, int | float) or not math.isfinite(float(kappa)):
            raise UserError(f"{field}.kappa", "κ must be a finite number", "e.g. kappa: 2", kappa)
        kappa = float(kappa)
    if row is not None and (isinstance(row, bool) or not isinstance(row, int) or row < 0):
        raise UserError(f"{field}.row", "the row must be a whole number ≥ 0", "rows count from 0", row)
    return Reference(value["run"], sel, kappa, row)


def resolve(ref: Reference | Any, field: str, base_dir: str | Path | None = None) -> StoredPolicy:
    """Read the referenced selection row; UserError naming ``field`` for a missing run, selection or row."""
    from varisk_cli.store.run import RunStore, is_run

    if not isinstance(ref, Reference):
        ref = parse_reference(ref, field)
    path = Path(ref.run).expanduser()
    if not path.is_absolute() and base_dir is not None and not path.exists():
        path = Path(base_dir) / path
    if not path.exists() or not is_run(path):
        raise UserError(f"{field}.run", f"{ref.run} is not a varisk run folder",
                        "give the folder of a stored run; `varisk ls` lists runs", ref.run)
    try:
        store = RunStore.open(path)
        sel = store.selection(ref.selection)
    except UserError as exc:
        raise UserError(f"{field}.selection" if exc.field == "--selection" else f"{field}.run",
                        exc.message, exc.fix, exc.value) from None
    thetas = np.atleast_2d(np.asarray(sel["theta"], dtype=float))
    kappas = np.atleast_1d(np.asarray(sel.get("kappa", [math.nan] * len(thetas)), dtype=float))
    criteria = _criteria(sel.get("criterion", ""), len(thetas))
    row = _pick_row(ref, kappas, field)
    # The stored config is the resolved one (every default filled in, validated when the run
    # started), so its task and policy are read as they are; validating them again here would
    # make this module, which config.py calls, call config.py back.
    resolved = yaml.safe_load(store.config_yaml) or {}
    return StoredPolicy(run=str(path.resolve()), selection=ref.selection, row=row, kappa=float(kappas[row]),
                        criterion=criteria[row], label=str(sel.get("label", "")), theta=thetas[row].copy(),
                        task=str(resolved["task"]["name"]), policy=dict(resolved["policy"]),
                        config_hash=str(store.attrs.get("config_hash", "")))


def _criteria(raw: Any, n: int) -> list[str]:
    import json

    try:
        out = json.loads(raw) if isinstance(raw, str) and raw.startswith("[") else [str(raw)] * n
    except ValueError:
        out = [str(raw)] * n
    return [str(c) for c in out] + [""] * (n - len(out))


def _pick_row(ref: Reference, kappas: np.ndarray, field: str) -> int:
    n = len(kappas)
    known = ", ".join(f"row {i}: κ={k:g}" for i, k in enumerate(kappas))
    if ref.row is not None:
        if ref.row >= n:
            raise UserError(f"{field}.row", f"selection {ref.selection} has {n} row(s)", f"its rows: {known}", ref.row)
        return ref.row
    if ref.kappa is not None:
        hits = [i for i, k in enumerate(kappas) if math.isclose(k, ref.kappa, rel_tol=1e-9, abs_tol=1e-12)]
        if not hits:
            raise UserError(f"{field}.kappa", f"selection {ref.selection} has no row at κ={ref.kappa:g}",
                            f"its rows: {known}", ref.kappa)
        return hits[0]
    if n != 1:
        raise UserError(field, f"selection {ref.selection} has {n} rows; say which",
                        f"add kappa: K or row: I ({known})")
    return 0


def check_compatible(stored: StoredPolicy, *, policy: Mapping[str, Any], field: str,
                     task: str | None = None) -> None:
    """Refuse a stored policy that cannot run here: another task (when ``task`` is given), another
    policy kind, other parameter names or other bounds."""
    if task is not None and stored.task != task:
        raise UserError(f"{field}.run", f"the referenced run is of task {stored.task!r}, not {task!r}",
                        f"reference a run of task {task!r}", stored.run)
    if stored.policy.get("kind") != policy.get("kind"):
        raise UserError(f"{field}.run", f"the referenced policy is of kind {stored.policy.get('kind')!r}, "
                        f"this run's is {policy.get('kind')!r}", "reference a run with the same policy kind", stored.run)
    mine = {k: tuple(map(float, v)) for k, v in dict(policy.get("bounds") or {}).items()}
    theirs = {k: tuple(map(float, v)) for k, v in dict(stored.policy.get("bounds") or {}).items()}
    if list(mine) != list(theirs):
        raise UserError(f"{field}.run", f"the referenced policy has parameters {list(theirs)}, this run's are {list(mine)}",
                        "reference a run with the same policy parameters", stored.run)
    diff = [k for k in mine if not np.allclose(mine[k], theirs[k], rtol=0, atol=1e-12)]
    if diff:
        k = diff[0]
        raise UserError(f"{field}.run", f"bounds of {k!r} differ: referenced {theirs[k]}, this run {mine[k]}",
                        "use the same policy bounds as the referenced run", stored.run)


def resolve_start(value: Any, *, task: str, policy: Mapping[str, Any], theta0: Any, dim: int,
                  field: str = "algorithm.start") -> dict[str, Any]:
    """``algorithm.start`` resolved: the referenced policy, checked against this run's task and
    policy, as `StoredPolicy.as_config` (θ included). An already resolved mapping (one holding
    ``theta``, as a stored run's resolved config does) is kept without reading the other run again,
    so a run stays resumable after the run it started from has moved. ``theta0`` (the algorithm's
    own start) must be empty or equal to the referenced θ."""
    if isinstance(value, Mapping) and "theta" in value:
        theta = value.get("theta")
        if (not isinstance(theta, list) or len(theta) != dim
                or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in theta)):
            raise UserError(f"{field}.theta", f"a resolved start needs {dim} finite numbers",
                            "drop theta to resolve the reference again", theta)
        out = {k: value.get(k) for k in ("run", "selection", "row", "kappa")} | {"theta": [float(x) for x in theta]}
    else:
        stored = resolve(value, field)
        check_compatible(stored, policy=policy, field=field, task=task)
        out = stored.as_config()
    given = list(theta0 or [])
    if given and not np.allclose(np.asarray(given, dtype=float), np.asarray(out["theta"], dtype=float), rtol=0, atol=1e-12):
        raise UserError(f"{field}", "both algorithm.start and algorithm.theta0 give the initial policy",
                        "drop theta0 (the start's θ becomes it)", given)
    return out


def start_provenance(start: Mapping[str, Any] | None) -> dict[str, str]:
    """Provenance entries ``start.run``, ``start.selection``, ``start.row``, ``start.kappa``,
    ``start.theta`` of a resolved ``algorithm.start`` (none without one)."""
    if not start:
        return {}
    return {f"start.{k}": (repr(start.get(k)) if k in ("kappa", "theta") else str(start.get(k)))
            for k in ("run", "selection", "row", "kappa", "theta")}
