"""Tiny stored runs for the report tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from varisk_cli.config import load_config
from varisk_cli.runner import execute, run_dir_for

from helpers import write_config


def make_run(folder: Path, **changes: Any) -> Path:
    """Execute a `write_config` run (keyword args replace top-level keys); returns the run folder."""
    cfg = load_config(write_config(folder, **changes))
    return execute(cfg, run_dir_for(cfg)).run_dir


def python_task(function: str) -> dict[str, Any]:
    """The ``task`` block of a run of ``reportfuncs.<function>``."""
    return {"name": "python", "params": {"function": f"reportfuncs:{function}"}}


def random_phase(trials: int) -> dict[str, Any]:
    return {"name": "random", "phases": [{"criterion": "random", "trials": trials}]}
