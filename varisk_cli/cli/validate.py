"""`varisk validate CFG`: print the resolved config, or every problem with its field path."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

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
    if as_json:
        print_json(cfg.to_dict())
    else:
        console().print(cfg.to_yaml(), markup=False, end="")
