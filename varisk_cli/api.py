"""varisk from Python (a notebook): open a run, read its trials as a table, use its cost model,
select policies for a new κ or new cost weights.

```python
from varisk_cli.api import open_run

run = open_run("results/quickstart")
df = run.trials()                    # pandas DataFrame (numpy record array without pandas)
run.selections()                     # stored selections, one record per (selection, κ)
model = run.model()                  # the run's GP/VHGP (rebuilt from its snapshot, not refitted)
model.predict([[0.25], [0.75]])      # {"mean": (M,), "sd": (M,), "latent_sd": (M,), "noise_sd": (M,)}
run.reselect(kappa=[-1.5, 1.5])      # what `varisk reselect RUN --kappa -1.5,1.5 --json` prints
```

An external run (task ``external``: trials run on a robot, README "Running trials on a robot"):

```python
from varisk_cli.api import external_run

run = external_run("configs/my_robot.yaml")      # created on first use, then continued
for t in run.ask(n=1):                           # what `varisk ask RUN --json` prints, one dict per trial
    run.tell(t["trial"], terms={"energy": 12.5, "failure": 0.0}, note="battery 80 %")
```

The CLI's `varisk trials` and `varisk reselect --json` are built on `trials_columns` and
`reselect_record`, so the API and the CLI return the same numbers.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.store.run import RunStore

Array = np.ndarray


def trials_columns(store: RunStore) -> dict[str, Array]:
    """The trials table as flat columns, each shape (N,), in a fixed order: ``trial``,
    ``theta_<name>`` per policy parameter (physical units), ``cost`` (Σ w·term under the run's
    weights), ``term_<name>`` per cost term, ``failed`` and ``diverged`` (bool), ``seed``
    (uint64; replays the rollout), ``phase``, ``decision``, ``batch_size``, ``criterion``,
    ``kappa``, ``wall_time``, ``error``, ``info``, ``rollout_info`` (JSON text), ``shard``."""
    t = store.trials()
    n = store.n_trials
    out: dict[str, Array] = {"trial": np.asarray(t["trial"], dtype=np.int64)}
    theta = np.asarray(t["theta"], dtype=float).reshape(n, len(store.theta_names))
    for d, name in enumerate(store.theta_names):
        out[f"theta_{name}"] = theta[:, d]
    out["cost"] = np.asarray(t["cost"], dtype=float)
    terms = np.asarray(t["terms"], dtype=float).reshape(n, len(store.term_names))
    for k, name in enumerate(store.term_names):
        out[f"term_{name}"] = terms[:, k]
    out["failed"] = np.asarray(t["failed"]).astype(bool)
    out["diverged"] = np.asarray(t["diverged"]).astype(bool)
    out["seed"] = np.asarray(t["seed"], dtype=np.uint64)
    for key in ("phase", "decision", "batch_size"):
        out[key] = np.asarray(t[key], dtype=np.int64)
    out["criterion"] = np.asarray([str(v) for v in t["criterion"]], dtype=object)
    out["kappa"] = np.asarray(t["kappa"], dtype=float)
    out["wall_time"] = np.asarray(t["wall_time"], dtype=float)
    for key in ("error", "info", "rollout_info"):
        out[key] = np.asarray([str(v) for v in t[key]], dtype=object)
    out["shard"] = np.asarray(t["shard"], dtype=np.int64) if "shard" in t else np.full(n, -1, dtype=np.int64)
    return out


def trials_records(store: RunStore) -> list[dict[str, Any]]:
    """One plain dict per trial (JSON-able: numpy scalars as Python numbers), keys as in
    `trials_columns`."""
    cols = trials_columns(store)
    return [{k: v[i].item() if isinstance(v[i], np.generic) else v[i] for k, v in cols.items()} for i in range(store.n_trials)]


def _as_table(cols: dict[str, Array]) -> Any:
    try:
        import pandas as pd
    except ImportError:
        pass
    else:
        return pd.DataFrame(cols)
    dtypes = [(k, v.dtype if v.dtype != object else np.dtype("U" + str(max((len(x) for x in v), default=1) or 1)))
              for k, v in cols.items()]
    return np.rec.fromarrays([v.astype(dt) for (_, dt), v in zip(dtypes, cols.values(), strict=True)], dtype=dtypes)


def selection_records(store: RunStore) -> list[dict[str, Any]]:
    """One record per (stored selection, κ): ``selection`` id, ``label``, ``criterion``,
    ``kappa``, ``theta`` {name: value}, ``pred_mean``, ``pred_sd``, ``value`` (the criterion at
    θ*), ``what`` (criterion with κ, α, spread), ``fitted_on`` (trials), ``weights`` (the full
    weights its costs were under), ``changed_weights`` (those that differ from the run's),
    ``stale`` (the run has more trials than when it was made), ``extrapolates``, ``local``,
    ``text`` (all in one line)."""
    from varisk_cli.report.data import selection_rows

    return [{**{k: v for k, v in r.items() if k not in ("weights", "weights_used")},
             "weights": r["weights_used"], "changed_weights": r["weights"]} for r in selection_rows(store)]


def reselect_record(store: RunStore, sid: int, *, criterion: str, local: bool,
                    weights: Mapping[str, float] | None = None) -> dict[str, Any]:
    """What `varisk reselect --json` prints for the stored selection ``sid``."""
    from varisk_cli.selection import describe

    sel = store.selection(sid)
    usable = int(np.isfinite(np.asarray(store.trials()["cost"], dtype=float)).sum())
    keep = ("kappa", "theta", "pred_mean", "pred_sd", "value", "what", "fitted_on", "extrapolates")
    rows = [{k: r[k] for k in keep} for r in describe(sel, store.theta_names, run_trials=store.n_trials,
                                                      usable_now=usable, run_weights=store.weights)]
    out: dict[str, Any] = {"selection": sid, "run": str(store.dir), "criterion": criterion, "local": local,
                           "weights": store.weights | dict(weights or {}), "n_trials": store.n_trials,
                           "fitted_on": int(sel.get("n_data", 0)), "rows": rows}
    if local:  # the neighbourhood Alg. 4 used (``--widen`` may have enlarged it)
        out["radius"] = float(sel.get("radius", math.nan))
        out["n_data"] = int(sel.get("n_data", 0))
    # the model's mean share of the costs' spread (`varisk_cli.models.check`; NaN in older selections)
    share = float(sel.get("mean_share", math.nan))
    out["mean_share"] = share if math.isfinite(share) else None
    return out


@dataclass
class Model:
    """A run's fitted cost model in physical units of θ (wraps the unit-space GP/VHGP)."""

    model: Any
    kind: str
    names: list[str]
    lower: Array
    upper: Array
    n_fit: int

    def predict(self, theta: Sequence[Sequence[float]] | Array) -> dict[str, Array]:
        """Predictive moments at θ of shape (M, D) or (D,), physical units; each result (M,):
        ``mean`` E_q[Ĵ] (eq. 4.9), ``sd`` √V_q[Ĵ] (eq. 4.10: latent + cost noise), ``latent_sd``
        c* (the model's uncertainty about the mean) and ``noise_sd`` √E[e^g] (the modelled cost
        noise; constant for a plain GP)."""
        x = np.atleast_2d(np.asarray(theta, dtype=float))
        if x.shape[1] != len(self.names):
            from varisk_cli.errors import UserError

            raise UserError("theta", f"θ needs {len(self.names)} columns ({', '.join(self.names)})",
                            "pass an array of shape (M, D)", x.shape)
        m = self.model.moments((x - self.lower) / (self.upper - self.lower))
        return {"mean": np.asarray(m.mean), "sd": np.sqrt(np.maximum(m.var, 0.0)),
                "latent_sd": np.sqrt(np.maximum(m.c2, 0.0)), "noise_sd": np.sqrt(m.noise_var)}


class Run:
    """A stored run, read-only except for `reselect` (which stores a selection, as the CLI does)."""

    def __init__(self, store: RunStore) -> None:
        self.store = store

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r}, {self.store.n_trials} trials, {self.status})"

    @property
    def path(self) -> Path:
        return self.store.dir

    @property
    def attrs(self) -> dict[str, Any]:
        return self.store.attrs

    @property
    def name(self) -> str:
        return str(self.attrs.get("name"))

    @property
    def config(self) -> dict[str, Any]:
        """The resolved config (every default filled in) as a dict."""
        import yaml

        return dict(yaml.safe_load(self.store.config_yaml))

    @property
    def provenance(self) -> dict[str, str]:
        return self.store.provenance()

    @property
    def status(self) -> str:
        """running (a live process holds the run lock), interrupted (stored running, no live
        writer: continue with `resume_command`), complete, failed, or waiting (an external run
        between asks)."""
        return self.store.status()

    @property
    def resume_command(self) -> str:
        """The `varisk run ... --resume` that continues this run."""
        return self.store.resume_command()

    @property
    def extensions(self) -> list[dict[str, Any]]:
        """Each extension of the run (`--resume` with more trials in the last phase): budget
        before and after, trials, selections and end-of-run steps at that moment, time, command."""
        return list(json.loads(str(self.attrs.get("extensions", "[]"))))

    @property
    def theta_names(self) -> list[str]:
        return self.store.theta_names

    @property
    def weights(self) -> dict[str, float]:
        return self.store.weights

    def trials(self) -> Any:
        """The trials table (columns of `trials_columns`): a pandas DataFrame when pandas is
        installed, else a numpy record array."""
        return _as_table(trials_columns(self.store))

    def selections(self) -> list[dict[str, Any]]:
        return selection_records(self.store)

    def evaluations(self) -> list[dict[str, Any]]:
        """Stored evaluations: ``labels``, ``theta`` (P, D), ``costs`` and ``failed`` (P, R),
        ``mean``, ``sd``, ``n_failed`` (P,), ``tests`` (Welch and F per pair), ``selection``,
        ``weights`` (the cost weights the costs are under; the run's for evaluations stored before
        evaluations recorded them)."""
        out = []
        for eid in self.store.evaluation_ids():
            ev = self.store.evaluation(eid)
            rec = {"evaluation": eid, "selection": int(ev.get("selection", -1)), "labels": json.loads(ev["labels"]),
                   "tests": json.loads(ev.get("tests", "[]") or "[]"),
                   "weights": json.loads(ev["weights"]) if "weights" in ev else self.store.weights}
            for key in ("theta", "costs", "failed", "mean", "sd", "n_failed", "seeds"):
                if key in ev:
                    rec[key] = np.asarray(ev[key])
            out.append(rec)
        return out

    def model(self) -> Model:
        """The cost model on all the run's trials with a finite cost: the stored end-of-run
        snapshot rebuilt when it was fitted on exactly these data, else a fit (as `varisk
        reselect` does). Raises UserError when fewer than 2 trials have a finite cost."""
        from varisk_cli.factory import make_policy
        from varisk_cli.offline import model_settings, stored_config
        from varisk_cli.seeding import proposal_rng
        from varisk_cli.selection import refit_or_rebuild

        cfg = stored_config(self.store)
        policy = make_policy(cfg.to_dict()["policy"])
        history = self.store.history()
        settings = model_settings(cfg)
        snap = self.store.latest_snapshot()
        model = refit_or_rebuild(history, policy, settings, None if snap is None else snap[1],
                                 rng=proposal_rng(cfg.seed, len(history)))
        return Model(model, str(settings.get("kind", "vhgp")), list(policy.names), np.asarray(policy.lower, dtype=float),
                     np.asarray(policy.upper, dtype=float), int(history.usable().sum()))

    def reselect(self, kappa: float | Sequence[float], *, weights: Mapping[str, float] | None = None,
                 criterion: str = "cb", local: bool = False, center: Sequence[float] | None = None,
                 radius: float | None = None) -> dict[str, Any]:
        """Select θ* per κ from the stored data (no rollouts), store it as a selection and return
        the record `varisk reselect --json` prints: {selection, run, criterion, local, weights,
        rows: [{kappa, theta, pred_mean, pred_sd}]}."""
        from varisk_cli.offline import reselect_run

        kappas = [float(kappa)] if isinstance(kappa, int | float) else [float(k) for k in kappa]
        c = None if center is None else np.asarray(center, dtype=float)
        sid = reselect_run(self.store, kappas=kappas, criterion=criterion, weights=weights or None, local=local,
                           center=c, radius=radius)
        return reselect_record(self.store, sid, criterion=criterion, local=local, weights=weights)


    def ask(self, n: int = 1, *, wait: float | None = None) -> list[dict[str, Any]]:
        """Up to ``n`` trials of an external run to perform, as `varisk ask RUN --json` prints them
        (``trial``, ``theta`` by name, ``seed``, ``kind``, ``phase``, ``criterion``, ``label``,
        ``status``); asking again returns the same pending trials; [] once the run is complete."""
        from varisk_cli.asktell import LOCK_WAIT_S, ask

        trials, run = ask(self.path, n, wait=LOCK_WAIT_S if wait is None else wait)
        self.store = run.store
        return [t.to_json(self.store.theta_names) for t in trials]

    def tell(self, trial: int, *, terms: Mapping[str, float] | None = None, cost: float | None = None,
             failed: bool = False, note: str = "", abandon: bool = False,
             series: Mapping[str, Any] | None = None, wait: float | None = None) -> dict[str, Any]:
        """Record the answer to pending trial ``trial`` as `varisk tell` does (the same records and
        checks: UserError naming the term for an unknown, missing, NaN or inf value, nothing
        written); ``series``: name -> array (T,), like ``--series``. Returns what was recorded."""
        from varisk_cli.asktell import LOCK_WAIT_S, tell

        arrays = {k: np.asarray(v) for k, v in (series or {}).items()}
        out, store = tell(self.path, int(trial), terms=terms, cost=cost, failed=failed, abandon=abandon,
                          note_text=note, series=arrays or None, wait=LOCK_WAIT_S if wait is None else wait)
        self.store = RunStore.open(store.dir)
        return out


def external_run(config: str | Path, overrides: Sequence[str] = (), out: str | Path | None = None) -> Run:
    """The external run of ``config`` (task ``external``): created on first use under the folder
    `varisk ask CONFIG` would use (``output.dir``/name, or ``out``), opened when it exists."""
    from varisk_cli.asktell import LOCK_WAIT_S, ask_open
    from varisk_cli.config import load_config
    from varisk_cli.runner import run_dir_for

    cfg = load_config(config, list(overrides))
    return Run(ask_open(run_dir_for(cfg, out), cfg, wait=LOCK_WAIT_S))


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """A nested config as ``dotted.key → JSON text of the value``; lists of mappings (the phases)
    are indexed (``algorithm.phases.1.trials``), other lists stay one value."""
    if isinstance(d, dict):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out |= flatten(v, f"{prefix}.{k}" if prefix else str(k))
        return out
    if isinstance(d, list) and d and all(isinstance(x, dict) for x in d):
        out = {}
        for i, v in enumerate(d):
            out |= flatten(v, f"{prefix}.{i}")
        return out
    return {prefix: json.dumps(d, sort_keys=True)}


def _as_list(v: Any) -> list[Any] | None:
    if isinstance(v, list):
        return v
    if isinstance(v, str) and v.startswith("["):
        try:
            out = json.loads(v)
        except ValueError:
            return None
        return out if isinstance(out, list) else None
    return None


def list_items(a: Any, b: Any) -> list[dict[str, Any]] | None:
    """Item-by-item differences of two lists (or JSON-encoded lists such as the provenance's
    ``overrides``), aligned by `difflib` so an inserted item is one row, not a shifted tail:
    ``[{"a_index", "b_index", "a", "b"}]`` (an index and value are None on the side that lacks
    the item); None unless both values are lists."""
    import difflib

    la, lb = _as_list(a), _as_list(b)
    if la is None or lb is None:
        return None
    ka, kb = [json.dumps(v, sort_keys=True) for v in la], [json.dumps(v, sort_keys=True) for v in lb]
    out: list[dict[str, Any]] = []
    for op, i1, i2, j1, j2 in difflib.SequenceMatcher(a=ka, b=kb, autojunk=False).get_opcodes():
        if op == "equal":
            continue
        for n in range(max(i2 - i1, j2 - j1)):
            i, j = i1 + n, j1 + n
            out.append({"a_index": i if i < i2 else None, "b_index": j if j < j2 else None,
                        "a": la[i] if i < i2 else None, "b": lb[j] if j < j2 else None})
    return out


def diff_runs(a: RunStore, b: RunStore) -> dict[str, Any]:
    """What differs between two runs: ``config`` and ``provenance`` as lists of {key, a, b} (a
    value missing on one side is None; two lists also get ``items``, see `list_items`), and
    ``runs`` (path, name, status, trials, created)."""
    import yaml

    def rows(x: dict[str, Any], y: dict[str, Any]) -> list[dict[str, Any]]:
        out = []
        for k in sorted(set(x) | set(y)):
            if x.get(k) != y.get(k):
                row = {"key": k, "a": x.get(k), "b": y.get(k)}
                items = list_items(x.get(k), y.get(k))
                if items is not None:
                    row["items"] = items
                out.append(row)
        return out

    ca = {k: json.loads(v) for k, v in flatten(yaml.safe_load(a.config_yaml) or {}).items()}
    cb = {k: json.loads(v) for k, v in flatten(yaml.safe_load(b.config_yaml) or {}).items()}
    side = [{"run": str(s.dir), "name": s.attrs.get("name"), "status": s.status(), "n_trials": s.n_trials,
             "created": s.attrs.get("created"), "config_hash": s.attrs.get("config_hash"),
             "extensions": json.loads(str(s.attrs.get("extensions", "[]")))} for s in (a, b)]
    return {"runs": side, "config": rows(ca, cb), "provenance": rows(a.provenance(), b.provenance())}


def open_run(path: str | Path) -> Run:
    """Open the run folder ``path`` (the folder `varisk run` wrote, or its run.h5)."""
    return Run(RunStore.open(path))
