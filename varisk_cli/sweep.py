"""Multirun sweeps: ``varisk run CFG -m seed=0:5 algorithm.model.kind=gp,vhgp`` (Hydra's convention).

An override whose value lists several choices — ``a,b,c`` (commas outside brackets and quotes)
or an integer range ``start:stop[:step]`` (Python's ``range``, stop excluded) — is a sweep axis;
the sweep is the product of its axes, one ordinary run per member. Members are named by a
template (default ``{name}`` plus ``-<last key><value>`` per axis, so a seed sweep gives
``{name}-seed{seed}``) and live in one sweep folder, whose ``sweep.json`` records the command,
the axes and every member's overrides, written atomically before the first member starts.
"""

from __future__ import annotations

import itertools
import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from varisk_cli.errors import UserError

SWEEP_FILE = "sweep.json"
#: Members a sweep may have unless ``--max-members`` raises it: each member is a run folder and a
#: config in memory, so a typo (``seed=0:100000000``) must be refused before anything is built.
MAX_MEMBERS = 1000
SWEEP_SCHEMA = "varisk-sweep"
SWEEP_VERSION = 1

_RANGE_RE = re.compile(r"^(-?\d+):(-?\d+)(?::(-?\d+))?$")
_PLACEHOLDER_RE = re.compile(r"\{([^{}]+)\}")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass(frozen=True)
class Member:
    """One run of a sweep: its name, every override it runs with, and its value on each axis."""

    name: str
    overrides: tuple[str, ...]
    values: dict[str, str] = field(default_factory=dict)


def split_choices(raw: str) -> list[str]:
    """The choices of one override value: ``0:5`` → 0…4, ``a,b`` → [a, b]; a YAML list or mapping
    (``[1,2]``, ``{a: 1}``) and a quoted string stay one choice."""
    m = _RANGE_RE.match(raw.strip())
    if m:
        start, stop, step = int(m.group(1)), int(m.group(2)), int(m.group(3) or 1)
        if step == 0 or not range(start, stop, step):
            raise UserError("-m", f"the range {raw!r} is empty", "use start:stop with start < stop, e.g. seed=0:5 (0 … 4)", raw)
        return [str(v) for v in range(start, stop, step)]
    out, depth, quote, cur = [], 0, "", ""
    for ch in raw:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur)
            cur = ""
            continue
        cur += ch
    out.append(cur)
    if len(out) > 1 and any(not c.strip() for c in out):
        raise UserError("-m", f"the choices {raw!r} contain an empty one", "list values as a,b,c without empty entries", raw)
    return [c.strip() for c in out] if len(out) > 1 else [raw]


def count_choices(raw: str) -> int:
    """How many choices `split_choices` would return, without building them (a range's length is
    arithmetic, so ``0:100000000`` costs nothing)."""
    m = _RANGE_RE.match(raw.strip())
    if m:
        start, stop, step = int(m.group(1)), int(m.group(2)), int(m.group(3) or 1)
        return len(range(start, stop, step)) if step else 0
    return len(split_choices(raw))


def check_size(overrides: Sequence[str], max_members: int = MAX_MEMBERS) -> int:
    """The number of members the overrides sweep, refused above ``max_members`` before any
    choice list is built."""
    total = 1
    for item in overrides:
        if "=" in item:
            total *= max(1, count_choices(item.split("=", 1)[1]))
    if total > max_members:
        raise UserError("-m", f"the sweep has {total:,} members, more than the limit of {max_members:,} (each is a run)",
                        f"narrow the ranges, or raise the limit with --max-members {total}", " ".join(overrides))
    return total


def axes(overrides: Sequence[str], max_members: int = MAX_MEMBERS) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """Split overrides into fixed ones (``key=value``) and sweep axes ``(key, choices)`` (at most
    ``max_members`` members in all, counted before any choice is built)."""
    check_size(overrides, max_members)
    fixed: list[str] = []
    found: list[tuple[str, list[str]]] = []
    for item in overrides:
        if "=" not in item:
            raise UserError(item, "an override must look like key.path=value", "e.g. seed=0:5 or algorithm.model.kind=gp,vhgp")
        key, raw = item.split("=", 1)
        key = key.strip()
        choices = split_choices(raw)
        if key in {k for k, _ in found} or any(f.split("=", 1)[0].strip() == key for f in fixed):
            raise UserError(key, f"{key} is given twice", "give each key once, with all its values: key=a,b")
        if key == "name":
            raise UserError("name", "a sweep names its members from --name-template, not from name=",
                            "use --name-template '{name}-seed{seed}' (placeholders: name and the swept keys)")
        if len(choices) > 1:
            found.append((key, choices))
        else:
            fixed.append(f"{key}={raw}")
    return fixed, found


def default_template(found: Sequence[tuple[str, Sequence[str]]]) -> str:
    """``{name}`` plus, per axis, ``-<last key segment>{key}`` for numbers and ``-{key}`` for words:
    ``seed=0:3 algorithm.model.kind=gp,vhgp`` → ``{name}-seed{seed}-{algorithm.model.kind}``."""
    def numeric(v: str) -> bool:
        try:
            float(v)
        except ValueError:
            return False
        return True

    return "{name}" + "".join(f"-{k.split('.')[-1]}{{{k}}}" if all(numeric(v) for v in vs) else f"-{{{k}}}" for k, vs in found)


def render_name(template: str, name: str, values: dict[str, str]) -> str:
    """Fill a name template's placeholders (``{name}`` and the swept keys) and check the result."""
    known = {"name": name, **values}

    def sub(m: re.Match[str]) -> str:
        key = m.group(1).strip()
        if key not in known:
            raise UserError("--name-template", f"the placeholder {{{key}}} is neither name nor a swept key",
                            f"use {{name}} or one of: {', '.join('{' + k + '}' for k in values) or '(no swept keys)'}", template)
        return known[key]

    out = _PLACEHOLDER_RE.sub(sub, template)
    if not _NAME_RE.match(out):
        raise UserError("--name-template", f"the member name {out!r} is not a valid run name",
                        "names may hold letters, digits and _ . - only; pick a template whose values fit", template)
    return out


def members(name: str, overrides: Sequence[str], template: str | None = None,
            max_members: int = MAX_MEMBERS) -> tuple[list[Member], list[tuple[str, list[str]]]]:
    """The sweep's members in product order (the last axis varies fastest) and its axes.

    ``name`` is the config's name after the fixed overrides. Raises UserError when there is no
    axis, or when two members would get the same name.
    """
    fixed, found = axes(overrides, max_members)
    if not found:
        raise UserError("-m", "-m needs at least one override with several values",
                        "e.g. varisk run CFG -m seed=0:5 or algorithm.model.kind=gp,vhgp")
    tmpl = template or default_template(found)
    out: list[Member] = []
    for combo in itertools.product(*(c for _, c in found)):
        values = {k: v for (k, _), v in zip(found, combo, strict=True)}
        member = render_name(tmpl, name, values)
        out.append(Member(member, tuple(fixed + [f"{k}={v}" for k, v in values.items()] + [f"name={member}"]), values))
    names = [m.name for m in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError("--name-template", f"members would share the name(s) {', '.join(dup)}",
                        "put every swept key in the template, e.g. '{name}-seed{seed}-{algorithm.model.kind}'", tmpl)
    return out, found


def record(*, config: str, command: list[str], template: str, fixed: Sequence[str], found: Sequence[tuple[str, list[str]]],
           members_: Sequence[Member]) -> dict[str, Any]:
    """What ``sweep.json`` holds (member paths are relative to the sweep folder)."""
    return {"schema": SWEEP_SCHEMA, "schema_version": SWEEP_VERSION, "config": config, "command": list(command),
            "name_template": template, "fixed": list(fixed), "axes": {k: list(v) for k, v in found},
            "members": [{"name": m.name, "run": m.name, "overrides": list(m.overrides), "values": m.values} for m in members_]}


def write_record(folder: Path, data: dict[str, Any]) -> Path:
    """Write ``sweep.json`` atomically (temporary file, fsync, rename, folder fsync)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / SWEEP_FILE
    tmp = folder / (SWEEP_FILE + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=2)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    return path


def is_sweep(path: Path) -> bool:
    return (Path(path) / SWEEP_FILE).is_file()


def read_record(folder: Path) -> dict[str, Any]:
    path = Path(folder) / SWEEP_FILE
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError("SWEEP", f"{path} is not a readable sweep record ({exc})", "give a folder written by varisk run -m") from None
    if not isinstance(data, dict) or data.get("schema") != SWEEP_SCHEMA:
        raise UserError("SWEEP", f"{path} was not written by varisk run -m", "give a folder written by varisk run -m")
    return data


def member_dirs(folder: Path) -> list[Path]:
    """The run folders of a sweep's members, in the recorded order (members not yet run included)."""
    return [Path(folder) / str(m["run"]) for m in read_record(folder)["members"]]
