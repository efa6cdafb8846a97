"""The task contract.

A task is a stochastic system plus a horizon plus *named* cost terms. ``rollout(theta, rng)``
executes one episode of the policy θ and returns a `Rollout`: the integral of every cost term,
the full time series needed to recompute any cost offline, and flags. The total cost is never
computed by the task: it is ``Σ_k w_k · terms[k]`` with weights from the config
(`total_cost`), so reweighting (eq. 5.17) is recomputable from stored data.

Randomness enters only through the ``rng`` argument, so an episode is replayable from its stored
seed. ``rollout_batch`` may step many episodes together (the MuJoCo tasks do); it must return
exactly what ``rollout`` returns for each (theta, rng) pair. Executors call ``rollout_seeds``
with the stored seeds themselves; it builds the generators (`seeding.rng_from_seed`), except in a
task whose episodes run in another process (`command`), which hands the seed on instead.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from varisk_cli.policies.base import Policy
from varisk_cli.seeding import rng_from_seed

Array = np.ndarray


@dataclass
class Rollout:
    """The outcome of one episode.

    Attributes:
        terms: integral (or final value) of every named cost term, ``name -> float``.
        series: time series, ``name -> array`` with time on the first axis (``"t"`` holds the
            sample times when the task is dynamic; for static tasks the sampled noise).
        failed: the episode failed (robot fell, user function raised, ...).
        diverged: the simulation became numerically unstable (NaN state, MuJoCo warnings).
        error: error or warning text when failed/diverged.
        info: scalar diagnostics (e.g. the impact momentum drawn), ``name -> float`` (any JSON
            value for a `command` task: what the command reported, or its stderr tail).
    """

    terms: dict[str, float]
    series: dict[str, Array] = field(default_factory=dict)
    failed: bool = False
    diverged: bool = False
    error: str = ""
    info: dict[str, float] = field(default_factory=dict)


def total_cost(terms: Mapping[str, float], weights: Mapping[str, float]) -> float:
    """J = Σ_k w_k · terms[k] (eq. 5.17): the only place a total cost is formed."""
    return float(sum(float(weights[k]) * float(terms[k]) for k in weights))


@dataclass(frozen=True)
class TaskParams:
    """Base of every task's parameter dataclass (fields with defaults; documented per field)."""


class NamedTerms:
    """For tasks whose cost terms the user names in ``params.terms`` (a python function, a command,
    an external system): those names, each weighted 1 by default. Put it before `Task` in the bases."""

    @classmethod
    def term_names(cls, params: Any) -> tuple[str, ...]:
        return tuple(params.terms)

    @classmethod
    def weights_for(cls, params: Any) -> dict[str, float]:
        return dict.fromkeys(params.terms, 1.0)


class Task(ABC):
    """Base class of all tasks.

    Subclasses set the class attributes and implement `rollout`. They are constructed with their
    validated parameters (an instance of ``Params``) and a policy parameterization.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    #: ``term name -> description`` of every cost term the task reports.
    cost_terms: ClassVar[dict[str, str]] = {}
    #: Default weight per term (the thesis' cost function).
    default_weights: ClassVar[dict[str, float]] = {}
    #: Policy kinds the task can execute; the first is the default.
    policy_kinds: ClassVar[tuple[str, ...]] = ("scalar",)
    #: Default bounds of the default policy, ``name -> (lo, hi)``.
    default_bounds: ClassVar[dict[str, tuple[float, float]]] = {}
    #: Parameter dataclass (frozen, every field with a default).
    Params: ClassVar[type[Any]] = TaskParams

    def __init__(self, params: Any, policy: Policy) -> None:
        self.params = params
        self.policy = policy

    @classmethod
    def param_fields(cls) -> dict[str, dataclasses.Field[Any]]:
        return {f.name: f for f in dataclasses.fields(cls.Params)}

    @classmethod
    def term_names(cls, params: Any) -> tuple[str, ...]:
        """Names of the cost terms this task reports with these params (default: `cost_terms`)."""
        return tuple(cls.cost_terms)

    @classmethod
    def weights_for(cls, params: Any) -> dict[str, float]:
        """Default weights with these params (default: `default_weights`)."""
        return dict(cls.default_weights)

    @classmethod
    def bounds_for(cls, params: Any, kind: str) -> dict[str, tuple[float, float]]:
        """Default bounds for a policy kind (default: `default_bounds`, else the policy's own)."""
        if cls.default_bounds:
            return dict(cls.default_bounds)
        from varisk_cli.policies.registry import get_policy_class

        return dict(get_policy_class(kind).default_bounds)

    @abstractmethod
    def rollout(self, theta: Array, rng: np.random.Generator) -> Rollout:
        """Run one episode of θ (shape (D,), physical units, already feasible)."""

    def rollout_batch(self, thetas: Array, rngs: Sequence[np.random.Generator]) -> list[Rollout]:
        """Run len(rngs) episodes; ``thetas`` has shape (B, D). Default: one by one."""
        return [self.rollout(th, r) for th, r in zip(np.asarray(thetas, dtype=float), rngs, strict=True)]

    def rollout_seeds(self, thetas: Array, seeds: Sequence[int], trials: Sequence[int | None]) -> list[Rollout]:
        """Run len(seeds) episodes from their stored seeds (what every executor calls).

        ``thetas`` has shape (B, D); ``trials`` holds each episode's trial index, or None for an
        evaluation rollout. Default: `rollout_batch` with the generators ``rng_from_seed(seed)``,
        so a trial replays from its stored seed alone.
        """
        return self.rollout_batch(thetas, [rng_from_seed(s) for s in seeds])

    def provenance(self) -> dict[str, str]:
        """Extra provenance entries stored with a run (e.g. the hash of a model file)."""
        return {}

    def truth(self, theta: Array) -> tuple[Array, Array] | None:
        """True mean and sd of the *default-weighted* total cost at θ of shape (M, D), if known."""
        return None
