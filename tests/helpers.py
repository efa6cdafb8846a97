"""Helpers shared by the tests: tiny configs written to a temporary folder."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType
from typing import Any

import yaml

TESTS = Path(__file__).parent
REPO = TESTS.parent


def study(folder: str) -> ModuleType:
    """experiments/<folder>/run.py imported as a module (the studies are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(f"study_{folder}", REPO / "experiments" / folder / "run.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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


#: The robustness cases every cost model must survive (issue 3): tiny N, duplicated θ, constant y,
#: y scaled by 1e-6 and 1e8, D = 10.
ROBUST_CASES = ["N1", "N2", "N3", "duplicates", "constant", "tiny", "huge", "D10"]


def robust_case(case: str, X: Any, y: Any, rng: Any) -> tuple[Any, Any]:
    """(X, y) of one robustness case, built from base data X (N, D), y (N,)."""
    import numpy as np

    if case in ("N1", "N2", "N3"):
        n = int(case[1])
        return X[:n], y[:n]
    if case == "duplicates":
        return np.vstack([X, X[:4], X[:4]]), np.concatenate([y, y[:4] + 0.01, y[:4] - 0.01])
    if case == "constant":
        return X, np.full_like(y, 3.0)
    if case == "tiny":
        return X, 1e-6 * y
    if case == "huge":
        return X, 1e8 * y
    if case == "D10":
        X10 = rng.uniform(size=(20, 10))
        return X10, X10.sum(axis=1) + 0.1 * rng.normal(size=20)
    raise ValueError(case)


def store_snapshot(run: Path) -> dict[str, Any]:
    """Everything a run stores, minus wall-clock times: trials, status, end-of-run steps, model
    links, selections, evaluations and the record files on disk (for equality after a resume)."""
    import numpy as np

    from varisk_cli.store.run import RunStore

    store = RunStore.open(run)

    def nan_free(x: Any) -> Any:  # NaN != NaN would make equal stores compare unequal
        if isinstance(x, list):
            return [nan_free(v) for v in x]
        return "NaN" if isinstance(x, float) and x != x else x

    def plain(d: dict[str, Any]) -> dict[str, Any]:
        return {k: nan_free(np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items() if k != "created"}

    trials = {k: nan_free(np.asarray(v).tolist()) for k, v in store.trials().items() if k not in ("wall_time", "shard")}
    files = {sub: sorted(p.name for p in (run / sub).iterdir()) if (run / sub).is_dir() else []
             for sub in ("shards", "models", "selections", "evaluations")}
    files["shards"] = [f for f in files["shards"] if f.endswith(".h5")]
    return {
        "trials": trials, "status": store.attrs["status"], "end_steps": store.end_steps(),
        "models": store.model_trials(), "files": files,
        "selections": {s: plain(store.selection(s)) for s in store.selection_ids()},
        "evaluations": {e: plain(store.evaluation(e)) for e in store.evaluation_ids()},
    }


class Crash(BaseException):
    """Stands for a kill: not an Exception, so nothing on the way catches it."""


class CommitCrasher:
    """Replacements for ``hdf5._commit`` that raise `Crash` right before (``when="before"``) or right
    after (``"after"``) the k-th commit from now; a crash right after commit k leaves the disk as a
    crash right before commit k + 1 does."""

    def __init__(self, real_commit: Any) -> None:
        self.real_commit = real_commit
        self.count = 0
        self.calls: list[Path] = []

    def counting(self, tmp: Path, final: Path) -> None:
        """A pass-through commit that records each commit's target in ``calls``."""
        self.calls.append(final)
        self.real_commit(tmp, final)

    def at(self, k: int, when: str) -> Any:
        self.count = 0

        def crashing(tmp: Path, final: Path) -> None:
            self.count += 1
            if self.count == k and when == "before":
                raise Crash
            self.real_commit(tmp, final)
            if self.count == k:
                raise Crash
        return crashing


def trials_table(run: Path) -> dict[str, Any]:
    """A run's trials columns without the ones that differ between identical runs (time, shard)."""
    from varisk_cli.store.run import RunStore

    t = RunStore.open(run).trials()
    return {k: v for k, v in t.items() if k not in ("wall_time", "shard")}


def assert_same_table(a: dict[str, Any], b: dict[str, Any]) -> None:
    """Two `trials_table`s equal column by column, bit for bit."""
    import numpy as np

    assert a.keys() == b.keys()
    for k in a:
        if a[k].dtype == object:
            assert list(a[k]) == list(b[k]), k
        else:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
