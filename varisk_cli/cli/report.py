"""`varisk report RUN [RUN ...]`: terminal summary, PNG figures and one offline HTML page."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from varisk_cli.cli.common import console, guarded, print_json


@guarded
def command(
    runs: Annotated[list[Path], typer.Argument(help="One or more run folders.")],
    out: Annotated[Path | None, typer.Option("--out", help="Output folder (default: RUN/report, or report/ for several runs).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Summarise RUNS in the terminal and write figures + index.html."""
    from varisk_cli.report.build import build_report
    from varisk_cli.store.run import RunStore

    stores = [RunStore.open(r) for r in runs]
    target = out or (stores[0].dir / "report" if len(stores) == 1 else Path("report"))
    result = build_report(stores, target)
    if as_json:
        print_json(result)
        return
    from rich.table import Table

    c = console()
    for s in result["runs"]:
        if "name" not in s:
            continue
        t = Table(title=f"{s['name']} ({s['task']}, {s['algorithm']}, {s['n_trials']} trials, {s['failed']} failed)")
        for col in ("phase", "criterion", "trials", "failed", "mean cost", "min cost"):
            t.add_column(col)
        for p in s["phases"]:
            t.add_row(str(p["phase"]), p["criterion"], str(p["trials"]), str(p["failed"]),
                      "—" if p["mean_cost"] is None else f"{p['mean_cost']:.4g}", "—" if p["min_cost"] is None else f"{p['min_cost']:.4g}")
        c.print(t)
        if s["best"]:
            theta = ", ".join(f"{k}={v:.4g}" for k, v in s["best"]["theta"].items())
            c.print(f"best trial {s['best']['trial']}: cost {s['best']['cost']:.4g} at {theta}")
        chk = s.get("model_check") or {}
        if chk.get("warning"):
            c.print(f"[bold yellow]model check:[/] {chk['warning']}.")
        elif "coverage_2sd" in chk:
            c.print(f"model check ({chk['n']} held-out points): {chk['coverage_2sd']:.0%} within ± 2 sd, "
                    f"NLPD {chk['nlpd']:.3g} nats/point")
        for r in s.get("selections", []):
            theta = ", ".join(f"{k}={v:.4g}" for k, v in r["theta"].items())
            c.print(f"selection {r['selection']} ({r['label']}, {r['criterion']}, κ={r['kappa']:g}): {theta} "
                    f"→ predicted {r['pred_mean']:.4g} ± {r['pred_sd']:.3g}")
    c.print(f"report: {result['html']}")
