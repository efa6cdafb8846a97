"""What every command shares: error → exit-code mapping, consoles, progress reporting, JSON output."""

from __future__ import annotations

import functools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import typer

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

F = TypeVar("F", bound=Callable[..., Any])


def err_console() -> Any:
    from rich.console import Console

    return Console(stderr=True, highlight=False, soft_wrap=True)


def console() -> Any:
    """Standard output; when it is not a terminal (a pipe, a log), wide enough not to cut names."""
    from rich.console import Console

    return Console(highlight=False, width=None if sys.stdout.isatty() else 160)


def escape(text: str) -> str:
    from rich.markup import escape as _escape

    return _escape(text)


def guarded(fn: F) -> F:
    """Turn domain errors into clean exits: UserError → 2, Ctrl-C → 130, anything else → 1."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from varisk_cli.errors import UserError

        try:
            return fn(*args, **kwargs)
        except UserError as exc:
            # the message quotes what the user typed and names extras like 'varisk[dask]': never markup
            err_console().print(f"[bold red]error:[/] {escape(exc.render())}", markup=True)
            raise typer.Exit(EXIT_USAGE) from None
        except KeyboardInterrupt:
            err_console().print("interrupted: what finished before the interrupt is stored", markup=False)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except typer.Exit:
            raise
        except Exception as exc:
            import errno

            from varisk_cli.errors import StoreFull
            from varisk_cli.store.hdf5 import CorruptStore

            if isinstance(exc, CorruptStore) and not os.environ.get("VARISK_DEBUG"):
                err_console().print(f"[bold red]error:[/] RUN: a file of the run store is damaged: {escape(str(exc))}. "
                                    "`varisk verify RUN` lists every damaged file; `varisk repair RUN` (or "
                                    "`varisk run CONFIG --resume`) moves damaged files to the run's quarantine/ "
                                    "folder and rebuilds the index, and `--resume` redoes what they held.", markup=True)
                raise typer.Exit(EXIT_USAGE) from None
            if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
                exc = StoreFull(exc.filename or "a file")
            if isinstance(exc, StoreFull):
                # the store is as it was before the write that failed (only temporary files were written)
                err_console().print(f"[bold red]error:[/] {escape(str(exc))}", markup=True)
                raise typer.Exit(EXIT_FAILURE) from None
            if os.environ.get("VARISK_DEBUG"):
                raise
            err_console().print(f"[bold red]varisk failed:[/] {escape(f'{type(exc).__name__}: {exc}')}\n"
                                 "(set VARISK_DEBUG=1 for the traceback)")
            raise typer.Exit(EXIT_FAILURE) from None

    return wrapper  # type: ignore[return-value]


def note(message: str) -> None:
    """Tell the user something they should know that is not an error (on standard error)."""
    err_console().print(f"[bold yellow]note:[/] {escape(message)}", markup=True)


def json_text(obj: Any, indent: int | None = 2) -> str:
    """``obj`` as the JSON a command prints: UTF-8 text (κ, θ, ± as themselves, readable in a
    terminal), or ASCII escapes (``\\u03ba``) when standard output cannot encode it (a non-UTF-8
    locale, ``PYTHONIOENCODING=ascii``): the same JSON once parsed, where writing the characters
    would fail, or garble them under a lenient error handler."""
    obj = _strict(obj)
    text = json.dumps(obj, indent=indent, default=_default, ensure_ascii=False, allow_nan=False)
    if text.isascii() or _stdout_encodes(text):
        return text
    return json.dumps(obj, indent=indent, default=_default, allow_nan=False)


def _strict(obj: Any) -> Any:
    """``obj`` with every NaN or infinite float (numpy's too) as None: JSON has no NaN, and a strict
    parser (jq, JavaScript's JSON.parse, serde) refuses Python's ``NaN`` extension."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict(v) for v in obj]
    if type(obj).__module__ == "numpy":  # arrays and numpy scalars, without importing numpy here
        return _strict(_default(obj))
    return obj


def _stdout_encodes(text: str) -> bool:
    encoding = getattr(sys.stdout, "encoding", None)
    if not encoding:  # a text buffer (io.StringIO) holds any str
        return True
    try:
        text.encode(encoding)  # strict, whatever the stream's own error handler is
    except (UnicodeEncodeError, LookupError):
        return False
    return True


def print_json(obj: Any) -> None:
    """One JSON document on standard output, indented (`--json` of the commands that print results)."""
    sys.stdout.write(json_text(obj) + "\n")


def print_json_line(obj: Any) -> None:
    """One JSON object on one line (`ask --json`, `tell --json`: a script reads them line by line)."""
    sys.stdout.write(json_text(obj, indent=None) + "\n")


def _default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


@contextmanager
def progress_reporter(label: str, quiet: bool = False) -> Iterator[Callable[[int, int, str], None]]:
    """A `(done, total, message)` callback: a rich bar with ETA on a terminal, plain lines otherwise."""
    if quiet:
        yield lambda done, total, msg: None
        return
    if sys.stdout.isatty():
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.fields[msg]}"), TimeElapsedColumn(), TimeRemainingColumn()) as bar:
            tid = bar.add_task(label, total=None, msg="")

            def update(done: int, total: int, msg: str) -> None:
                bar.update(tid, completed=done, total=total, msg=msg)

            yield update
        return
    last = [0.0]

    def plain(done: int, total: int, msg: str) -> None:
        now = time.time()
        if now - last[0] >= 1.0 or done >= total:
            last[0] = now
            # an evaluation counts rollouts and says so in its message (offline.EVAL_UNIT); the rest, trials
            what = msg if msg.startswith("evaluation rollouts") else f"trials  {msg}"
            print(f"{label}: {done}/{total} {what}", flush=True)

    yield plain
