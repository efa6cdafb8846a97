"""User task functions for the report tests (2-D and 3-D costs, failures)."""

from __future__ import annotations

import numpy as np


def bowl(theta: dict, rng: np.random.Generator) -> float:
    """A noisy bowl in any number of parameters; θ with a > 0.85 fails (raises)."""
    x = np.array(list(theta.values()))
    if theta["a"] > 0.85:
        raise RuntimeError("fell over")
    return float(np.sum((x - 0.4) ** 2 * np.arange(1, x.size + 1)) + (0.02 + 0.2 * theta["a"]) * rng.standard_normal())


def always_fails(theta: dict, rng: np.random.Generator) -> float:
    raise RuntimeError("never works")
