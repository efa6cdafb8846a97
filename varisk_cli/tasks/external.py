"""Trials that varisk does not execute: a robot, a lab rig, a person with a stopwatch.

The outside world reports the named cost terms of each trial with `varisk tell` after
`varisk ask` handed out its θ and seed (`varisk_cli.asktell`); varisk never calls `rollout`.
``failure_term`` names the term whose nonzero value marks a failed episode (the thesis' uBot
trials: "the presence or absence of hardware failures was manually identified after each trial",
6.3); ``series`` names the time series a `tell --series FILE` may attach.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from varisk_cli.policies.registry import policy_kinds
from varisk_cli.tasks.base import Array, NamedTerms, Rollout, Task, TaskParams
from varisk_cli.tasks.registry import register_task

NAME = "external"


@dataclass(frozen=True)
class ExternalParams(TaskParams):
    terms: tuple[str, ...] = field(default=("cost",), metadata={"doc": "Names of the cost terms `varisk tell` reports per trial."})
    failure_term: str = field(default="", metadata={"doc": "A term whose nonzero value marks a failed episode ('' : none; `tell --failed` marks one too)."})
    series: tuple[str, ...] = field(default=(), metadata={"doc": "Names of the time series `tell --series FILE` may attach ((): any columns)."})

    def __post_init__(self) -> None:
        if not self.terms:
            raise ValueError("task.params.terms must name at least one cost term")
        if len(set(self.terms)) != len(self.terms):
            raise ValueError("task.params.terms must not name a term twice")
        if self.failure_term and self.failure_term not in self.terms:
            raise ValueError(f"task.params.failure_term {self.failure_term!r} is not one of task.params.terms {list(self.terms)}")
        if len(set(self.series)) != len(self.series):
            raise ValueError("task.params.series must not name a series twice")


@register_task
class ExternalTask(NamedTerms, Task):
    """Trials run outside varisk and reported by `varisk tell` (see the module docstring)."""

    name = NAME
    summary = "trials run outside varisk (a robot, a lab): `varisk ask` hands out θ, `varisk tell` records the terms"
    #: whatever the robot executes: scalar first (the default), then every registered kind
    policy_kinds: ClassVar[tuple[str, ...]] = ("scalar", *(k for k in policy_kinds() if k != "scalar"))
    Params = ExternalParams

    def rollout(self, theta: Array, rng: np.random.Generator) -> Rollout:
        raise RuntimeError("an external task's trials are run outside varisk: use `varisk ask` and `varisk tell`")
