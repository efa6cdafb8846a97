"""Root fixtures. tests/ is put on sys.path so `helpers` and `userfuncs` import by name."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import varisk_cli  # noqa: F401  (first: sets the single-threaded BLAS default before numpy loads)

sys.path.insert(0, str(Path(__file__).parent))

from helpers import write_config


@pytest.fixture
def cfg_path(tmp_path: Path) -> Path:
    return write_config(tmp_path)
