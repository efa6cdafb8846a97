"""The report tests' helpers (report_runs.py) and user task functions (reportfuncs.py) on sys.path."""

from __future__ import annotations

import os
import sys
from pathlib import Path

# One BLAS thread: the models' tiny matrices fit much slower multi-threaded on a loaded machine.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# Appended, so the root's test modules (helpers, userfuncs) keep precedence.
sys.path.append(str(Path(__file__).parent))
