"""Write `data/q1_golden.json`: the trials tables of small bo / vbo / rssgd runs (issue 15).

Generated once with the code *before* batch proposals existed (commit 65caab0), so
`test_batch.py::test_q1_reproduces_the_tables_from_before_batching` checks that `batch: 1` (the
default) still gives those tables (to 1e-5 in the floats, which absorbs another CPU's or BLAS's
rounding in the optimisers' stopping points; bit for bit between `batch: 1` and the default).
Rerun only to document a deliberate change:

    python tests/algorithms/make_q1_golden.py
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))

#: name -> config changes (see `helpers.write_config`); small budgets, cheap model restarts.
CASES: dict[str, dict[str, Any]] = {
    "bo": {"algorithm": {"name": "bo", "model": {"kind": "gp", "restarts": 3}, "starts": 8, "phases": [
        {"criterion": "random", "trials": 3}, {"criterion": "ei", "trials": 5, "epsilon": 0.2}]}},
    "vbo": {"algorithm": {"name": "vbo", "model": {"kind": "vhgp", "restarts": 2}, "starts": 8, "phases": [
        {"criterion": "random", "trials": 4}, {"criterion": "ei", "trials": 3},
        {"criterion": "cb", "trials": 2, "kappa": 1.0}, {"criterion": "rcb", "trials": 2},
        {"criterion": "eri", "trials": 2, "kappa": -1.0}]}},
    "vbo_pendulum": {"task": {"name": "noisy_pendulum"},
                     "policy": {"kind": "bang_bang", "bounds": {"t1": [0.0, 1.5], "t2": [0.0, 1.5]}},
                     "algorithm": {"name": "vbo", "model": {"kind": "vhgp", "restarts": 2}, "starts": 8,
                                   "phases": [{"criterion": "random", "trials": 5},
                                              {"criterion": "ei", "trials": 3, "epsilon": 0.0},
                                              {"criterion": "cb", "trials": 2, "kappa": 2.0}]}},
    "rssgd": {"algorithm": {"name": "rssgd", "model": {"kind": "gp", "restarts": 2}, "min_neighbors": 3,
                            "phases": [{"criterion": "rssgd", "trials": 10}]}},
}


def table(run: Path) -> dict[str, Any]:
    from varisk_cli.store.run import RunStore

    t = RunStore.open(run).trials()
    out: dict[str, Any] = {}
    for k, v in t.items():
        if k in ("wall_time", "shard"):
            continue
        v = np.asarray(v)
        out[k] = [str(x) for x in v] if v.dtype == object else v.tolist()
    return out


def run_case(folder: Path, name: str, changes: dict[str, Any], extra: tuple[str, ...] = ()) -> dict[str, Any]:
    from varisk_cli.config import load_config
    from varisk_cli.runner import execute

    from helpers import write_config

    cfg = load_config(write_config(folder, name=name, **changes), list(extra))
    return table(execute(cfg, folder / name).run_dir)


def main() -> None:
    import varisk_cli  # noqa: F401  (single-threaded BLAS first)

    with tempfile.TemporaryDirectory() as tmp:
        golden = {name: run_case(Path(tmp), name, ch) for name, ch in CASES.items()}
    (HERE / "data" / "q1_golden.json").write_text(json.dumps(golden) + "\n")


if __name__ == "__main__":
    main()
