"""Fixtures of the algorithm tests: small boxes and a constrained 2-D policy."""

from __future__ import annotations

import os
import sys
from pathlib import Path

# Multi-threaded OpenBLAS on the models' tiny matrices is ~15x slower on a loaded machine (a 15-point
# GP fit: 1.5 s instead of 0.1 s); one thread, unless the caller chose otherwise. Only effective
# when numpy/scipy are not imported yet (true when pytest collects tests/algorithms first).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # makes algo_harness importable by the test modules
from algo_harness import Ordered

from varisk_cli.policies.base import Policy
from varisk_cli.policies.scalar import Scalar


@pytest.fixture
def box2() -> Policy:
    return Scalar({"a": (-1.0, 1.0), "b": (0.0, 2.0)})


@pytest.fixture
def box1() -> Policy:
    return Scalar({"x": (0.0, 1.0)})


@pytest.fixture
def ordered() -> Policy:
    return Ordered({"l": (0.0, 1.0), "r": (0.0, 1.0)})
