"""The report tests' helpers (report_runs.py) and user task functions (reportfuncs.py) on sys.path."""

from __future__ import annotations

import os
import sys
from pathlib import Path

# One BLAS thread: the models' tiny matrices fit much slower multi-threaded on a loaded machine.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# Appended, not prepended, so `conftest` still names tests/conftest.py (write_config).
sys.path.append(str(Path(__file__).parent))
