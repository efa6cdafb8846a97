"""Seeds: one root seed → an independent stream per rollout and per proposal (SeedSequence).

Streams are addressed by a spawn key, never by call order, so a trial's rollout seed is the same
whatever the executor, the worker count, the batch it ran in, or an interruption and resume.

========  ===========================  ====================================
stream    spawn key                    used for
========  ===========================  ====================================
0         (0, trial)                   the rollout of trial ``trial``
1         (1, decision)                the algorithm's proposal at a decision point
2         (2, evaluation, policy, j)   the j-th new rollout of an evaluation
3         (3, selection)               multi-start optimisation of a reselect
========  ===========================  ====================================
"""

from __future__ import annotations

import numpy as np


def _seed_of(root: int, *key: int) -> int:
    state = np.random.SeedSequence(entropy=int(root), spawn_key=tuple(int(k) for k in key)).generate_state(2, np.uint32)
    return int(state[0]) << 32 | int(state[1])


def rollout_seed(root: int, trial: int) -> int:
    """The stored seed (an unsigned 64-bit int) of trial ``trial``'s rollout."""
    return _seed_of(root, 0, trial)


def evaluation_seed(root: int, evaluation: int, policy: int, j: int) -> int:
    return _seed_of(root, 2, evaluation, policy, j)


def rng_from_seed(seed: int) -> np.random.Generator:
    """The generator a rollout with stored seed ``seed`` uses (replay: same seed → same rollout)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed)))


def proposal_rng(root: int, decision: int) -> np.random.Generator:
    return rng_from_seed(_seed_of(root, 1, decision))


def selection_rng(root: int, selection: int) -> np.random.Generator:
    return rng_from_seed(_seed_of(root, 3, selection))
