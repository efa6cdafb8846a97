"""A user's own system: a Python function named by import path ``package.module:function``.

The function is called as ``fn(theta, rng)`` with ``theta`` a ``dict name -> float`` (the policy
parameters in physical units) and ``rng`` an ``np.random.Generator`` (use it for all randomness,
so every rollout is replayable from its stored seed). It returns either a number (the single
term named by ``terms[0]``) or a mapping ``term name -> number`` with exactly the names in
``terms``. A function that raises, or returns NaN/inf or wrong names, yields a *failed* trial
with the error text stored; the run goes on.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import math
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.tasks.base import Array, Rollout, Task, TaskParams
from varisk_cli.tasks.registry import register_task


@dataclass(frozen=True)
class PythonParams(TaskParams):
    function: str = field(default="", metadata={"doc": "Import path `package.module:function` of fn(theta: dict, rng) -> float | dict."})
    terms: tuple[str, ...] = field(default=("cost",), metadata={"doc": "Names of the cost terms the function returns."})
    kwargs: dict[str, Any] = field(default_factory=dict, metadata={"doc": "Extra keyword arguments passed to the function."})

    def __post_init__(self) -> None:
        if not self.function or ":" not in self.function:
            raise ValueError("task.params.function must be an import path like 'mypackage.module:function'")
        if not self.terms:
            raise ValueError("task.params.terms must name at least one cost term")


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
class PythonTask(Task):
    """Optimise a user function; its cost terms are the ones named in ``params.terms``."""

    name = "python"
    summary = "your own Python function fn(theta: dict, rng) -> float | {term: float}"
    policy_kinds: ClassVar[tuple[str, ...]] = ("scalar",)
    Params = PythonParams

    def __init__(self, params: Any, policy: Any) -> None:
        super().__init__(params, policy)
        self._fn = load_callable(params.function)

    @classmethod
    def term_names(cls, params: Any) -> tuple[str, ...]:
        return tuple(params.terms)

    @classmethod
    def weights_for(cls, params: Any) -> dict[str, float]:
        return dict.fromkeys(params.terms, 1.0)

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
        try:
            out = self._fn(self.policy.as_dict(theta), rng, **self.params.kwargs)
        except Exception as exc:  # the user's code may raise anything; the run goes on
            tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
            return Rollout(terms=nan_terms, failed=True, error=f"function raised: {tb}")
        if not isinstance(out, Mapping):
            try:
                out = {self.params.terms[0]: float(out)}
            except (TypeError, ValueError):
                return Rollout(terms=nan_terms, failed=True, error=f"function returned {type(out).__name__}, expected a number or a dict")
        if set(out) != set(self.params.terms):
            return Rollout(terms=nan_terms, failed=True,
                           error=f"function returned terms {sorted(out)}, expected {list(self.params.terms)}")
        try:
            terms = {k: float(out[k]) for k in self.params.terms}
        except (TypeError, ValueError) as exc:
            return Rollout(terms=nan_terms, failed=True, error=f"function returned a non-number: {exc}")
        bad = [k for k, v in terms.items() if not math.isfinite(v)]
        if bad:
            return Rollout(terms=terms, failed=True, error=f"function returned NaN or inf for {bad}")
        return Rollout(terms=terms)
