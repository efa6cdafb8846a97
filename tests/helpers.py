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
