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


def returns(theta: dict, rng: np.random.Generator, value: object = 1.0) -> object:
    """Returns ``value`` as given (a string, a bool, ...) to test what the python task accepts."""
    return value


def exits(theta: dict, rng: np.random.Generator, how: str = "exit") -> float:
    """Raises what user code should not be able to stop a run with, for x > 0.5."""
    if theta["x"] > 0.5:
        if how == "exit":
            raise SystemExit(3)
        raise KeyboardInterrupt
    return float(theta["x"])


def hangs(theta: dict, rng: np.random.Generator) -> float:
    """Never returns for x > 0.5 (a busy loop: nothing to interrupt but the alarm)."""
    while theta["x"] > 0.5:
        pass
    return float(theta["x"])


def always_fails(theta: dict, rng: np.random.Generator) -> float:
    raise ValueError("sensor unplugged")


def named_like_columns(theta: dict, rng: np.random.Generator) -> dict:
    """Terms named like the trials table's own columns (`cost`, `diverged`), as a uBot run has."""
    return {"cost": theta["x"] + 0.1 * rng.standard_normal(), "diverged": 0.5 * theta["x"]}


def bowl2(theta: dict, rng: np.random.Generator) -> float:
    """A 2-D bowl whose noise grows with x (configs/user_template.yaml's smoke test)."""
    x, y = theta["x"], theta["y"]
    return float((x - 0.3) ** 2 + (y - 0.6) ** 2 + (0.01 + 0.3 * x) * rng.standard_normal())
