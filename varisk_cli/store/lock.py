"""Who may write a run: the run lock (one run/resume/evaluate at a time) and the index lock.

Both are ``flock`` locks, which the kernel drops when their process dies, so ``kill -9`` never
leaves a run locked:

* ``RunLock`` (``<run>/.lock``) is held for the whole of `varisk run`, `--resume`, `--force` and
  `varisk evaluate`. The file holds ``{"pid", "host", "since", "command"}`` for the messages; the
  lock itself is the ``flock``. A ``.lock`` file that nobody holds is stale and is taken over
  (the caller is told): its writer was killed, or its pid now belongs to a process started after
  the lock was written. The one case that is respected without an ``flock`` is a live process on
  this host that started before the lock was written (a writer of a varisk that predates flock).
* ``IndexLock`` (``<run>/.index.lock``) is held for milliseconds around every change of
  ``run.h5`` and the id allocation of selections and evaluations, so `varisk reselect` can store
  a selection while a run appends shards. It is never removed.

A second writer waits up to ``wait`` seconds for the lock, then stops with a message (exit 2).

Readers ask `run_lock_held` whether a live process holds a run's lock (what tells a run that is
``running`` from one that was interrupted); it probes with a shared ``flock`` for an instant and
never writes the file, and a writer refused during that instant retries (the file then names a
dead holder, see `_dead_holder`).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from varisk_cli.errors import UserError

Note = Callable[[str], None]
#: How long an index change may keep another writer waiting before it is reported as stuck.
INDEX_WAIT_S = 120.0
#: How long past its wait a refused writer keeps trying while the holder's info is empty or
#: unreadable: a holder writes it just after its flock, and the refusal should name it.
INFO_SETTLE_S = 1.0


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def process_start_time(pid: int) -> float | None:
    """Start time of a process (seconds since the epoch) from /proc, or None where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        btime = next(int(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                     if line.startswith("btime"))
    except (OSError, StopIteration, ValueError, IndexError):
        return None
    fields = stat.rsplit(")", 1)[-1].split()
    try:
        return btime + int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (IndexError, ValueError):
        return None


def _read_info(fd: int) -> dict[str, Any] | None:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        raw = os.read(fd, 65536)
        info = json.loads(raw.decode()) if raw.strip() else None
    except (OSError, ValueError, UnicodeDecodeError):
        return {"unreadable": True}
    return dict(info) if isinstance(info, dict) else ({"unreadable": True} if info is not None else None)


def _legacy_holder(info: dict[str, Any] | None) -> bool:
    """A live local process that started before it wrote the lock and holds no flock on it."""
    if not info or info.get("host") != socket.gethostname():
        return False
    try:
        pid, since = int(info.get("pid", 0)), float(info.get("since", 0.0))
    except (TypeError, ValueError):
        return False
    if pid == os.getpid() or not _alive(pid):
        return False
    start = process_start_time(pid)
    return start is None or start <= since + 1.0


def _dead_holder(info: dict[str, Any] | None) -> bool:
    """The file names a process on this host that is gone: whoever blocked the flock is a reader's
    `run_lock_held` probe (or a holder between its flock and writing its info), not that process."""
    if not info or info.get("host") != socket.gethostname():
        return False
    try:
        return not _alive(int(info.get("pid", 0)))
    except (TypeError, ValueError):
        return False


def run_lock_held(path: Path) -> bool:
    """Whether a live process holds the run lock ``path`` (``<run>/.lock``), without taking it.

    A shared ``flock`` probe (released at once; a missing file is never created), plus the one
    holder `RunLock` respects without a ``flock``: a live local writer that predates ``flock``.
    """
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return False
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        except OSError:
            return False
        fcntl.flock(fd, fcntl.LOCK_UN)
        return _legacy_holder(_read_info(fd))
    finally:
        os.close(fd)


def _describe(info: dict[str, Any] | None) -> str:
    if not info or info.get("unreadable"):
        return "another process"
    since = info.get("since")
    when = time.strftime(" since %Y-%m-%d %H:%M:%S", time.localtime(float(since))) if isinstance(since, (int, float)) else ""
    cmd = f" ({info['command']})" if info.get("command") else ""
    return f"process {info.get('pid')} on {info.get('host')}{cmd}{when}"


class RunLock:
    """Context manager; ``acquire()`` raises UserError when a live writer keeps it past ``wait`` s."""

    def __init__(self, path: Path, *, wait: float = 0.0, command: str = "", note: Note | None = None) -> None:
        self.path = Path(path)
        self.wait = max(0.0, float(wait))
        self.command = command
        self.note = note
        self.held = False
        self._fd: int | None = None

    def holder(self) -> dict[str, Any] | None:
        try:
            return dict(json.loads(self.path.read_text()))
        except (OSError, ValueError, TypeError):
            return None

    def _try_once(self) -> tuple[bool, dict[str, Any] | None]:
        """(acquired, holder info). Takes over a stale lock file."""
        try:
            fd = os.open(str(self.path), os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise UserError("RUN", f"cannot open the lock file {self.path}: {exc.strerror or exc}",
                            "check that you may write to the run folder") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            info = _read_info(fd)
            os.close(fd)
            return False, info
        try:
            same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
        except FileNotFoundError:
            same = False
        if not same:  # the previous holder removed the file between our open and our flock
            os.close(fd)
            return False, {"retry": True}
        info = _read_info(fd)
        if _legacy_holder(info):
            os.close(fd)
            return False, info
        if info and info.get("pid") != os.getpid() and self.note is not None:
            why = "it could not be read" if info.get("unreadable") else "that writer is gone"
            self.note(f"took over the stale lock {self.path} of {_describe(info)}: {why}")
        me = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time(), "command": self.command}
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, json.dumps(me).encode())
        os.fsync(fd)
        self._fd = fd
        return True, me

    def acquire(self) -> RunLock:
        deadline = time.monotonic() + self.wait
        while True:
            ok, info = self._try_once()
            if ok:
                self.held = True
                return self
            if info and info.get("retry"):
                continue
            now = time.monotonic()
            named = info is not None and not info.get("unreadable") and not _dead_holder(info)
            if now >= deadline and (named or now >= deadline + INFO_SETTLE_S):
                waited = f" (waited {self.wait:g} s)" if self.wait else ""
                raise UserError(
                    "RUN", f"{self.path.parent} is being written by {_describe(info)}{waited}",
                    f"wait for it to finish, or pass --wait SECONDS to queue behind it; if you know no varisk "
                    f"process writes this run, delete {self.path}",
                ) from None
            time.sleep(0.05)

    def release(self) -> None:
        if self.held and self._fd is not None:
            # Removed while still held: a writer that opened the old file sees the inode change
            # after its flock and retries on the new file.
            self.path.unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = None
            self.held = False

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


class IndexLock:
    """A short exclusive flock around one change of the index (re-entrant within one object)."""

    def __init__(self, path: Path, wait: float = INDEX_WAIT_S) -> None:
        self.path = Path(path)
        self.wait = wait
        self._fd: int | None = None
        self._depth = 0

    def __enter__(self) -> IndexLock:
        if self._depth == 0:
            try:
                fd = os.open(str(self.path), os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise UserError("RUN", f"cannot open the lock file {self.path}: {exc.strerror or exc}",
                                "check that you may write to the run folder") from None
            deadline = time.monotonic() + self.wait
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() >= deadline:
                        os.close(fd)
                        raise UserError("RUN", f"another process kept {self.path} locked for {self.wait:g} s",
                                        "retry; if it persists, look for a hung varisk process writing this run") from None
                    time.sleep(0.01)
            self._fd = fd
        self._depth += 1
        return self

    def __exit__(self, *exc: object) -> None:
        self._depth -= 1
        if self._depth == 0 and self._fd is not None:
            os.close(self._fd)
            self._fd = None
