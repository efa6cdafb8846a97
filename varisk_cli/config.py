"""The experiment config: pydantic models of the YAML, and the only place user input is validated.

Loading is two-step:

1. *structure* — `ExperimentConfig` checks shapes and types (unknown keys rejected, finite
   numbers, positive budgets);
2. *meaning* — `resolve` checks names against the registries (task, policy, algorithm,
   criterion, cost term), validates task params, policy settings and algorithm/phase settings
   against what each component declares, and fills in every default, so the config stored in a
   run is complete and `varisk run` on it again gives the same run.

Every failure becomes a `ConfigError` (a `UserError`): field path, message, value given, fix.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import re
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, field_validator

from varisk_cli.errors import UserError, did_you_mean

NAME_RE = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"
#: Longest run name: a folder name (most file systems allow 255 bytes) with room for suffixes.
MAX_NAME = 100
#: Most κ values of `evaluation.kappas` (as for `varisk reselect --kappa`), new rollouts per
#: selected policy, and worker processes: each one costs memory or a process.
MAX_KAPPAS = 1000
MAX_REPEATS = 100_000
MAX_WORKERS = 256
#: Budgets above these sizes are allowed but `varisk validate` warns about them (see budget_warnings).
LARGE_TRIALS = 10_000
LARGE_MODEL_TRIALS = 1_000
LARGE_EVALUATION = 10_000
#: Address schemes a Dask client accepts (distributed's comm registry).
DASK_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss", "inproc")


class ConfigError(UserError):
    """One or more config problems; `render` lists each with its field path."""

    def __init__(self, problems: list[UserError]) -> None:
        self.problems = problems
        first = problems[0]
        super().__init__(first.field, first.message, first.fix, first.value)

    def render(self) -> str:
        if not getattr(self, "problems", None):
            return super().render()
        lines = [f"config has {len(self.problems)} problem(s):"] if len(self.problems) > 1 else []
        lines += [p.render() for p in self.problems]
        return "\n".join(lines)


def _finite(v: float) -> float:
    if isinstance(v, float) and not math.isfinite(v):
        raise ValueError("must be a finite number, not NaN or inf")
    return v


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=True)


class TaskConfig(_Strict):
    """Which system to optimise."""

    name: str = Field(description="Registered task name (see `varisk tasks`), or `python` for a user function.")
    params: dict[str, Any] = Field(default_factory=dict,
                                   description="Task parameters; unknown names are rejected, omitted ones take the task's defaults.")


class PolicyConfig(_Strict):
    """The policy parameterization: what θ means and where it may lie."""

    kind: str | None = Field(default=None, description="Parameterization kind (scalar, bang_bang, spline, exponential); default: the task's first.")
    bounds: dict[str, tuple[float, float]] | None = Field(
        default=None, description="`name: [lower, upper]` per parameter in physical units; default: the task's bounds.")
    settings: dict[str, Any] = Field(default_factory=dict, description="Kind-specific settings (e.g. max_speed for spline).")

    @field_validator("bounds")
    @classmethod
    def _bounds_ok(cls, v: dict[str, tuple[float, float]] | None) -> dict[str, tuple[float, float]] | None:
        if v is None:
            return v
        if not v:
            raise ValueError("needs at least one parameter")
        for name, (lo, hi) in v.items():
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"bounds of {name!r} must be finite numbers")
            if lo >= hi:
                raise ValueError(f"lower bound of {name!r} ({lo}) must be below its upper bound ({hi})")
            if not math.isfinite(hi - lo):
                raise ValueError(f"bounds of {name!r} are too far apart to scale (their span overflows)")
        return v


class CostConfig(_Strict):
    """How named cost terms are combined: J = Σ_k w_k · term_k (eq. 5.17)."""

    weights: dict[str, float] | None = Field(default=None, description="Weight per named cost term; default: the task's (the thesis' cost function). Terms left out get weight 0.")

    @field_validator("weights")
    @classmethod
    def _weights_finite(cls, v: dict[str, float] | None) -> dict[str, float] | None:
        for k, w in (v or {}).items():
            if not math.isfinite(w):
                raise ValueError(f"weight of {k!r} must be a finite number")
        return v


class PhaseConfig(BaseModel):
    """One phase: a criterion for a number of trials; other keys are the criterion's settings."""

    model_config = ConfigDict(extra="allow")
    criterion: str = Field(description="Proposal rule of the phase (random, grid, ei, cb, rcb, eri, ...).")
    trials: int = Field(gt=0, description="Number of trials (rollouts) the phase runs; > 0.")


class AlgorithmConfig(BaseModel):
    """The learning algorithm; keys besides name/phases are the algorithm's settings."""

    model_config = ConfigDict(extra="allow")
    name: str = Field(description="Algorithm name (random, grid, bo, vbo, rssgd, cmaes, mvbo).")
    phases: list[PhaseConfig] = Field(min_length=1, description="Phases run in order.")


class EvaluationConfig(_Strict):
    """What to do once learning ends: CB selections per κ, optionally re-evaluated with new rollouts."""

    kappas: list[float] = Field(default_factory=list, description="Risk factors κ for which a policy is selected at the end (criterion below).")
    criterion: str = Field(default="cb", description="Selection criterion for the end-of-run selections.")
    spread: Literal["total", "noise", "supported"] = Field(default="total", description="What the selection's spread prices (cb, var, cvar): total (thesis, V_q), noise (outcomes only) or supported (the outcomes' spread the data support: a risk-seeking pick gains nothing from extrapolating; criteria.SPREADS).")
    repeats: int = Field(default=0, ge=0, le=MAX_REPEATS, description="New rollouts of each selected policy (0: select only).")

    @field_validator("kappas")
    @classmethod
    def _kappas_finite(cls, v: list[float]) -> list[float]:
        if len(v) > MAX_KAPPAS:
            raise ValueError(f"at most {MAX_KAPPAS} values")
        for k in v:
            _finite(k)
        return v


class ExecutorConfig(_Strict):
    """Where rollouts run."""

    kind: Literal["serial", "process", "dask"] = Field(default="serial", description="serial (in-process), process (local pool), dask (distributed).")
    workers: int = Field(default=1, gt=0, le=MAX_WORKERS, description="Worker processes for `process` (and local Dask clusters), at most 256.")
    address: str | None = Field(default=None, description="Dask scheduler address (tcp://host:port); none: start a LocalCluster.")

    @field_validator("address")
    @classmethod
    def _address_ok(cls, v: str | None) -> str | None:
        if v is None:
            return v
        scheme, sep, rest = v.partition("://")
        if not sep or scheme not in DASK_SCHEMES or not rest:
            raise ValueError(f"must look like tcp://host:port (schemes: {', '.join(DASK_SCHEMES)})")
        if scheme != "inproc":
            host, colon, port = rest.rpartition(":")
            if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ValueError("must end in :port with a port number 1-65535, e.g. tcp://10.0.0.5:8786")
        return v


class OutputConfig(_Strict):
    """Where the run is written and what it keeps."""

    dir: str = Field(default="results", min_length=1, description="Folder that holds run folders; the run is `<dir>/<name>`.")
    series: bool = Field(default=True, description="Store every rollout's full time series (false: term integrals, flags and seeds only; each rollout stays replayable from its seed).")
    shard_size: int = Field(default=64, gt=0, description="Most trials per shard file: a crash loses at most the shard being written.")


class ExperimentConfig(_Strict):
    """A whole experiment. Every field is documented; `varisk validate CFG` prints the resolved form."""

    name: str = Field(pattern=NAME_RE, max_length=MAX_NAME, description="Run name: letters, digits, `_ . -` (at most 100); the run folder is output.dir/name.")
    seed: int = Field(default=0, ge=0, le=2**63 - 1, description="Root seed: every rollout's seed is derived from it (SeedSequence).")
    task: TaskConfig
    policy: PolicyConfig = Field(default_factory=PolicyConfig)
    cost: CostConfig = Field(default_factory=CostConfig)
    algorithm: AlgorithmConfig
    evaluation: EvaluationConfig = Field(default_factory=EvaluationConfig)
    executor: ExecutorConfig = Field(default_factory=ExecutorConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)

    @field_validator("seed", mode="before")
    @classmethod
    def _seed_int(cls, v: Any) -> Any:
        if isinstance(v, float):
            raise ValueError("must be a whole number")
        return v

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def digest(self) -> str:
        """sha256 of the canonical JSON of the resolved config (stored as `config_hash`)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()

    def comparable(self) -> dict[str, Any]:
        """The part of the config that must match for `--resume`: the executor may change, and so
        may ``output.dir`` (where the run lives does not change what it computes: a moved run is
        resumed with ``output.dir=NEW`` or ``--out``)."""
        d = self.to_dict()
        d.pop("executor", None)
        d.get("output", {}).pop("dir", None)
        return d


# ----------------------------------------------------------------------------------------------
# Loading


def _model_at(path: Sequence[Any], model: Any = None) -> Any:
    """The pydantic model class whose fields a config location ``path`` holds (or None)."""
    import types
    import typing

    model = model or ExperimentConfig
    for part in path:
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
        if isinstance(part, int):
            continue
        field = model.model_fields.get(str(part))
        if field is None:
            return None
        model = field.annotation
        while typing.get_origin(model) in (list, typing.Union, types.UnionType):  # list[X], X | None
            model = next((a for a in typing.get_args(model) if a is not type(None)), None)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _problems_from(err: ValidationError, prefix: str = "") -> list[UserError]:
    errors = err.errors()
    # A misspelt required key shows as "missing" (and, in a strict section, as an extra key too):
    # it is said once, as the typo with the key it stands for.
    typos: dict[tuple[Any, ...], str] = {}  # location of the misspelt key -> the key it stands for
    for e in errors:
        if e["type"] == "missing" and isinstance(e.get("input"), dict):
            model = _model_at(e["loc"][:-1])
            for key in e["input"]:
                if (model is None or key not in model.model_fields) and did_you_mean(str(key), [str(e["loc"][-1])]):
                    typos[(*e["loc"][:-1], key)] = str(e["loc"][-1])
    covered = {(*t[:-1], v) for t, v in typos.items()}
    out: list[UserError] = []
    said: set[str] = set()
    for e in errors:
        loc_t = tuple(p for p in e["loc"] if not str(p).startswith("function-after"))
        if e["type"] == "missing" and loc_t in covered:
            continue
        loc = ".".join(str(p) for p in loc_t)
        field = f"{prefix}{loc}" if loc else prefix.rstrip(".") or "config"
        msg, fix = e["msg"], "add it" if e["type"] == "missing" else "correct the value"
        if e["type"] == "extra_forbidden":
            model = _model_at(loc_t[:-1])
            known = sorted(model.model_fields) if model else []
            meant = typos.get(loc_t) or next(iter(difflib.get_close_matches(str(loc_t[-1]), known, n=1, cutoff=0.7)), None)
            msg = f"unknown key {str(loc_t[-1])!r}" + (f" — did you mean {meant!r}?" if meant else "")
            fix = (f"rename it to {meant}" if meant else
                   f"remove it; the keys here: {', '.join(known)}" if known else "remove it or check its spelling")
        value = e.get("input") if e["type"] not in ("missing", "extra_forbidden") else None
        if field not in said:
            said.add(field)
            out.append(UserError(field, msg, fix, None if isinstance(value, dict) else value))
    for loc_t, meant in typos.items():  # a section that allows other keys (a phase) raised no extra-key error
        field = prefix + ".".join(str(p) for p in loc_t)
        if field not in said:
            said.add(field)
            out.append(UserError(field, f"unknown key {str(loc_t[-1])!r} — did you mean {meant!r}?", f"rename it to {meant}"))
    return out


#: A config is a few kB; these bounds keep a hostile or mistaken file (a YAML "billion laughs"
#: alias bomb, a data file given by mistake) from taking minutes and gigabytes to parse.
MAX_CONFIG_BYTES = 1 << 20
MAX_YAML_NODES = 100_000


def _yaml_nodes(node: yaml.Node, path: str, memo: dict[int, int], active: set[int]) -> int:
    """Size of ``node`` with every alias expanded; raises UserError on a duplicate key or a cycle."""
    key = id(node)
    if key in active:
        raise UserError(path or "CONFIG", "a YAML alias refers to a node that contains it (a recursive structure)",
                        "write the value out instead of aliasing it into itself")
    if key in memo:
        return memo[key]
    active.add(key)
    size = 1
    if isinstance(node, yaml.SequenceNode):
        for i, child in enumerate(node.value):
            size += _yaml_nodes(child, f"{path}.{i}" if path else str(i), memo, active)
    elif isinstance(node, yaml.MappingNode):
        seen: dict[tuple[str, str], int] = {}
        for k, v in node.value:
            if isinstance(k, yaml.ScalarNode) and k.tag != "tag:yaml.org,2002:merge":
                name = f"{path}.{k.value}" if path else str(k.value)
                if (k.tag, k.value) in seen:
                    raise UserError(name, f"the key appears twice in this mapping (lines {seen[(k.tag, k.value)]} and "
                                    f"{k.start_mark.line + 1}); YAML would silently keep only the last",
                                    "remove or rename one of them")
                seen[(k.tag, k.value)] = k.start_mark.line + 1
            else:
                name = path
            size += _yaml_nodes(k, name, memo, active) + _yaml_nodes(v, name, memo, active)
    active.discard(key)
    memo[key] = size
    if size > MAX_YAML_NODES:
        raise UserError(path or "CONFIG", f"the config expands to more than {MAX_YAML_NODES} YAML values (through "
                        "aliases or sheer size); a config is a few dozen", "write the config out without nested aliases")
    return size


def _load_yaml_text(text: str) -> Any:
    """``yaml.safe_load`` with duplicate keys refused and the alias-expanded size bounded."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _yaml_nodes(node, "", {}, set())
        return loader.construct_document(node)
    finally:
        loader.dispose()


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Parse a YAML config file into a dict (errors name the file and line)."""
    p = Path(path)
    if p.is_dir():
        inside = sorted(x.name for x in p.glob("*.y*ml"))[:5]
        raise UserError("CONFIG", f"{p} is a folder, not a config file",
                        "give the path of a YAML config" + (f", e.g. {p / inside[0]} (it holds {', '.join(inside)})" if inside
                                                            else " (see configs/)"))
    if not p.is_file():
        raise UserError("CONFIG", f"no such config file: {p}", "give the path of a YAML config (see configs/)")
    try:
        size = p.stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise UserError("CONFIG", f"{p} is {size} bytes; a config is at most {MAX_CONFIG_BYTES} bytes",
                            "give the YAML experiment config, not a data file")
        raw = p.read_bytes()
    except OSError as exc:
        raise UserError("CONFIG", f"cannot read {p}: {exc.strerror or exc}", "check the path and its permissions") from None
    if raw.startswith(b"\x89HDF"):
        raise UserError("CONFIG", f"{p} is an HDF5 file (a run's run.h5?), not a YAML config",
                        "give the config file; `varisk show RUN --config` prints the config of a run")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError("CONFIG", f"{p} is not UTF-8 text (byte {exc.start} is {raw[exc.start:exc.start + 1]!r})",
                        "give a YAML text file saved as UTF-8") from None
    try:
        data = _load_yaml_text(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise UserError("CONFIG", f"{p} is not valid YAML{where}: {getattr(exc, 'problem', exc)}",
                        "fix the YAML syntax (indentation, colons, brackets)") from None
    except RecursionError:
        raise UserError("CONFIG", f"{p} is nested too deeply to be a config", "give the YAML experiment config") from None
    if not isinstance(data, dict):
        raise UserError("CONFIG", f"{p} must hold a mapping of config keys at the top level",
                        "start from a file in configs/")
    return data


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply `key.path=value` overrides (values parsed as YAML) to a resolved config dict.

    Only existing keys may be overridden (the resolved config holds every default), list
    elements are addressed by index (``algorithm.phases.1.trials=30``); the one exception is a
    new key inside an open mapping (task params and the uBot tasks' ``sim`` / ``brace_params`` /
    ``damage`` overrides, policy settings, cost weights, or a setting directly under ``algorithm``
    such as ``algorithm.batch``), which the validation that follows
    then checks — so a setting another algorithm takes gets that algorithm's own message.
    """
    out = json.loads(json.dumps(data))
    for item in overrides:
        if "=" not in item:
            raise UserError(item, "an override must look like key.path=value", "e.g. seed=3 or algorithm.phases.0.trials=20")
        key, raw = item.split("=", 1)
        try:
            value = _load_yaml_text(raw) if raw != "" else ""
        except (yaml.YAMLError, RecursionError):
            value = raw
        except UserError as exc:
            raise UserError(key, f"the value {exc.message}", exc.fix) from None
        parts = key.strip().split(".")
        node: Any = out
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            where = ".".join(parts[: i + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise UserError(key, f"{where} is not an element of a list of length {len(node)}",
                                    "use an index that exists, e.g. algorithm.phases.0.trials")
                if last:
                    node[int(part)] = value
                else:
                    node = node[int(part)]
            elif isinstance(node, dict):
                open_map = ".".join(parts[:i]) in {"task.params", "policy.settings", "cost.weights", "policy.bounds",
                                                   "algorithm", "task.params.sim", "task.params.brace_params",
                                                   "task.params.damage"}
                if part not in node and not (last and open_map):
                    known = ", ".join(sorted(node)) or "none"
                    raise UserError(key, f"the config has no key {where!r}{did_you_mean(part, node)}",
                                    f"known keys here: {known}")
                if last:
                    node[part] = value
                else:
                    node = node[part]
            else:
                raise UserError(key, f"{'.'.join(parts[:i])} is a value, not a section", "override the value itself")
    return out


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Read, validate and resolve a config file, then apply overrides and validate again.

    With overrides, the file's own config is only resolved (names, defaults), not built: its
    task, policy and algorithm are constructed once, after the overrides, so a placeholder an
    override replaces (``task.params.function`` of configs/user_template.yaml) is never imported.
    """
    cfg = resolve(parse(read_yaml(path)), construct=not overrides)
    if overrides:
        cfg = resolve(parse(apply_overrides(cfg.to_dict(), overrides)))
    return cfg


def parse(data: Mapping[str, Any]) -> ExperimentConfig:
    """Structural validation only (see `resolve` for names and defaults)."""
    try:
        return ExperimentConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_problems_from(err)) from None


# ----------------------------------------------------------------------------------------------
# Resolution against the registries


def _unknown(field: str, kind: str, given: str, known: Sequence[str]) -> UserError:
    return UserError(field, f"unknown {kind} {given!r}", f"known {kind}s: {', '.join(known)}")


def _check_settings(field: str, given: Mapping[str, Any], doc: Mapping[str, tuple[Any, str]]) -> tuple[dict[str, Any], list[UserError]]:
    """Validate free-form settings against ``key -> (default, description)``; fill in defaults."""
    problems: list[UserError] = []
    out: dict[str, Any] = {}
    for key, value in given.items():
        if key not in doc:
            known = ", ".join(sorted(doc)) or "none"
            problems.append(UserError(f"{field}.{key}", f"unknown key {key!r}{did_you_mean(key, doc)}", f"known keys: {known}"))
            continue
        default = doc[key][0]
        checked, why = _check_like(value, default)
        if why:
            problems.append(UserError(f"{field}.{key}", why, f"give a value like the default {default!r}", value))
        else:
            out[key] = checked
    for key, (default, _desc) in doc.items():
        out.setdefault(key, json.loads(json.dumps(default)))
    return out, problems


def _check_like(value: Any, default: Any) -> tuple[Any, str]:
    """Check `value` against the type of `default`; returns (coerced value, error sentence or '')."""
    if default is None:
        return value, ""
    if isinstance(default, bool):
        return (value, "") if isinstance(value, bool) else (value, "must be true or false")
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            return value, "must be a whole number"
        return value, ""
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return value, "must be a number"
        if not math.isfinite(float(value)):
            return value, "must be a finite number, not NaN or inf"
        return float(value), ""
    if isinstance(default, str):
        return (value, "") if isinstance(value, str) else (value, "must be a string")
    if isinstance(default, (list, tuple)):
        if not isinstance(value, (list, tuple)):
            return value, "must be a list"
        for v in value:
            if isinstance(v, float) and not math.isfinite(v):
                return value, "must hold finite numbers"
        return list(value), ""
    if isinstance(default, dict):
        return (value, "") if isinstance(value, dict) else (value, "must be a mapping")
    return value, ""


def _task_params(cfg: ExperimentConfig, task_cls: Any, problems: list[UserError]) -> dict[str, Any]:
    fields = task_cls.param_fields()
    hints = typing.get_type_hints(task_cls.Params)
    params: dict[str, Any] = {}
    before = len(problems)
    for key, value in cfg.task.params.items():
        if key not in fields:
            known = ", ".join(sorted(fields)) or "none"
            problems.append(UserError(f"task.params.{key}", f"unknown parameter {key!r} of task {cfg.task.name!r}{did_you_mean(key, fields)}",
                                      f"known parameters: {known}"))
            continue
        try:
            checked = TypeAdapter(hints.get(key, Any)).validate_python(value, strict=isinstance(value, str) and hints.get(key) in (float, int))
        except ValidationError as err:
            if isinstance(value, str) and typing.get_origin(hints.get(key)) is tuple:  # argv: "python sim.py"
                problems.append(UserError(f"task.params.{key}", "must be a list, not one string",
                                          "write it as a YAML list, e.g. [python, sim.py]", value))
            else:
                problems.append(UserError(f"task.params.{key}", err.errors()[0]["msg"], "correct the value", value))
            continue
        if isinstance(checked, float) and not math.isfinite(checked):
            problems.append(UserError(f"task.params.{key}", "must be a finite number, not NaN or inf", "correct the value", value))
            continue
        params[key] = checked
    hook = getattr(task_cls, "resolve_params", None)
    # a task whose params may reference another stored run (varisk_cli.references) or name a program
    # (command); it sees checked values only, so a value refused above is not reported twice
    if hook is not None and len(problems) == before:
        try:
            params = hook(params)
        except UserError as err:
            problems.append(err)
            return params
    try:
        obj = task_cls.Params(**params)
    except (TypeError, ValueError) as err:
        problems.append(UserError("task.params", str(err), "correct the task parameters"))
        return params
    return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}


def _plain(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def resolve(cfg: ExperimentConfig, *, construct: bool = True) -> ExperimentConfig:
    """Check every name against the registries and fill in all defaults (see module docstring).

    ``construct``: also build the policy, task and algorithm once (`_construct`), so that their own
    checks are reported; `load_config` skips it for a file whose overrides come next.
    """
    from varisk_cli.algorithms.registry import algorithm_names, get_algorithm_class, has_algorithm
    from varisk_cli.policies.registry import get_policy_class, has_policy, policy_kinds
    from varisk_cli.tasks.registry import get_task_class, has_task, task_names

    problems: list[UserError] = []
    data = cfg.to_dict()

    # task
    if not has_task(cfg.task.name):
        raise ConfigError([_unknown("task.name", "task", cfg.task.name, task_names())])
    task_cls = get_task_class(cfg.task.name)
    data["task"]["params"] = _task_params(cfg, task_cls, problems)
    if problems:
        raise ConfigError(problems)
    params_obj = task_cls.Params(**{k: tuple(v) if isinstance(v, list) else v for k, v in data["task"]["params"].items()})

    # policy
    kind = cfg.policy.kind or task_cls.policy_kinds[0]
    if not has_policy(kind):
        problems.append(_unknown("policy.kind", "policy kind", kind, policy_kinds()))
    elif kind not in task_cls.policy_kinds:
        problems.append(UserError("policy.kind", f"task {cfg.task.name!r} cannot execute {kind!r} policies",
                                  f"use one of: {', '.join(task_cls.policy_kinds)}"))
    else:
        pol_cls = get_policy_class(kind)
        bounds = cfg.policy.bounds
        if bounds is None:
            bounds = {k: (float(v[0]), float(v[1])) for k, v in task_cls.bounds_for(params_obj, kind).items()}
            if not bounds:
                problems.append(UserError("policy.bounds", f"task {cfg.task.name!r} has no default parameters",
                                          "give bounds, e.g. {x: [0.0, 1.0]}"))
        if bounds and pol_cls.required_names and tuple(bounds) != pol_cls.required_names:
            problems.append(UserError("policy.bounds", f"a {kind!r} policy needs exactly the parameters {list(pol_cls.required_names)} in that order",
                                      "rename the bounds", list(bounds)))
        elif bounds and task_cls.default_bounds and tuple(bounds) != tuple(task_cls.default_bounds):
            problems.append(UserError("policy.bounds", f"task {cfg.task.name!r} takes exactly the parameters "
                                      f"{list(task_cls.default_bounds)} (in that order)",
                                      "give bounds for those names only (task `python` takes any names)", list(bounds)))
        settings, probs = _check_settings("policy.settings", cfg.policy.settings, pol_cls.settings_doc)
        problems += probs
        data["policy"] = {"kind": kind, "bounds": {k: list(v) for k, v in (bounds or {}).items()}, "settings": settings}

    # cost weights
    terms = task_cls.term_names(params_obj)
    weights = cfg.cost.weights
    if weights is None:
        weights = task_cls.weights_for(params_obj)
    for k in weights:
        if k not in terms:
            problems.append(UserError(f"cost.weights.{k}", f"task {cfg.task.name!r} has no cost term {k!r}",
                                      f"known terms: {', '.join(terms)}"))
    data["cost"] = {"weights": {t: float(weights.get(t, 0.0)) for t in terms}}

    # algorithm
    if not has_algorithm(cfg.algorithm.name):
        problems.append(_unknown("algorithm.name", "algorithm", cfg.algorithm.name, algorithm_names()))
    else:
        alg_cls = get_algorithm_class(cfg.algorithm.name)
        extra = {k: v for k, v in data["algorithm"].items() if k not in ("name", "phases", "start")}
        if "batch" in extra and "batch" not in alg_cls.settings_doc:
            problems.append(UserError("algorithm.batch", f"algorithm {cfg.algorithm.name!r} takes no batch size: "
                                      f"{alg_cls.no_batch}", "remove algorithm.batch (bo, vbo and rssgd take one)",
                                      extra.pop("batch")))
        settings, probs = _check_settings("algorithm", extra, alg_cls.settings_doc)
        problems += probs
        start = data["algorithm"].get("start")
        if start is not None:  # a policy of another run's selection (references.resolve_start)
            start = _start(start, cfg, data, alg_cls, settings, problems)
        phases = []
        for i, ph in enumerate(cfg.algorithm.phases):
            pdata = ph.model_dump()
            crit = pdata.pop("criterion")
            trials = pdata.pop("trials")
            if crit not in alg_cls.phase_doc:
                problems.append(UserError(f"algorithm.phases.{i}.criterion",
                                          f"algorithm {cfg.algorithm.name!r} has no criterion {crit!r}",
                                          f"known criteria: {', '.join(alg_cls.phase_doc)}"))
                continue
            psettings, probs = _check_settings(f"algorithm.phases.{i}", pdata, alg_cls.phase_doc[crit])
            problems += probs
            phases.append({"criterion": crit, "trials": trials, **psettings})
        data["algorithm"] = {"name": cfg.algorithm.name, **settings, **({"start": start} if start else {}),
                             "phases": phases}

    if cfg.evaluation.kappas:
        from varisk_cli.criteria import CRITERIA

        if cfg.evaluation.criterion not in CRITERIA:
            problems.append(_unknown("evaluation.criterion", "criterion", cfg.evaluation.criterion, sorted(CRITERIA)))
    if problems:
        raise ConfigError(problems)
    try:
        resolved = ExperimentConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_problems_from(err)) from None
    if construct:
        _construct(resolved)
    return resolved


def _start(value: Any, cfg: ExperimentConfig, data: dict[str, Any], alg_cls: Any, settings: dict[str, Any],
           problems: list[UserError]) -> dict[str, Any] | None:
    """Resolve ``algorithm.start`` into the algorithm's ``theta0`` (UserErrors go to ``problems``)."""
    from varisk_cli.references import resolve_start

    if "theta0" not in alg_cls.settings_doc:
        problems.append(UserError("algorithm.start", f"algorithm {cfg.algorithm.name!r} takes no initial policy",
                                  "start from a stored selection with rssgd or cmaes"))
        return None
    if not data["policy"].get("bounds"):
        return None  # the policy section is wrong; that problem is reported already
    try:
        out = resolve_start(value, task=cfg.task.name, policy=data["policy"], theta0=settings.get("theta0"),
                            dim=len(data["policy"]["bounds"]))
    except UserError as err:
        problems.append(err)
        return None
    settings["theta0"] = list(out["theta"])
    return out


def _construct(cfg: ExperimentConfig) -> None:
    """Build the policy, task and algorithm once, so their own checks (a grid with zero repeats, a
    user function that does not import, settings out of range) are reported at validation time."""
    from varisk_cli.factory import build_task, make_algorithm, make_policy, task_spec

    try:
        policy = make_policy(cfg.to_dict()["policy"])
        build_task(task_spec(cfg))
        make_algorithm(cfg, policy)
    except ConfigError:
        raise
    except UserError as err:
        raise ConfigError([err]) from None


def budget_warnings(cfg: ExperimentConfig) -> list[str]:
    """Budgets a config may have but should not have by accident (printed by `varisk validate`)."""
    out = []
    total = sum(p.trials for p in cfg.algorithm.phases)
    if total > LARGE_TRIALS:
        out.append(f"algorithm.phases: {total} trials in all; above {LARGE_TRIALS} every shard rewrites a large index "
                   "and the report and reselect read every row — check the budget is meant")
    if total > LARGE_MODEL_TRIALS and cfg.algorithm.name in ("bo", "vbo", "mvbo"):
        out.append(f"algorithm.phases: {total} trials for {cfg.algorithm.name!r}, which refits a GP/VHGP (O(N³)) at "
                   f"every decision; above {LARGE_MODEL_TRIALS} fits take minutes each and no end-of-run model is stored")
    rollouts = len(cfg.evaluation.kappas) * cfg.evaluation.repeats
    if rollouts > LARGE_EVALUATION:
        out.append(f"evaluation: {len(cfg.evaluation.kappas)} κ × {cfg.evaluation.repeats} repeats = {rollouts} new "
                   f"rollouts at the end of the run (more than {LARGE_EVALUATION})")
    return out


def field_docs(model: type[BaseModel] = ExperimentConfig, prefix: str = "") -> list[tuple[str, str, str]]:
    """(dotted field, default, description) for the config reference in the README and `validate --docs`."""
    rows: list[tuple[str, str, str]] = []
    for name, f in model.model_fields.items():
        ann = f.annotation
        sub = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
        if sub is not None:
            rows.append((f"{prefix}{name}", "", (sub.__doc__ or "").strip().splitlines()[0]))
            rows += field_docs(sub, f"{prefix}{name}.")
        else:
            default = "required" if f.is_required() else repr(f.get_default(call_default_factory=True))
            rows.append((f"{prefix}{name}", default, f.description or ""))
    return rows


def slug_ok(name: str) -> bool:
    return re.match(NAME_RE, name) is not None
