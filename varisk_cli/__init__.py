"""varisk: variable-risk policy search (Kuindersma 2012) as an experiment-management CLI."""

import os as _os

__version__ = "0.1.0"

# varisk's linear algebra is on small matrices (N ≤ ~1000 trials), where a multi-threaded BLAS only
# adds synchronisation: a 15-trial BO run took 14.5 s with OpenBLAS threads and 0.97 s without on a
# 2-core machine. Executors parallelise over rollouts instead. Only a default: a value the user set
# wins, and it must happen before numpy is first imported to take effect.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, _os.environ.get("VARISK_BLAS_THREADS", "1"))
