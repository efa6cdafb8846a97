"""Child processes that cannot outlive varisk: a pool worker, a `command` task's simulator.

What is guaranteed, on Linux:

* ``die_with_parent(sig, parent)``: this process receives ``sig`` when the thread that started it
  exits (``prctl(PR_SET_PDEATHSIG)``); if the parent is already gone it exits at once. Elsewhere
  it does nothing (no portable equivalent).
* `run`: the command runs in a new session (its own process group), so a Ctrl-C in the terminal
  does not reach it (varisk's first Ctrl-C finishes the trial in flight, then stops) and one
  signal reaches every process it started. It receives SIGTERM if the process that started it
  dies (even by ``kill -9``), and when it ends, times out or varisk stops, every process left in
  its group is killed with SIGKILL. Not guaranteed: a process the command moved out of its group
  (``setsid``, a daemon) after varisk was killed -9, since nothing of varisk is left to kill it.

Both pipes are drained while the command runs (threads), so a command that writes megabytes to
stderr before it answers on stdout cannot deadlock with varisk.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import IO

#: prctl option number (linux/prctl.h).
PR_SET_PDEATHSIG = 1
#: Seconds to wait for the pipes to close after the group was killed (an escaped process may hold them).
DRAIN_SECONDS = 5.0


def _load_prctl() -> Callable[..., int] | None:
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        prctl: Callable[..., int] = ctypes.CDLL(None, use_errno=True).prctl
        return prctl
    except (OSError, AttributeError):
        return None


# Resolved once in the parent: the child between fork and exec should only call it, not look it up.
_PRCTL = _load_prctl()


def die_with_parent(sig: int, parent: int) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent thread exits (see module)."""
    if _PRCTL is not None:
        _PRCTL(PR_SET_PDEATHSIG, int(sig))
    if os.getppid() != parent:  # the parent died before the request was in place
        os._exit(1)


def kill_group(pgid: int) -> None:
    """SIGKILL every process in group ``pgid``; nothing if the group is empty.

    Called on a group whose leader varisk started: while any member lives the kernel does not
    hand its id to a new process, so this cannot reach an unrelated group (once none lives, only
    a process given the same pid after the pid counter wrapped round could make itself leader).
    """
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


@dataclass(frozen=True)
class Finished:
    """How a command ended: ``returncode`` (negative: killed by that signal), its output, and
    whether varisk killed it at the timeout."""

    returncode: int
    stdout: bytes
    stderr: bytes
    timed_out: bool


def _drain(pipe: IO[bytes], into: list[bytes]) -> None:
    with pipe:
        while chunk := os.read(pipe.fileno(), 1 << 16):
            into.append(chunk)


def _feed(pipe: IO[bytes], data: bytes) -> None:
    try:
        with pipe:
            pipe.write(data)
    except OSError:  # the command exited without reading its input: its answer will tell
        pass


def run(argv: Sequence[str], *, stdin: bytes, cwd: str, env: Mapping[str, str], timeout: float) -> Finished:
    """Run ``argv`` in ``cwd`` with ``env``, write ``stdin`` and close it, wait at most ``timeout``
    seconds for it to exit; then every process left in its group is killed (see the module docstring).

    The pipes are drained by threads while varisk waits for the command itself, not for the end
    of its output: a helper the command left running with the command's stdout open is killed
    with the group instead of holding the episode up to its timeout.

    Raises OSError when the command cannot be started (not found, not executable).
    """
    parent = os.getpid()
    proc = subprocess.Popen(list(argv), cwd=cwd, env=dict(env), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=lambda: die_with_parent(signal.SIGTERM, parent))
    assert proc.stdin is not None and proc.stdout is not None and proc.stderr is not None
    out: list[bytes] = []
    err: list[bytes] = []
    threads = [threading.Thread(target=_feed, args=(proc.stdin, stdin), daemon=True),
               threading.Thread(target=_drain, args=(proc.stdout, out), daemon=True),
               threading.Thread(target=_drain, args=(proc.stderr, err), daemon=True)]
    for t in threads:
        t.start()
    timed_out = False
    try:
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
    finally:  # leftovers of a finished command, everything at the timeout or on Ctrl-C
        kill_group(proc.pid)
        if proc.returncode is None:
            proc.kill()
            proc.wait()
    for t in threads:  # the pipes close once the group is gone (unless a process escaped it)
        t.join(DRAIN_SECONDS)
    return Finished(int(proc.returncode), b"".join(list(out)), b"".join(list(err)), timed_out)
