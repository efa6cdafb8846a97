"""`varisk --help`, `--version` and shell completion import no heavy library (issue 25).

Start-up time is what every tab of shell completion pays, so the CLI app and each command module
keep their heavy imports inside the command functions. This test checks `sys.modules`, not a time:
in a fresh interpreter, importing the app and running `--help`, `--version` or a completion request
must leave every module named below unimported. A command added later that imports one of them at
module level fails here; move the import into the function that needs it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

#: Third-party libraries too heavy for start-up (each costs 20-600 ms to import). pydantic is not
#: among them: typer itself coerces every parsed parameter through a pydantic TypeAdapter, so a
#: completion request or a command's --help imports it whatever varisk does (~40 ms); varisk's own
#: pydantic models (`varisk_cli.config`) are forbidden below.
FORBIDDEN_LIBRARIES = (
    "numpy", "scipy", "h5py", "mujoco", "numba", "llvmlite", "matplotlib", "dask", "distributed", "pandas", "nlopt", "cma",
    "yaml", "torch", "botorch",
)
#: varisk's own layers that pull those libraries in (the models, the math, the store, the simulator).
FORBIDDEN_VARISK = (
    "varisk_cli.models", "varisk_cli.modelling", "varisk_cli.criteria", "varisk_cli.optim",
    "varisk_cli.algorithms", "varisk_cli.selection", "varisk_cli.evaluation", "varisk_cli.config",
    "varisk_cli.store", "varisk_cli.sim", "varisk_cli.tasks", "varisk_cli.report", "varisk_cli.runner",
    "varisk_cli.offline", "varisk_cli.api", "varisk_cli.executors", "varisk_cli.policies",
)

ROOT = Path(__file__).resolve().parents[2]

# Runs `main()` with the given argv (and environment) and prints the imported modules as JSON on
# stderr's last line, after typer's SystemExit.
_PROBE = """
import json, sys
sys.argv = ["varisk", *json.loads(sys.argv[1])]
try:
    if sys.argv[1:] == ["--import-only"]:
        import varisk_cli.cli.app
    else:
        from varisk_cli.cli.app import main
        main()
except SystemExit:
    pass
sys.stderr.write("\\n" + json.dumps(sorted(sys.modules)) + "\\n")
"""


def _imported(args: list[str], env: dict[str, str] | None = None) -> tuple[set[str], str]:
    full_env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    res = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(args)], capture_output=True, text=True,
                         env=full_env, cwd=ROOT, timeout=60)
    return set(json.loads(res.stderr.strip().splitlines()[-1])), res.stdout


def _heavy(modules: set[str]) -> list[str]:
    return sorted(m for m in modules
                  if m.split(".")[0] in FORBIDDEN_LIBRARIES
                  or any(m == v or m.startswith(v + ".") for v in FORBIDDEN_VARISK))


@pytest.mark.parametrize("args,env,expect", [
    (["--import-only"], None, ""),
    (["--help"], None, "reselect"),
    (["--version"], None, "varisk "),
    ([], {"_VARISK_COMPLETE": "complete_bash", "COMP_WORDS": "varisk re", "COMP_CWORD": "1"}, "reselect"),
    ([], {"_VARISK_COMPLETE": "complete_bash", "COMP_WORDS": "varisk reselect --ka", "COMP_CWORD": "2"},
     "--kappa"),
], ids=["import", "help", "version", "complete-command", "complete-option"])
def test_start_up_imports_no_heavy_module(args: list[str], env: dict[str, str] | None, expect: str) -> None:
    modules, out = _imported(args, env)
    assert "varisk_cli.cli.app" in modules
    assert expect in out
    assert not _heavy(modules), (
        f"start-up imported {_heavy(modules)}: import them inside the command function that needs them")


def test_the_probe_sees_a_heavy_import() -> None:
    """The check can fail: a command that runs sees numpy and the config layer imported."""
    modules, _ = _imported(["validate", "--help"])
    assert not _heavy(modules)
    modules, _ = _imported(["reselect", "--help"])
    assert not _heavy(modules)
    modules, _ = _imported(["tasks"])
    assert "numpy" in _heavy(modules)
