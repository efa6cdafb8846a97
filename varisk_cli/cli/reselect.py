"""`varisk reselect RUN --kappa K`: choose policies offline from stored data, no new rollouts."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer

from varisk_cli.cli.common import console, escape, guarded, print_json
from varisk_cli.errors import UserError

#: Most κ values one reselect takes: each is an optimisation, and a selection file holds them all.
MAX_KAPPAS = 1000


def parse_kappas(values: list[str]) -> list[float]:
    """``2``, ``-2,0,2`` or ``start:stop:count`` (inclusive, evenly spaced), repeatable; at most
    `MAX_KAPPAS` values in all."""
    out: list[float] = []
    for raw in values:
        for part in raw.split(","):
            part = part.strip()
            try:
                if ":" in part:
                    a, b, n = part.split(":")
                    count = int(n)
                    if count < 1:
                        raise ValueError
                    if len(out) + count > MAX_KAPPAS:
                        raise UserError("--kappa", f"at most {MAX_KAPPAS} κ values per reselect",
                                        "use a coarser sweep (e.g. -2:2:41), or several reselects", raw)
                    lo, hi = float(a), float(b)
                    out += [lo + (hi - lo) * i / max(count - 1, 1) for i in range(count)]
                else:
                    out.append(float(part))
            except ValueError:
                raise UserError("--kappa", "κ must be a number, a list a,b,c or a range start:stop:count",
                                "e.g. --kappa 2, --kappa -2,0,2 or --kappa -2:2:9", raw) from None
    if not out or not all(math.isfinite(k) for k in out):
        raise UserError("--kappa", "κ must be finite", "e.g. --kappa -2:2:9", values)
    if len(out) > MAX_KAPPAS:
        raise UserError("--kappa", f"at most {MAX_KAPPAS} κ values per reselect (got {len(out)})",
                        "use a coarser sweep, or several reselects")
    return out


def parse_weights(values: list[str]) -> dict[str, float]:
    out = {}
    for raw in values:
        name, sep, w = raw.partition("=")
        try:
            if not sep or not name:
                raise ValueError
            out[name.strip()] = float(w)
        except ValueError:
            raise UserError("--weight", "a weight must look like term=number", "e.g. --weight energy=10", raw) from None
    return out


def parse_theta(raw: str, names: list[str]) -> list[float]:
    try:
        vals = [float(x) for x in raw.split(",")]
    except ValueError:
        raise UserError("--center/--theta", "θ must be comma-separated numbers", f"give {len(names)} values for {names}", raw) from None
    if len(vals) != len(names):
        raise UserError("--center/--theta", f"θ needs {len(names)} values ({', '.join(names)})", "give one per parameter", raw)
    return vals


@guarded
def command(
    run: Annotated[Path, typer.Argument(help="Run folder.")],
    kappa: Annotated[list[str] | None, typer.Option("--kappa", help="Risk factor(s): 2 | -2,0,2 | -2:2:9 = 9 values from -2 to 2, both included (start:stop:count; not `run -m`'s integer start:stop, which excludes stop); cb and gamma_approx need it.")] = None,
    criterion: Annotated[str, typer.Option("--criterion", help="cb | cvar | var | gamma_approx | pi | sharpe | mean.")] = "cb",
    alpha: Annotated[float | None, typer.Option("--alpha", help="VaR/CVaR level α in (0, 1), default 0.9: cvar averages the worst 1 − α of outcomes.")] = None,
    spread: Annotated[str | None, typer.Option("--spread", help="What cb/var/cvar price: total (thesis, default), noise (outcomes only, not the model's uncertainty) or supported (outcomes, with the log noise at its one-sided bound: a risk-seeker counts only spread the data support).")] = None,
    weight: Annotated[list[str] | None, typer.Option("--weight", help="Reweight a cost term, term=w (repeatable); refits the model.")] = None,
    local: Annotated[bool, typer.Option("--local", help="Optimise locally around --center (Alg. 4).")] = False,
    center: Annotated[str, typer.Option("--center", help="`best` (lowest-cost trial), `final` (RSSGD's learned policy) or θ as comma-separated values.")] = "best",
    radius: Annotated[float | None, typer.Option("--radius", help="Neighbourhood radius ε in unit-scaled parameter space.")] = None,
    widen: Annotated[bool, typer.Option("--widen", help="With --local: if fewer than the 5 trials Alg. 4 needs lie within --radius, use the 5th-nearest trial's distance instead (stored and printed).")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the selection as JSON.")] = False,
) -> None:
    """Re-select θ* for each κ from RUN's stored data; the result is stored under selections/."""
    import numpy as np

    from varisk_cli.api import reselect_record
    from varisk_cli.criteria import CRITERIA
    from varisk_cli.offline import reselect_run
    from varisk_cli.store.run import RunStore

    kappas = parse_kappas(kappa) if kappa else []
    from varisk_cli.criteria import SPREADS
    from varisk_cli.modelling import check_criterion

    if criterion == "gamma":
        check_criterion(criterion, "--criterion")  # explains why the exact γ is gone
    if alpha is not None and not 0.0 < alpha < 1.0:
        raise UserError("--alpha", "the VaR/CVaR level must lie strictly between 0 and 1",
                        "e.g. --alpha 0.9 (the worst 10 % of outcomes)", alpha)
    if spread is not None and spread not in SPREADS:
        raise UserError("--spread", f"unknown spread {spread!r}", f"choose one of: {', '.join(SPREADS)}", spread)
    choices = [c for c in CRITERIA if CRITERIA[c].sense == "min"] + ["pi"]
    if criterion not in choices:
        raise UserError("--criterion", f"cannot select policies by {criterion!r}", f"use one of: {', '.join(sorted(set(choices)))}", criterion)
    store = RunStore.open(run)
    weights = parse_weights(weight or [])
    c = None
    if local:
        if center == "final":  # the algorithm's learned policy (RSSGD's last update), thesis 5.3.2
            from varisk_cli.offline import final_rssgd_policy

            c = final_rssgd_policy(store)
            if c is None:
                raise UserError("--center", "the run has no final RSSGD policy", "give --center best or θ values", center)
        elif center == "best":
            # "best" under the costs this selection uses: --weight'ed ones when given
            from varisk_cli.offline import check_weights

            cost = store.history(weights=check_weights(store, weights or None)).cost
            if not np.isfinite(cost).any():
                raise UserError("--center", "the run has no trial with a finite cost", "give --center as θ values")
            c = store.trials()["theta"][int(np.nanargmin(cost))]
        else:
            from varisk_cli.factory import make_policy
            from varisk_cli.offline import stored_config

            c = np.array(parse_theta(center, store.theta_names))
            why = make_policy(stored_config(store).to_dict()["policy"]).violation(c)
            if why:
                raise UserError("--center", f"the centre is not a feasible policy of this run: {why}",
                                "give θ inside the run's bounds (`varisk show RUN --config`), or --center best", center)
        if radius is None or not (radius > 0 and math.isfinite(radius)):
            raise UserError("--radius", "--local needs a positive neighbourhood radius", "e.g. --radius 0.2 (unit-scaled)", radius)
    elif center != "best":
        raise UserError("--center", "--center only applies with --local", "add --local or drop --center", center)
    elif radius is not None:
        raise UserError("--radius", "--radius only applies with --local", "add --local or drop --radius")
    elif widen:
        raise UserError("--widen", "--widen only applies with --local", "add --local or drop --widen")
    sid = reselect_run(store, kappas=kappas, criterion=criterion, weights=weights or None, local=local,
                       center=c, radius=radius, alpha=alpha, spread=spread, widen=widen)
    record = reselect_record(store, sid, criterion=criterion, local=local, weights=weights)
    rows: list[dict[str, Any]] = record["rows"]
    if as_json:
        print_json(record)
        return
    from rich.table import Table

    where = (f", local: {record['n_data']} trials within unit radius {record['radius']:.4g}" if local
             else f", fitted on {record['fitted_on']} of {record['n_trials']} trials")
    if weights:
        where += ", weights " + ", ".join(f"{k}={v:g}" for k, v in weights.items())
    t = Table(title=f"selection {sid} of {store.dir} ({rows[0]['what'] if len(rows) == 1 else criterion}{where})")
    t.add_column("κ")
    for n in store.theta_names:
        t.add_column(n)
    t.add_column("predicted mean")
    t.add_column("predicted sd")
    value = criterion in ("var", "cvar")  # a VaR/CVaR pick shows its value: κ is not its parameter
    if value:
        t.add_column(f"{criterion.upper() if criterion == 'var' else 'CVaR'} (α={alpha if alpha is not None else 0.9:g})")
    for r in rows:
        t.add_row("—" if math.isnan(r["kappa"]) else f"{r['kappa']:g}", *[f"{v:.4g}" for v in r["theta"].values()], f"{r['pred_mean']:.4g}", f"{r['pred_sd']:.4g}",
                  *([f"{r['value']:.4g}"] if value else []))
    out = console()
    out.print(t)
    for r in rows:
        if r["extrapolates"]:
            at = "" if math.isnan(r["kappa"]) else f" at κ={r['kappa']:g}"
            out.print(f"[bold yellow]! extrapolated{at}:[/] {escape(r['extrapolates'])}; the predicted mean and sd there "
                      "are the model's guess, not evidence — evaluate the pick before trusting it.")
    from varisk_cli.models.check import flat_mean_warning

    flat = flat_mean_warning(record.get("mean_share"))
    if flat:
        out.print(f"[bold yellow]warning:[/] {flat}.")
    out.print(f"stored as selection {sid}; evaluate it with: varisk evaluate {store.dir} --selection {sid} --repeats 10")
