"""Where a run came from: code version, library versions, host (stored as index attributes)."""

from __future__ import annotations

import importlib.metadata
import os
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


#: Environment variables that change what a run computes or how fast: BLAS threads (varisk sets a
#: default of 1 at import, see varisk_cli/__init__.py) and MuJoCo's OpenGL backend (rendering).
ENV_VARS = ("VARISK_BLAS_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "MUJOCO_GL")


def provenance(extra: dict[str, str] | None = None) -> dict[str, str]:
    """git commit + dirty flag of the varisk source, versions, host, the environment variables of
    `ENV_VARS` (as ``env_<NAME>``); plus task-specific and command entries (``extra``)."""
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
    for dist in ("numpy", "scipy", "h5py", "mujoco", "numba", "nlopt"):  # numba: the uBot engine's compiled loop
        out[dist] = _version(dist)
    for var in ENV_VARS:
        out[f"env_{var}"] = os.environ.get(var, "unset")
    out.update(extra or {})
    return out
