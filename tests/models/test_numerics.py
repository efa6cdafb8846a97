"""Shared numerics of the models: glibc keeps the bound's freed N×N temporaries for reuse."""

import resource
import sys

import numpy as np
import pytest

from varisk_cli.models import _numerics
from varisk_cli.models.vhgp import VHGP, vhgp_bound


def _minor_faults_per_evaluation(N: int, reps: int = 4) -> float:
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(N, 2))
    z = rng.normal(size=N)
    model = VHGP()
    x0, priors = model._default_start(N, 2), model._priors()
    vhgp_bound(x0, X, z, priors)  # the first evaluation may grow the heap
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(reps):
        vhgp_bound(x0, X, z, priors)
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / reps


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_bound_evaluations_reuse_freed_memory() -> None:
    """Issue 25: with glibc's default thresholds each N = 300 evaluation page-faulted its ~15
    temporaries (720 KB each) in afresh, ~2000 minor faults; kept, the pages are reused."""
    if not _numerics.MALLOC_KEPT:
        pytest.skip("this process's libc did not take the mallopt settings")
    assert _minor_faults_per_evaluation(300) < 100


def test_keep_freed_memory_leaves_the_users_malloc_settings_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "131072")
    assert _numerics.keep_freed_memory() is False
