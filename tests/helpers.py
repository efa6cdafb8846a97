"""Helpers shared by the tests: tiny configs written to a temporary folder."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

TESTS = Path(__file__).parent
REPO = TESTS.parent


def write_config(folder: Path, **changes: Any) -> Path:
    """A small random-search config on the Fig. 4.3 task; keyword args replace top-level keys."""
    cfg: dict[str, Any] = {
        "name": "t",
        "seed": 1,
        "task": {"name": "synthetic_two_minima"},
        "policy": {"kind": "scalar", "bounds": {"x": [0.0, 1.0]}},
        "algorithm": {"name": "random", "phases": [{"criterion": "random", "trials": 6}]},
        "output": {"dir": str(folder / "results")},
    }
    cfg.update(changes)
    path = folder / f"{cfg['name']}.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


#: The robustness cases every cost model must survive (issue 3): tiny N, duplicated θ, constant y,
#: y scaled by 1e-6 and 1e8, D = 10.
ROBUST_CASES = ["N1", "N2", "N3", "duplicates", "constant", "tiny", "huge", "D10"]


def robust_case(case: str, X: Any, y: Any, rng: Any) -> tuple[Any, Any]:
    """(X, y) of one robustness case, built from base data X (N, D), y (N,)."""
    import numpy as np

    if case in ("N1", "N2", "N3"):
        n = int(case[1])
        return X[:n], y[:n]
    if case == "duplicates":
        return np.vstack([X, X[:4], X[:4]]), np.concatenate([y, y[:4] + 0.01, y[:4] - 0.01])
    if case == "constant":
        return X, np.full_like(y, 3.0)
    if case == "tiny":
        return X, 1e-6 * y
    if case == "huge":
        return X, 1e8 * y
    if case == "D10":
        X10 = rng.uniform(size=(20, 10))
        return X10, X10.sum(axis=1) + 0.1 * rng.normal(size=20)
    raise ValueError(case)
