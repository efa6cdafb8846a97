"""One writer per run: an exclusive lock file holding the writer's pid, host and start time.

A lock whose process is gone (same host, pid not alive) is stale and is taken over; a lock held
by a live process makes the second writer stop with a clear message.
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

from varisk_cli.errors import UserError


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunLock:
    """Context manager; ``RunLock(path).acquire()`` raises UserError when a live writer holds it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.held = False

    def holder(self) -> dict[str, object] | None:
        try:
            return dict(json.loads(self.path.read_text()))
        except (OSError, ValueError):
            return None

    def acquire(self) -> RunLock:
        me = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()}
        for _ in range(2):
            try:
                fd = os.open(str(self.path), os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                info = self.holder()
                if info is None or (info.get("host") == me["host"] and not _alive(int(str(info.get("pid", 0))))):
                    self.path.unlink(missing_ok=True)  # stale: its writer died
                    continue
                raise UserError(
                    "RUN", f"{self.path.parent} is being written by process {info.get('pid')} on {info.get('host')}",
                    "wait for it to finish (or stop it) before writing to this run again",
                ) from None
            with os.fdopen(fd, "w") as fh:
                json.dump(me, fh)
            self.held = True
            return self
        raise UserError("RUN", f"could not take the lock {self.path}", "remove the file if no varisk process is running")

    def release(self) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
