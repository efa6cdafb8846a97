"""Fixtures of the algorithm tests: small boxes and a constrained 2-D policy."""

from __future__ import annotations

import sys
from pathlib import Path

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
