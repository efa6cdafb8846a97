"""`varisk ask CONFIG|RUN [-n Q] [--json]`: the next trial(s) of an external run to perform."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from varisk_cli.cli.common import console, guarded, note, print_json_line

#: `--wait` default (asktell.LOCK_WAIT_S, kept here so `--help` imports nothing heavy)
WAIT_S = 120.0


@guarded
def command(
    target: Annotated[Path, typer.Argument(help="A config (YAML) with task `external` to start the run, or its run folder to continue it.")],
    overrides: Annotated[list[str] | None, typer.Argument(help="Overrides key.path=value of the config (as for `varisk run`).")] = None,
    n: Annotated[int, typer.Option("-n", min=1, max=10_000, help="Hand out Q trials at once (a batch: fantasies for bo/vbo, q perturbations for rssgd).")] = 1,
    seed: Annotated[int | None, typer.Option("--seed", min=0, help="Root seed (overrides `seed`) when the run is started.")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Run folder (default: output.dir/name).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object per trial, one per line; {\"status\": \"complete\"} when nothing is left.")] = False,
    wait: Annotated[float, typer.Option("--wait", min=0, help="Seconds to wait for another writer of the run (a tell, an evaluate).")] = WAIT_S,
) -> None:
    """Print the next trial to perform (θ, seed, phase, criterion); asking again returns the same pending trial."""
    from varisk_cli.asktell import ask
    from varisk_cli.errors import UserError

    cfg = None
    run_dir = target
    if not target.exists():
        raise UserError("TARGET", f"{target} does not exist", "give a config file (YAML) with task `external`, or the "
                        "folder of a run it started (`varisk ls` lists runs)")
    if target.is_file() and target.name != "run.h5":
        from varisk_cli.cli.run import _invocation
        from varisk_cli.config import load_config
        from varisk_cli.runner import run_dir_for

        extra = list(overrides or []) + ([f"seed={seed}"] if seed is not None else [])
        cfg = load_config(target, extra)
        run_dir = run_dir_for(cfg, out)
        invocation = _invocation(target, extra)
    else:
        if target.name == "run.h5":
            run_dir = target.parent
        if overrides or seed is not None or out is not None:
            raise UserError("overrides", "a run's config is fixed when it starts", "give overrides, --seed and --out "
                            "with the config (varisk ask CONFIG ...), or none with the run folder")
        invocation = {}
    trials, run = ask(run_dir, n, cfg=cfg, wait=wait, note=note, invocation=invocation)
    store = run.store
    status = str(store.attrs.get("status"))
    if as_json:
        if trials:
            for t in trials:
                print_json_line(t.to_json(store.theta_names))
        elif status == "complete":
            print_json_line({"status": "complete"})
        else:
            print_json_line({"status": "waiting", "reason": run.why_none})
        return
    c = console()
    if not trials:
        if status == "complete":
            c.print(f"{store.dir}: complete, nothing left to ask. next: varisk report {store.dir}", markup=False)
        else:
            c.print(f"{store.dir}: no trial to hand out now: {run.why_none}", markup=False)
        return
    for t in trials:
        _print(c, t.to_json(store.theta_names), store.dir, store.term_names)
    if run.why_none and len(trials) < n:
        c.print(f"(fewer than {n}: {run.why_none})", markup=False)


def _print(c: Any, t: dict[str, Any], run: Path, terms: list[str]) -> None:
    if t["kind"] == "learning":
        what = f"learning, phase {t['phase']} ({t['criterion']})"
    else:
        what = (f"evaluation {t['evaluation']} of selection {t['selection']}, {t['label']}, "
                f"repeat {t['repeat']} of {t['repeats']}")
    c.print(f"trial {t['trial']}: {what}, seed {t['seed']}", markup=False)
    for k, v in t["theta"].items():
        c.print(f"    {k} = {v:.6g}", markup=False)
    told = " ".join(f"--term {k}=VALUE" for k in terms)
    c.print(f"  tell it: varisk tell {run} {t['trial']} {told}   (or --abandon if it produced no cost)", markup=False)
