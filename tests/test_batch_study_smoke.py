"""experiments/batch_proposals/run.py's core on tiny budgets (issue 15)."""

from __future__ import annotations

from pathlib import Path

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on

from helpers import study


def test_batch_study_regret_points_and_tables(tmp_path: Path, monkeypatch) -> None:
    mod = study("batch_proposals")
    monkeypatch.setattr(mod, "N0", 4)
    monkeypatch.setattr(mod, "N_EI", 4)
    monkeypatch.setattr(mod, "QS", (1, 2))
    monkeypatch.setattr(mod, "TRIAL_POINTS", (6, 8))
    monkeypatch.setattr(mod, "DECISION_POINTS", (1, 2))
    monkeypatch.setattr(mod, "CHEAP", ("algorithm.model.restarts=1", "algorithm.starts=4", "evaluation.kappas=[]",
                                       "evaluation.repeats=0"))
    runs = [mod.run_one("two_minima", q, 0, tmp_path) for q in (1, 2)]
    assert [r["decisions"] for r in runs] == [5, 3]
    assert sorted(runs[0]["points"], key=int) == ["5", "6", "8"] and sorted(runs[1]["points"], key=int) == ["6", "8"]
    for r in runs:
        for p in r["points"].values():
            assert all(v >= -1e-6 for v in p["regret"].values())  # the grid optimum is a lower bound (to grid error)
    text = mod.tables(runs, [])
    assert "| 2 | " in text and "per κ at N = 8" in text and "two_minima" in text
