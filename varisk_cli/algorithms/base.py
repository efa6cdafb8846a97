"""The algorithm contract the runner drives.

The runner owns the loop (thesis Alg. 1/2/3 step "execute θ', observe cost, append"): for each
phase of the config it repeatedly asks ``algorithm.propose(history, phase, n_max, rng)`` for at
least one and at most ``n_max`` proposals, evaluates them (batched when there are several),
stores them, and appends them to the history. An algorithm is therefore a function of the stored
history (+ an rng derived from the run seed and the trial index), which is what makes
``varisk run --resume`` reproduce an uninterrupted run: all state an algorithm carries between
proposals is either recomputable from the history, or returned in ``Proposal.info`` (stored with
the trial) / ``snapshot()`` (stored under ``models/``) and handed back by ``restore``.

Pure numpy here: no mujoco, h5py, typer, rich or pydantic.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.policies.base import Policy

Array = np.ndarray


@dataclass
class PhaseSpec:
    """One phase of an algorithm: a criterion run for a number of trials, with its settings.

    Attributes:
        index: position of the phase in the config (0-based).
        criterion: name of the proposal rule (``random``, ``grid``, ``ei``, ``cb``, ``rcb``, ``eri``, ...).
        trials: number of trials the phase runs.
        settings: every other key of the phase (``xi``, ``epsilon``, ``kappa``, ``points``, ``repeats``, ...).
    """

    index: int
    criterion: str
    trials: int
    settings: dict[str, Any] = field(default_factory=dict)


@dataclass
class History:
    """The data so far, in physical units (one row per trial, in trial order).

    Attributes:
        theta: shape (N, D). cost: shape (N,), total cost under the run's weights.
        terms: shape (N, K), cost-term integrals, columns named by ``term_names``.
        failed: shape (N,) bool. phase: shape (N,) int. info: per-trial dicts from `Proposal.info`.
    """

    theta: Array
    cost: Array
    terms: Array
    term_names: tuple[str, ...]
    failed: Array
    phase: Array
    info: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def empty(cls, dim: int, term_names: tuple[str, ...]) -> History:
        return cls(np.zeros((0, dim)), np.zeros(0), np.zeros((0, len(term_names))), term_names,
                   np.zeros(0, bool), np.zeros(0, int), [])

    def __len__(self) -> int:
        return int(self.cost.shape[0])

    def usable(self) -> Array:
        """Mask (N,) of rows a model can learn from: finite total cost.

        A user task that raised or returned NaN leaves a failed row with NaN cost; it stays in the
        history (the runner counts it against the budget) but must not reach a model.
        """
        return np.isfinite(self.cost)


@dataclass
class Proposal:
    """A θ to evaluate and the record of how it was chosen.

    Attributes:
        theta: shape (D,), physical units, feasible.
        criterion: the rule that produced it (stored per trial).
        kappa: the risk factor used, NaN when none.
        info: small JSON-serialisable record stored with the trial (e.g. RSSGD's current θ).
    """

    theta: Array
    criterion: str
    kappa: float = float("nan")
    info: dict[str, Any] = field(default_factory=dict)


def check_batch(name: str, batch: Any, phases: list[PhaseSpec], *, unbatched: tuple[str, ...] = ("random",)) -> int:
    """The batch size q of ``algorithm.batch``: a whole number >= 1, at most any batched phase's trials.

    Phases whose criterion is in ``unbatched`` (``random``: a phase's uniform draws are proposed
    together already) are not limited by q.

    Raises:
        UserError: q < 1, not a whole number, or larger than a batched phase's trials.
    """
    if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or int(batch) < 1:
        raise UserError("algorithm.batch", f"{name} needs a batch size q of at least 1 (proposals per decision)",
                        "give a whole number >= 1; 1 proposes one trial at a time", batch)
    q = int(batch)
    for ph in phases:
        if ph.criterion not in unbatched and q > ph.trials:
            raise UserError("algorithm.batch", f"batch {q} is larger than phase {ph.index} ({ph.criterion}), "
                            f"which has {ph.trials} trials", f"lower algorithm.batch to at most {ph.trials}, or give "
                            f"algorithm.phases.{ph.index}.trials at least {q}", q)
    return q


class Algorithm(ABC):
    """Base class: settings are stored unchanged at construction; state changes only in ``propose``.

    Args:
        policy: the parameter space (bounds, constraints).
        settings: the algorithm's own config keys (``model``, ``restarts``, ...), validated upstream.
        phases: the phases it will be asked to run, in order.
    """

    name: ClassVar[str] = ""
    #: Algorithm-level settings: ``key -> (default, description)``. The config validator rejects
    #: unknown keys, checks each value against the default's type, and fills in defaults.
    settings_doc: ClassVar[dict[str, tuple[Any, str]]] = {}
    #: Phase criteria the algorithm understands and their settings:
    #: ``criterion -> {key -> (default, description)}`` (keys besides ``criterion`` and ``trials``).
    phase_doc: ClassVar[dict[str, dict[str, tuple[Any, str]]]] = {}
    #: Why ``algorithm.batch`` does not apply to an algorithm that has no ``batch`` setting
    #: (the config validator says it, naming the field).
    no_batch: ClassVar[str] = "it has no batch rule"
    #: Whether ``propose`` takes ``pending=`` (k, D): trials proposed earlier whose costs are not
    #: known yet (an external run's outstanding trials), entered as the batch machinery's fantasies.
    takes_pending: ClassVar[bool] = False

    def __init__(self, policy: Policy, settings: Mapping[str, Any], phases: list[PhaseSpec]) -> None:
        self.policy = policy
        self.settings = dict(settings)
        self.phases = phases

    @abstractmethod
    def propose(self, history: History, phase: PhaseSpec, n_max: int,
                rng: np.random.Generator) -> list[Proposal]:
        """Return 1..n_max proposals for the given phase, from the data so far."""

    def snapshot(self) -> dict[str, Any] | None:
        """Arrays/scalars describing the model fitted for the last proposal (stored under ``models/``)."""
        return None

    def restore(self, snapshot: Mapping[str, Any]) -> None:  # noqa: B027 - optional hook
        """Take back the state of a stored snapshot (``--resume``); default: nothing to restore."""

    def finalize(self, history: History, rng: np.random.Generator) -> list[dict[str, Any]]:
        """Selections the algorithm makes once all phases ran (e.g. BO's greedy pick by PI, eq. 3.11).

        Each dict has ``label``, ``theta`` (D,), ``criterion``, ``kappa``, ``pred_mean``, ``pred_sd``;
        the runner stores them under ``selections/``. Default: none.
        """
        return []
