"""`--json` prints UTF-8 (κ, θ, — as themselves, not ``\\u03ba``) on every command, through one helper
(`varisk_cli.cli.common.json_text`), and falls back to ASCII escapes — the same JSON once parsed —
where standard output cannot encode them; a non-UTF-8 locale crashes no command."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from varisk_cli.api import external_run
from varisk_cli.cli import common
from varisk_cli.cli.app import app

from helpers import REPO, write_config

runner = CliRunner()
NOTE = "Akku 80 % — θ nachgestellt"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An external run whose learning is told (each trial with a non-ASCII note) and whose next
    ask hands out the evaluation rollout labelled κ=2."""
    folder = tmp_path_factory.mktemp("json")
    cfg = write_config(folder, name="e", task={"name": "external", "params": {"terms": ["energy"]}},
                       algorithm={"name": "random", "phases": [{"criterion": "random", "trials": 2}]},
                       evaluation={"kappas": [2.0], "repeats": 1})
    ext = external_run(cfg)
    for i in range(2):
        (t,) = ext.ask()
        ext.tell(t["trial"], terms={"energy": 1.0 + 0.5 * i + t["theta"]["x"]}, note=NOTE)
    return ext.path


def _stdout(*args: str) -> str:
    res = runner.invoke(app, list(args))
    assert res.exit_code == 0, res.output
    return res.stdout


def _strings(obj: Any) -> set[str]:
    """Every string of a parsed JSON document, keys included."""
    if isinstance(obj, dict):
        return set(obj).union(*(_strings(v) for v in obj.values()))
    if isinstance(obj, list):
        return set().union(*(_strings(v) for v in obj))
    return {obj} if isinstance(obj, str) else set()


@pytest.mark.parametrize("args, expected", [
    (["ask", "{run}", "--json"], "κ=2"),  # the evaluation rollout's label
    (["show", "{run}", "--trial", "1", "--json"], NOTE),  # the note told with the trial
    (["reselect", "{run}", "--kappa", "1", "--json"], "cb κ=1"),
    (["report", "{run}", "--out", "{tmp}/rep", "--json"], "CB κ=2"),
], ids=["ask", "show", "reselect", "report"])
def test_json_is_printed_as_utf8_and_parses(run: Path, tmp_path: Path, args: list[str], expected: str) -> None:
    out = _stdout(*[a.format(run=run, tmp=tmp_path) for a in args])
    assert "\\u" not in out and expected in out  # κ, — and θ as themselves, no escapes
    assert expected in _strings(json.loads(out))


def test_json_text_escapes_what_stdout_cannot_encode(monkeypatch: pytest.MonkeyPatch) -> None:
    obj = {"label": "κ=2", "note": "café"}
    for encoding, errors in (("ascii", "strict"), ("ascii", "backslashreplace"), ("latin-1", "strict")):
        monkeypatch.setattr(sys, "stdout", io.TextIOWrapper(io.BytesIO(), encoding=encoding, errors=errors))
        text = common.json_text(obj, indent=None)
        # JSON's own escapes, never the stream's (`\xe9` would not be JSON)
        assert text == '{"label": "\\u03ba=2", "note": "caf\\u00e9"}' and json.loads(text) == obj
    monkeypatch.setattr(sys, "stdout", io.TextIOWrapper(io.BytesIO(), encoding="utf-8"))
    assert common.json_text(obj, indent=None) == '{"label": "κ=2", "note": "café"}'
    monkeypatch.setattr(sys, "stdout", io.StringIO())  # a text buffer without an encoding holds any str
    assert "κ" in common.json_text(obj)


def _varisk(args: list[str], **env: str) -> subprocess.CompletedProcess[bytes]:
    """`python -m varisk_cli ARGS` under exactly the locale variables given (none inherited)."""
    base = {k: v for k, v in os.environ.items()
            if not k.startswith(("LC_", "LANG", "PYTHONIOENCODING", "PYTHONUTF8", "PYTHONCOERCECLOCALE"))}
    base["PYTHONPATH"] = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "varisk_cli", *args], env={**base, **env}, capture_output=True,
                          timeout=120)


def test_the_c_locale_prints_utf8(run: Path) -> None:
    """Python 3.11 under LC_ALL=C (PYTHONIOENCODING unset) coerces the locale to C.UTF-8 or turns
    UTF-8 mode on (PEP 538 / 540): standard output is UTF-8, so the JSON carries κ as itself."""
    res = _varisk(["ask", str(run), "--json"], LC_ALL="C")
    assert res.returncode == 0, res.stderr.decode()
    assert "κ=2".encode() in res.stdout and json.loads(res.stdout.decode())["label"] == "κ=2"


def test_an_ascii_locale_gets_escapes_and_no_crash(run: Path) -> None:
    """With coercion and UTF-8 mode off, LC_ALL=C is ASCII: `--json` escapes (the same JSON once
    parsed), and the human output prints ``\\u03ba`` where it failed with exit 1 after the ask."""
    ascii_env = {"LC_ALL": "C", "PYTHONCOERCECLOCALE": "0", "PYTHONUTF8": "0"}
    res = _varisk(["ask", str(run), "--json"], **ascii_env)
    assert res.returncode == 0, res.stderr.decode()
    assert res.stdout.isascii() and b"\\u03ba=2" in res.stdout
    assert json.loads(res.stdout.decode("ascii"))["label"] == "κ=2"
    res = _varisk(["ask", str(run)], **ascii_env)
    assert res.returncode == 0, res.stderr.decode()
    assert b"\\u03ba=2" in res.stdout and b"Traceback" not in res.stderr


def _refuse_constant(name: str) -> None:
    raise ValueError(f"not JSON: {name}")


def test_json_has_no_nan_or_infinity(run: Path) -> None:
    """NaN and ±inf (a κ that is not set, an error row's cost) print as null: strict parsers refuse
    Python's NaN/Infinity extension."""
    import numpy as np

    text = common.json_text({"kappa": float("nan"), "cost": np.float64("inf"), "theta": np.array([0.5, np.nan]),
                             "rows": [(1.0, float("-inf"))], "label": "κ=2"})
    assert json.loads(text, parse_constant=_refuse_constant) == {
        "kappa": None, "cost": None, "theta": [0.5, None], "rows": [[1.0, None]], "label": "κ=2"}
    out = CliRunner().invoke(app, ["show", str(run), "--trial", "0", "--json"])
    assert out.exit_code == 0, out.output
    json.loads(out.output, parse_constant=_refuse_constant)
