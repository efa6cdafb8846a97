"""Error types shared by every layer.

`UserError` is the one exception the CLI turns into a clean exit code 2: it always names the field
(or argument) that is wrong and says how to fix it. Everything else is a runtime failure (exit 1).
"""

from __future__ import annotations

from collections.abc import Iterable


class UserError(Exception):
    """An input the user can fix: a config field, a CLI argument, a run folder.

    Args:
        field: dotted path of the offending field or the CLI argument name (e.g. ``policy.bounds.t1``).
        message: what is wrong, in one sentence.
        fix: what to do about it, in one sentence.
        value: the value the user gave, if any (shown back to them).
    """

    def __init__(self, field: str, message: str, fix: str = "", value: object = None) -> None:
        self.field = field
        self.message = message
        self.fix = fix
        self.value = value
        super().__init__(self.render())

    def render(self) -> str:
        text = f"{self.field}: {self.message}"
        if self.value is not None:
            text += f" (got {self.value!r})"
        if self.fix:
            text += f"{' ' if text.endswith('?') else '. '}{self.fix[0].upper()}{self.fix[1:]}"
            if not text.endswith((".", "!", "?", ")")):
                text += "."
        return text


def did_you_mean(given: str, known: Iterable[str]) -> str:
    """`` — did you mean 'x'?`` for the known name closest to a misspelt ``given`` (difflib), else ""."""
    import difflib

    close = difflib.get_close_matches(str(given), [str(k) for k in known], n=1, cutoff=0.7)
    return f" — did you mean {close[0]!r}?" if close else ""


class InfeasibleTheta(UserError):
    """A policy parameter vector outside its bounds or violating a constraint (raised before simulating)."""


class ModelError(ValueError):
    """A model cannot be fitted or evaluated on the data given (e.g. NaN in y, empty data)."""


class RunInterrupted(KeyboardInterrupt):
    """varisk's own stop request (a second Ctrl-C during a run): passes through user code, which
    otherwise may raise anything, KeyboardInterrupt included, without stopping the run."""


class StoreFull(Exception):
    """The disk filled up while a file of the run store was written. The file was a temporary one
    and is deleted; the store is as it was before the write, so `--resume` continues it."""

    def __init__(self, path: object) -> None:
        self.path = path
        super().__init__(f"no space left on device while writing {path}; free space and --resume")
