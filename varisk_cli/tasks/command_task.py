"""A simulator in another process: one run of a command per episode, spoken to in JSON lines.

``task: {name: command, params: {argv: [python, my_sim.py], terms: [energy, angle], timeout: 120}}``

Per episode varisk starts ``argv`` (no shell), writes one JSON line on its stdin and closes it::

    {"trial": 7, "theta": {"t1": 0.31, "t2": 0.9}, "seed": 1234567890123, "horizon": 3.5}

``trial`` is the trial index (null for an end-of-run or `varisk evaluate` rollout, which has no
trial row), ``theta`` the policy parameters by name in physical units, ``seed`` the episode's
stored seed (an unsigned 64-bit integer), ``horizon`` the ``horizon`` parameter as given (null
when unset; varisk never reads it: it is there so one config sets the episode length of the
simulator). The command prints one JSON object as the last line of its stdout (anything before it
is ignored, e.g. a simulator's log)::

    {"energy": 12.3, "angle": 0.8, "failed": false, "info": {"tau_max": 4.1}}

with exactly the names in ``terms`` as finite numbers; ``failed`` (optional, true/false) marks an
episode that ran and failed (the robot fell: its cost counts), ``info`` (optional, an object) is
stored as the rollout's diagnostics.

Anything else is an *error row* — no cost (every term NaN, ``failed``), the reason in ``error``,
the last `STDERR_TAIL` characters of stderr in ``info["stderr"]`` — and the run goes on: a
non-zero exit status or death by a signal, no answer within ``timeout`` seconds (the command's
whole process group is then killed), or a last line that is not such an object (not JSON, not an
object, a term missing, an unknown key, a term that is not a finite number).

Working directory: ``cwd``, default the directory `varisk run` was started in, resolved to an
absolute path when the config is validated and stored so (a relative ``cwd`` is relative to that
directory). So ``argv`` resolves as it would typed in that shell: a bare ``argv[0]`` is looked up
on PATH, one with a ``/`` and the other arguments are relative to ``cwd``; `varisk evaluate` on
the run later starts the same command in the same folder, from wherever it is called.

Environment: varisk's own, plus ``VARISK_TRIAL`` (the trial index, empty for evaluation
rollouts) and ``VARISK_SEED``, for simulators that are easier to drive from variables.

Seed: varisk's own tasks draw an episode's noise from ``numpy.random.default_rng(seed)`` (which is
`seeding.rng_from_seed`), so a numpy simulator that does the same gives exactly the episode an
in-process task would, and any deterministic simulator replays a stored trial from its seed.

Processes: `varisk_cli.processes` (own session; SIGTERM when varisk dies, even by kill -9, on
Linux; the group killed at the end of each episode).
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.processes import run
from varisk_cli.tasks.base import Array, NamedTerms, Rollout, Task, TaskParams
from varisk_cli.tasks.registry import register_task

#: Characters of stderr kept in an error row's ``info["stderr"]``.
STDERR_TAIL = 2000
#: Characters of the last stdout line kept when it was not a valid answer.
STDOUT_TAIL = 500
#: Largest argument file whose sha256 goes into the provenance.
HASH_MAX_BYTES = 256 << 20
#: Keys of the answer that are not cost terms.
RESERVED = ("failed", "info")


@dataclass(frozen=True)
class CommandParams(TaskParams):
    argv: tuple[str, ...] = field(default=(), metadata={
        "doc": "The command and its arguments, e.g. [python, my_sim.py] (no shell; argv[0] on PATH or a path)."})
    terms: tuple[str, ...] = field(default=("cost",), metadata={
        "doc": "Names of the cost terms the command prints (its JSON answer has exactly these keys)."})
    timeout: float = field(default=600.0, metadata={
        "doc": "Seconds one episode may take; then its process group is killed and the trial is an error row."})
    cwd: str = field(default="", metadata={
        "doc": "Working directory of the command (default: where `varisk run` was started; stored absolute)."})
    horizon: float | None = field(default=None, metadata={
        "doc": "Episode length handed to the command as `horizon` (its units; null if unset)."})


def _problem(params: Mapping[str, Any]) -> UserError | None:
    """The first thing wrong with these params (all given or defaulted), naming its field."""
    argv = params.get("argv", ())
    if not argv:
        return UserError("task.params.argv", "the command to run is missing",
                         "give it as a list, e.g. argv: [python, my_sim.py]")
    if not all(isinstance(a, str) and a for a in argv):
        return UserError("task.params.argv", "every element must be a non-empty string",
                         "quote numbers, e.g. argv: [python, sim.py, '3']", list(argv))
    terms = params.get("terms", ("cost",))
    if not terms:
        return UserError("task.params.terms", "must name at least one cost term", "e.g. terms: [energy, angle]")
    if not all(isinstance(t, str) and t for t in terms):
        return UserError("task.params.terms", "every term must be a non-empty name", "e.g. terms: [energy, angle]",
                         list(terms))
    if len(set(terms)) != len(terms):
        return UserError("task.params.terms", "a term is named twice", "name each term once", list(terms))
    clash = [t for t in terms if t in RESERVED]
    if clash:
        return UserError("task.params.terms", f"{clash[0]!r} is a key of the command's answer, not a term name",
                         "rename that term", list(terms))
    timeout = params.get("timeout", 600.0)
    if isinstance(timeout, bool) or not isinstance(timeout, numbers.Real) or not (math.isfinite(float(timeout)) and float(timeout) > 0):
        return UserError("task.params.timeout", "must be a number of seconds > 0", "e.g. timeout: 120", timeout)
    cwd = Path(params.get("cwd") or os.getcwd())
    if not cwd.is_dir():
        return UserError("task.params.cwd", f"{cwd} is not a folder", "give the folder the command runs in", str(cwd))
    if executable(argv[0], str(cwd)) is None:
        where = f"relative to {cwd}" if "/" in argv[0] else "on PATH"
        return UserError("task.params.argv", f"the program {argv[0]!r} is not an executable file {where}",
                         "install it, fix the name, or give its path (e.g. ./my_sim or /usr/bin/python3)", argv[0])
    return None


def executable(name: str, cwd: str) -> str | None:
    """Where ``argv[0]`` runs from: a path (with ``/``) relative to ``cwd``, else the PATH entry."""
    if "/" in name:
        path = Path(cwd, name)
        return str(path) if path.is_file() and os.access(path, os.X_OK) else None
    return shutil.which(name)


def _real(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    try:
        return float(value)
    except OverflowError:  # an integer beyond float range (JSON has no limit)
        return math.inf


def _tail(data: bytes, n: int) -> str:
    return data.decode("utf-8", errors="replace")[-n:]


def parse_answer(stdout: bytes, terms: Sequence[str]) -> tuple[dict[str, float], bool, dict[str, Any]] | str:
    """(terms, failed, info) from the last non-empty line of ``stdout``, or why it is no answer."""
    lines = [ln for ln in stdout.decode("utf-8", errors="replace").splitlines() if ln.strip()]
    if not lines:
        return "the command printed nothing on stdout (expected a JSON object of its terms as the last line)"
    try:
        out = json.loads(lines[-1])
    except (ValueError, RecursionError):  # RecursionError: nested deeper than Python's stack
        return "the last line of stdout is not JSON"
    if not isinstance(out, dict):
        return f"the last line of stdout is JSON {type(out).__name__}, not an object of terms"
    unknown = sorted(k for k in out if k not in terms and k not in RESERVED)
    missing = [t for t in terms if t not in out]
    if unknown or missing:
        parts = ([f"unknown keys {unknown}"] if unknown else []) + ([f"missing terms {missing}"] if missing else [])
        return f"the answer has {' and '.join(parts)} (expected the terms {list(terms)}, optionally failed and info)"
    values: dict[str, float] = {}
    for t in terms:
        v = _real(out[t])
        if v is None or not math.isfinite(v):
            return f"term {t!r} is {json.dumps(out[t])[:60]}, not a finite number"
        values[t] = v
    failed = out.get("failed", False)
    if not isinstance(failed, bool):
        return f"'failed' is {json.dumps(failed)[:60]}, not true or false"
    info = out.get("info", {})
    if not isinstance(info, dict):
        return f"'info' is {json.dumps(info)[:60]}, not an object"
    return values, failed, info


@register_task
class CommandTask(NamedTerms, Task):
    """Each episode is one run of a command (another process: a simulator, a lab script)."""

    name = "command"
    summary = "a simulator in another process: argv gets {trial, theta, seed, horizon} on stdin, prints its terms as JSON"
    policy_kinds: ClassVar[tuple[str, ...]] = ("scalar", "bang_bang", "spline", "exponential", "lift_spline")
    Params = CommandParams

    @classmethod
    def resolve_params(cls, params: dict[str, Any]) -> dict[str, Any]:
        """Validation hook (`varisk_cli.config`): check every field, store ``cwd`` absolute."""
        out = dict(params)
        out["cwd"] = str(Path(os.getcwd(), Path(str(out.get("cwd") or ".")).expanduser()).resolve())
        defaults = {f.name: f.default for f in fields(CommandParams)}
        why = _problem({**defaults, **out})
        if why is not None:
            raise why
        return out

    def __init__(self, params: Any, policy: Any) -> None:
        super().__init__(params, policy)
        why = _problem(_as_dict(params))
        if why is not None:
            raise why
        self.cwd = str(Path(params.cwd or os.getcwd()).resolve())

    def provenance(self) -> dict[str, str]:
        """The command line, its folder, the program run and the sha256 of every argument that
        names a file there (the script), so an edited simulator shows in `varisk diff`."""
        hashes = {}
        for arg in self.params.argv:
            path = Path(self.cwd, arg)
            if not path.is_file():
                continue
            try:
                if path.stat().st_size > HASH_MAX_BYTES:  # a data file or a huge binary: not read at every start
                    hashes[arg] = f"not hashed: over {HASH_MAX_BYTES >> 20} MiB"
                    continue
                hashes[arg] = hashlib.sha256(path.read_bytes()).hexdigest()
            except OSError:
                hashes[arg] = "unreadable"
        return {"command_argv": json.dumps(list(self.params.argv)), "command_cwd": self.cwd,
                "command_program": executable(self.params.argv[0], self.cwd) or "not found",
                "command_files_sha256": json.dumps(hashes, sort_keys=True)}

    def rollout(self, theta: Array, rng: np.random.Generator) -> Rollout:
        """One episode from a generator (a direct call, not through an executor): the seed sent is
        drawn from ``rng``, so the same generator state gives the same seed."""
        return self.episode(theta, int(rng.integers(0, 2**63)), None)

    def rollout_seeds(self, thetas: Array, seeds: Sequence[int], trials: Sequence[int | None]) -> list[Rollout]:
        """One command per episode, one after the other (workers run chunks side by side)."""
        return [self.episode(th, s, t) for th, s, t in
                zip(np.asarray(thetas, dtype=float), seeds, trials, strict=True)]

    def episode(self, theta: Array, seed: int, trial: int | None) -> Rollout:
        """Run the command once for θ (shape (D,)) with this seed; see the module docstring."""
        p = self.params
        request = {"trial": trial, "theta": self.policy.as_dict(theta), "seed": int(seed), "horizon": p.horizon}
        env = {**os.environ, "VARISK_TRIAL": "" if trial is None else str(trial), "VARISK_SEED": str(int(seed))}
        try:
            done = run(p.argv, stdin=(json.dumps(request) + "\n").encode(), cwd=self.cwd, env=env, timeout=p.timeout)
        except OSError as exc:
            return self._error(f"the command could not be started: {exc}", {})
        info: dict[str, Any] = {"stderr": _tail(done.stderr, STDERR_TAIL), "returncode": done.returncode}
        if done.timed_out:
            return self._error(f"the command did not finish within {p.timeout:g} s (task.params.timeout); "
                               "its process group was killed", info)
        if done.returncode != 0:
            how = (f"was killed by signal {-done.returncode}" if done.returncode < 0
                   else f"exited with status {done.returncode}")
            return self._error(f"the command {how}{_last_line(done.stderr)}", info)
        answer = parse_answer(done.stdout, p.terms)
        if isinstance(answer, str):
            lines = done.stdout.decode("utf-8", errors="replace").strip().splitlines()
            info["stdout"] = lines[-1][-STDOUT_TAIL:] if lines else ""
            return self._error(answer, info)
        terms, failed, reported = answer
        return Rollout(terms=terms, failed=failed, info=reported)

    def _error(self, why: str, info: dict[str, Any]) -> Rollout:
        return Rollout(terms=dict.fromkeys(self.params.terms, math.nan), failed=True, error=why, info=info)


def _last_line(stderr: bytes) -> str:
    lines = stderr.decode("utf-8", errors="replace").strip().splitlines()
    return f"; stderr: {lines[-1][-200:]}" if lines else ""


def _as_dict(params: Any) -> dict[str, Any]:
    return {f.name: getattr(params, f.name) for f in fields(params)}
