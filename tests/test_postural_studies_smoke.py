"""The bracing and switching studies' core functions (experiments/ubot_bracing, ubot_switching) on tiny budgets."""

from __future__ import annotations

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np

from helpers import study


def test_bracing_ground_truth_and_table() -> None:
    mod = study("ubot_bracing")
    rows = mod.ground_truth(2, seed=0, grid=np.array([0.0, 1.0]))
    assert [r["stiffness"] for r in rows] == [0.0, 1.0]
    for r in rows:
        assert 0.0 <= r["damage_rate"] <= 1.0 and r["rest"] + r["floor"] + r["over"] == 2
        assert 0.1 < r["contact"] < 0.4
    assert mod.table(rows).count("\n") == 3


def test_switching_ground_truth_picks_and_brace_rate() -> None:
    mod = study("ubot_switching")
    rows = mod.ground_truth(2, seed=0, grid=np.array([1.0, 2.5]))
    assert rows[0]["brace_rate"] >= rows[1]["brace_rate"]
    picks = mod.truth_picks(rows, np.array([-0.5, 2.0]))
    assert set(picks) <= {1.0, 2.5}
    assert mod.brace_rate_at(1.75, rows) == (rows[0]["brace_rate"] + rows[1]["brace_rate"]) / 2
