"""Shared fixtures: tiny configs written to a temporary folder."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

TESTS = Path(__file__).parent
sys.path.insert(0, str(TESTS))  # makes tests/userfuncs.py importable as `userfuncs`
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


@pytest.fixture
def cfg_path(tmp_path: Path) -> Path:
    return write_config(tmp_path)
