"""User task functions for the `python` task tests (imported by path `userfuncs:...`)."""

from __future__ import annotations

import time

import numpy as np


def quadratic(theta: dict, rng: np.random.Generator, sleep: float = 0.0) -> dict:
    if sleep:
        time.sleep(sleep)
    x = theta["x"]
    return {"cost": (x - 0.3) ** 2 + 0.1 * rng.standard_normal(), "energy": abs(x)}


def flaky(theta: dict, rng: np.random.Generator) -> float:
    x = theta["x"]
    if x > 0.7:
        raise RuntimeError("the rig tipped over")
    if x < 0.2:
        return float("nan")
    return float(x + 0.01 * rng.standard_normal())
