"""`varisk validate CFG`: print the resolved config, or every problem with its field path."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from varisk_cli.cli.common import console, guarded, note, print_json


@guarded
def command(
    config: Annotated[Path, typer.Argument(help="YAML experiment config.")],
    overrides: Annotated[list[str] | None, typer.Argument(help="Overrides key.path=value.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the resolved config as JSON.")] = False,
) -> None:
    """Check CONFIG and print it with every default filled in (what `varisk run` or `varisk ask` would store)."""
    from varisk_cli.config import budget_warnings, load_config

    cfg = load_config(config, list(overrides or []))
    for warning in budget_warnings(cfg):
        note(warning)
    if cfg.task.name == "external":
        note("task `external`: varisk does not run these trials; `varisk ask CONFIG` hands out each trial and "
             "`varisk tell RUN TRIAL --term NAME=VALUE ...` records it (`varisk run` refuses this config)")
    if not as_json:
        note(store_size(cfg))
    if as_json:
        print_json(cfg.to_dict())
    else:
        console().print(cfg.to_yaml(), markup=False, end="")


#: HDF5's own bytes per stored series (chunk index, Fletcher-32, object header) and per rollout
#: group, measured on a pendulum evaluation: 2000 rollouts of 5 series × 2808 B wrote 50.2 MiB,
#: 25.7 KiB per rollout, of which 14.0 KiB are the series.
_PER_SERIES, _PER_ROLLOUT = 2048, 1024


def _human(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} TB"


def store_size(cfg: Any) -> str:
    """What the run will write: its trials and evaluation rollouts, times one rollout's series
    (measured on one rollout of a sampled θ; not for user functions and commands, which may be
    expensive or have effects)."""
    import numpy as np

    from varisk_cli.factory import build_task, make_policy, task_spec

    trials = sum(p.trials for p in cfg.algorithm.phases)
    evals = len(cfg.evaluation.kappas) * cfg.evaluation.repeats
    what = f"{trials} trials and {evals} evaluation rollouts"
    rows = trials * 400  # a trials row in run.h5 and its shard, strings included
    if not cfg.output.series:
        return f"store size: about {_human(rows)} ({what}; output.series is off, so no time series are stored)"
    if cfg.task.name in ("python", "command", "external"):
        return (f"store size: {what}, each with the time series the task returns (not measured: varisk does not "
                "call a user's task to validate it)")
    rng = np.random.default_rng(0)
    theta = make_policy(cfg.to_dict()["policy"]).sample(rng, 1)[0]
    series = build_task(task_spec(cfg)).rollout(theta, rng).series
    per = sum(np.asarray(v).nbytes + _PER_SERIES for v in series.values()) + _PER_ROLLOUT
    return (f"store size: about {_human(rows + (trials + evals) * per)} ({what} × {_human(per)} of time series "
            "each, measured on one rollout)")
