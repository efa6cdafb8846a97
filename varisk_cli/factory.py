"""Build library objects (policy, task, algorithm) from a resolved config or its plain parts.

`TaskSpec` is the picklable description of a task that executors ship to worker processes;
`build_task` turns it back into an object (cached per process, so workers build once).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from varisk_cli.algorithms.base import Algorithm, PhaseSpec
from varisk_cli.policies.base import Policy
from varisk_cli.tasks.base import Task


@dataclass(frozen=True)
class TaskSpec:
    """Everything needed to rebuild a task in another process (JSON text keeps it hashable)."""

    task: str
    params_json: str
    policy_json: str


def task_spec(cfg: Any) -> TaskSpec:
    import json

    d = cfg.to_dict()
    # the policy's bounds keep their config order: it is the order of θ (spline, exponential check it)
    return TaskSpec(d["task"]["name"], json.dumps(d["task"]["params"], sort_keys=True), json.dumps(d["policy"]))


def make_policy(policy: dict[str, Any]) -> Policy:
    from varisk_cli.policies.registry import get_policy_class

    cls = get_policy_class(policy["kind"])
    return cls({k: tuple(v) for k, v in policy["bounds"].items()}, **policy.get("settings", {}))


def make_params(task_cls: type[Task], params: dict[str, Any]) -> Any:
    fields = {f.name for f in dataclasses.fields(task_cls.Params)}
    return task_cls.Params(**{k: tuple(v) if isinstance(v, list) else v for k, v in params.items() if k in fields})


@lru_cache(maxsize=8)
def build_task(spec: TaskSpec) -> Task:
    import json

    from varisk_cli.tasks.registry import get_task_class

    cls = get_task_class(spec.task)
    return cls(make_params(cls, json.loads(spec.params_json)), make_policy(json.loads(spec.policy_json)))


def phase_specs(cfg: Any) -> list[PhaseSpec]:
    out = []
    for i, ph in enumerate(cfg.to_dict()["algorithm"]["phases"]):
        settings = {k: v for k, v in ph.items() if k not in ("criterion", "trials")}
        out.append(PhaseSpec(i, ph["criterion"], int(ph["trials"]), settings))
    return out


def make_algorithm(cfg: Any, policy: Policy) -> Algorithm:
    from varisk_cli.algorithms.registry import get_algorithm_class

    alg = cfg.to_dict()["algorithm"]
    settings = {k: v for k, v in alg.items() if k not in ("name", "phases")}
    return get_algorithm_class(alg["name"])(policy, settings, phase_specs(cfg))
