"""The report tests' helpers (report_runs.py) and user task functions (reportfuncs.py) on sys.path."""

from __future__ import annotations

import sys
from pathlib import Path

# Appended, so the root's test modules (helpers, userfuncs) keep precedence.
sys.path.append(str(Path(__file__).parent))
