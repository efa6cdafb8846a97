"""A user's own system: a Python function named by import path ``package.module:function``.

The function is called as ``fn(theta, rng)`` with ``theta`` a ``dict name -> float`` (the policy
parameters in physical units) and ``rng`` an ``np.random.Generator`` (use it for all randomness,
so every rollout is replayable from its stored seed). It returns either a number (the single
term named by ``terms[0]``) or a mapping ``term name -> number`` with exactly the names in
``terms``. A function that raises (anything, ``SystemExit`` and ``KeyboardInterrupt`` included),
returns something that is not a real finite number (a string, a bool, NaN, inf) or wrong names,
or runs longer than ``timeout`` seconds yields a *failed* trial with the reason stored; the run
goes on. Only varisk's own stop request (a second Ctrl-C, `RunInterrupted`) passes through.

The timeout interrupts the function with SIGALRM where the rollout runs in a process's main
thread (serial and process-pool executors); elsewhere (Dask worker threads) the function is left
running in a daemon thread and the trial is failed when the time is up.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import math
import numbers
import signal
import threading
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import RunInterrupted, UserError
from varisk_cli.tasks.base import Array, NamedTerms, Rollout, Task, TaskParams
from varisk_cli.tasks.registry import register_task


@dataclass(frozen=True)
class PythonParams(TaskParams):
    function: str = field(default="", metadata={"doc": "Import path `package.module:function` of fn(theta: dict, rng) -> float | dict."})
    terms: tuple[str, ...] = field(default=("cost",), metadata={"doc": "Names of the cost terms the function returns."})
    kwargs: dict[str, Any] = field(default_factory=dict, metadata={"doc": "Extra keyword arguments passed to the function."})
    timeout: float = field(default=0.0, metadata={"doc": "Seconds one call may take before its trial is failed (0: no limit)."})

    def __post_init__(self) -> None:
        if not self.function or ":" not in self.function:
            raise ValueError("task.params.function must be an import path like 'mypackage.module:function'")
        if not self.terms:
            raise ValueError("task.params.terms must name at least one cost term")
        if len(set(self.terms)) != len(self.terms):
            raise ValueError("task.params.terms must not name a term twice")
        if not (math.isfinite(self.timeout) and self.timeout >= 0):
            raise ValueError("task.params.timeout must be a number of seconds >= 0 (0: no limit)")


class _TimedOut(Exception):
    pass


def _alarm(signum: int, frame: object) -> None:
    raise _TimedOut


def _interrupt(signum: int, frame: object) -> None:
    raise RunInterrupted


def call_with_timeout(fn: Callable[[], Any], seconds: float) -> Any:
    """``fn()``, raising `_TimedOut` after ``seconds`` (0: no limit); see the module docstring.

    A real Ctrl-C while ``fn`` runs must still stop varisk even though user code's own
    KeyboardInterrupt is a failed trial: where nobody else handles SIGINT, it raises
    `RunInterrupted` for the duration of the call.
    """
    main = threading.current_thread() is threading.main_thread()
    if main and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous_int = signal.signal(signal.SIGINT, _interrupt)
        try:
            return _call(fn, seconds, main)
        finally:
            signal.signal(signal.SIGINT, previous_int)
    return _call(fn, seconds, main)


def _call(fn: Callable[[], Any], seconds: float, main: bool) -> Any:
    if seconds <= 0:
        return fn()
    if main:
        previous = signal.signal(signal.SIGALRM, _alarm)
        signal.setitimer(signal.ITIMER_REAL, seconds)
        try:
            return fn()
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["out"] = fn()
        except BaseException as exc:  # handed back to the caller's thread
            box["exc"] = exc

    worker = threading.Thread(target=target, daemon=True)
    worker.start()
    worker.join(seconds)
    if worker.is_alive():
        raise _TimedOut
    if "exc" in box:
        raise box["exc"]
    return box["out"]


def _real(value: Any) -> float | None:
    """A real number as float; None for anything else (bool and str included)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return None
    return float(value)


def load_callable(path: str) -> Callable[..., Any]:
    mod_name, _, attr = path.partition(":")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise UserError("task.params.function", f"cannot import module {mod_name!r}: {exc}",
                        "check the module is installed or on PYTHONPATH", path) from None
    fn = getattr(mod, attr, None)
    if not callable(fn):
        raise UserError("task.params.function", f"module {mod_name!r} has no callable {attr!r}",
                        "name a function defined in that module", path)
    return fn


@register_task
class PythonTask(NamedTerms, Task):
    """Optimise a user function; its cost terms are the ones named in ``params.terms``."""

    name = "python"
    summary = "your own Python function fn(theta: dict, rng) -> float | {term: float}"
    policy_kinds: ClassVar[tuple[str, ...]] = ("scalar",)
    Params = PythonParams

    def __init__(self, params: Any, policy: Any) -> None:
        super().__init__(params, policy)
        self._fn = load_callable(params.function)

    def provenance(self) -> dict[str, str]:
        """Where the user's function came from: its module file and the sha256 of that file's
        source, so an edit to the function between two runs shows in `varisk diff`."""
        glob = getattr(self._fn, "__globals__", None)
        path = glob.get("__file__") if isinstance(glob, dict) else getattr(inspect.getmodule(self._fn), "__file__", None)
        if not path:
            return {"user_module": self.params.function, "user_module_path": "unknown", "user_module_sha256": "unknown"}
        try:
            digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        except OSError:
            digest = "unreadable"
        return {"user_module": self.params.function, "user_module_path": str(path), "user_module_sha256": digest}

    def rollout(self, theta: Array, rng: np.random.Generator) -> Rollout:
        nan_terms = dict.fromkeys(self.params.terms, math.nan)
        args = self.policy.as_dict(theta)
        try:
            out = call_with_timeout(lambda: self._fn(args, rng, **self.params.kwargs), self.params.timeout)
        except RunInterrupted:
            raise
        except _TimedOut:
            return Rollout(terms=nan_terms, failed=True,
                           error=f"function did not return within {self.params.timeout:g} s (task.params.timeout)")
        except BaseException as exc:  # the user's code may raise anything, exit included; the run goes on
            tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
            return Rollout(terms=nan_terms, failed=True, error=f"function raised: {tb}")
        if not isinstance(out, Mapping):
            value = _real(out)
            if value is None:
                return Rollout(terms=nan_terms, failed=True,
                               error=f"function returned {type(out).__name__} {out!r:.60}, expected a number or a dict")
            out = {self.params.terms[0]: value}
        if set(out) != set(self.params.terms):
            return Rollout(terms=nan_terms, failed=True,
                           error=f"function returned terms {sorted(map(str, out))}, expected {list(self.params.terms)}")
        terms: dict[str, float] = {}
        for k in self.params.terms:
            value = _real(out[k])
            if value is None:
                return Rollout(terms=nan_terms, failed=True,
                               error=f"function returned {type(out[k]).__name__} {out[k]!r:.60} for {k!r}, expected a number")
            terms[k] = value
        bad = [k for k, v in terms.items() if not math.isfinite(v)]
        if bad:
            return Rollout(terms=terms, failed=True, error=f"function returned NaN or inf for {bad}")
        return Rollout(terms=terms)
