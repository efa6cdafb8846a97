"""Where a run came from: code version, library versions, host (stored as index attributes)."""

from __future__ import annotations

import importlib.metadata
import platform
import socket
import subprocess
from pathlib import Path

import varisk_cli


def _git(*args: str) -> str:
    root = Path(varisk_cli.__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def provenance(extra: dict[str, str] | None = None) -> dict[str, str]:
    """git commit + dirty flag of the varisk source, versions, host; plus task-specific entries."""
    commit = _git("rev-parse", "HEAD")
    dirty = _git("status", "--porcelain", "--untracked-files=no") if commit else ""
    out = {
        "varisk": varisk_cli.__version__,
        "git_commit": commit or "unknown",
        "git_dirty": "true" if dirty else ("false" if commit else "unknown"),
        "python": platform.python_version(),
        "host": socket.gethostname(),
        "platform": platform.platform(),
    }
    for dist in ("numpy", "scipy", "h5py", "mujoco", "nlopt"):
        out[dist] = _version(dist)
    out.update(extra or {})
    return out
