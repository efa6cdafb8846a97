"""`varisk evaluate RUN --selection ID --repeats N`: new rollouts of chosen policies, with tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from varisk_cli.cli.common import console, guarded, note, print_json
from varisk_cli.errors import UserError


@guarded
def command(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    selection: Annotated[int | None, typer.Option("--selection", help="Selection id (see `varisk show RUN`).")] = None,
    theta: Annotated[list[str] | None, typer.Option("--theta", help="A policy as comma-separated values (repeatable).")] = None,
    repeats: Annotated[int, typer.Option("--repeats", min=1, max=100_000, help="New rollouts per policy.")] = 10,
    workers: Annotated[int, typer.Option("--workers", min=1, max=256, help="Worker processes.")] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print the statistics as JSON.")] = False,
    wait: Annotated[float, typer.Option("--wait", min=0, help="Seconds to wait for another writer of the run to finish.")] = 0.0,
    weight: Annotated[list[str] | None, typer.Option("--weight", help="Score under a reweighted cost term, term=w (repeatable; default: the selection's own weights, or the run's for --theta).")] = None,
) -> None:
    """Roll out selected policies again; report mean, sd, failures, Welch and F tests; store all.

    A selection made under reweighted costs (`reselect --weight`) is scored under those weights."""
    import numpy as np

    from varisk_cli.cli.reselect import parse_theta, parse_weights
    from varisk_cli.executors import make_executor
    from varisk_cli.offline import check_weights, evaluate_selection, evaluate_thetas
    from varisk_cli.store.lock import RunLock
    from varisk_cli.store.run import RunStore
    from varisk_cli.store.schema import LOCK

    if (selection is None) == (not theta):
        raise UserError("--selection/--theta", "give either --selection ID or one or more --theta", "e.g. --selection 0 --repeats 10")
    store = RunStore.open(run)
    weights = check_weights(store, parse_weights(weight or []) or None)
    if str(store.attrs.get("task")) == "external":
        _external(store, selection, theta, repeats, weights, as_json, wait)
        return
    ex = make_executor("process" if workers > 1 else "serial", workers)
    try:
        with RunLock(store.dir / LOCK, wait=wait, command="varisk evaluate", note=note):
            if selection is not None:
                store.selection(selection)
                eid = evaluate_selection(store, selection, repeats=repeats, executor=ex, weights=weights)
            else:
                thetas = np.array([parse_theta(t, store.theta_names) for t in theta or []])
                eid = evaluate_thetas(store, thetas, [f"θ{i}" for i in range(len(thetas))], repeats=repeats, executor=ex,
                                      weights=weights)
    finally:
        ex.close()
    ev = store.evaluation(eid)
    labels = json.loads(ev["labels"])
    tests = json.loads(ev["tests"])
    used = json.loads(ev["weights"]) if "weights" in ev else store.weights
    result = {"evaluation": eid, "weights": used, "policies": [
        {"label": lab, "theta": dict(zip(store.theta_names, map(float, ev["theta"][i]), strict=True)),
         "mean": float(ev["mean"][i]), "sd": float(ev["sd"][i]), "failed": int(ev["n_failed"][i]), "n": repeats}
        for i, lab in enumerate(labels)], "tests": tests}
    if as_json:
        print_json(result)
        return
    from rich.table import Table

    reweighted = "" if used == store.weights else " (cost weights " + ", ".join(f"{k}={v:g}" for k, v in used.items()) + ")"
    t = Table(title=f"evaluation {eid}: {repeats} new rollouts per policy{reweighted}")
    for col in ("policy", "θ", "mean", "sd", "failed"):
        t.add_column(col)
    for p in result["policies"]:
        t.add_row(p["label"], ", ".join(f"{v:.4g}" for v in p["theta"].values()), f"{p['mean']:.4g}", f"{p['sd']:.4g}", f"{p['failed']}/{repeats}")
    out = console()
    out.print(t)
    if tests:
        tt = Table(title="pairwise tests (Welch t on means, F on variances)")
        for col in ("a", "b", "Welch t", "p", "F", "p"):
            tt.add_column(col)
        for x in tests:
            tt.add_row(x["a"], x["b"], f"{x['welch_t']:.3g}", f"{x['welch_p']:.3g}", f"{x['f']:.3g}", f"{x['f_p']:.3g}")
        out.print(tt)


def _external(store: Any, selection: int | None, theta: list[str] | None, repeats: int,
              weights: dict[str, float] | None, as_json: bool, wait: float) -> None:
    """An external run's evaluation: its rollouts become pending trials that `varisk ask` hands out."""
    import numpy as np

    from varisk_cli.asktell import ExternalRun, advance, request_evaluation
    from varisk_cli.cli.reselect import parse_theta
    from varisk_cli.store.lock import RunLock
    from varisk_cli.store.schema import LOCK

    with RunLock(store.dir / LOCK, wait=max(wait, 1.0), command="varisk evaluate", note=note):
        run = ExternalRun(store)
        advance(run)
        learning = [i for i in store.pending_ids() if str(store.pending(i)["kind"]) == "learning"]
        if learning or run.counted_rows() < run.budget:
            raise UserError("RUN", f"the learning trials of {store.dir} are not all told yet",
                            "tell them first (varisk ask RUN hands them out); evaluate a complete run")
        if selection is not None:
            store.selection(selection)
            eid, ids = request_evaluation(run, sid=selection, repeats=repeats, weights=weights)
        else:
            thetas = np.array([parse_theta(t, store.theta_names) for t in theta or []])
            eid, ids = request_evaluation(run, thetas=thetas, labels=[f"θ{i}" for i in range(len(thetas))],
                                          repeats=repeats, weights=weights)
        advance(run)
    if as_json:
        print_json({"evaluation": eid, "pending": ids, "status": "waiting"})
        return
    console().print(f"evaluation {eid}: {len(ids)} rollouts are pending (trials {ids[0]}..{ids[-1]}); "
                    f"`varisk ask {store.dir}` hands them out, and the statistics are stored when all are told",
                    markup=False)
