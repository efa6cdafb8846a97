"""The VHGP's flat-noise failure (issue 28 item 2): which hyperpriors let the noise GP collapse.

For each prior setting (`SETTINGS`, VHGP keyword arguments) and each data set it fits the VHGP
(10 restarts, the default schedule) and prints:

* two-basin data (`two_basins.cost`; the θ of stored study runs under ``--runs``, or fresh uniform
  θ): the fitted noise sd √E[e^g] at both basins' centres against the truth (0.02 / 0.3), the
  fitted σ_g and the posterior sd of g at the noisy centre, and the held-out NLPD (nats/point,
  eq. 4.8's mixture density) of 2000 fresh draws at uniform θ;
* the benchmark data of `experiments/bench_models.py` (D = 4, noise sd 0.05 + 0.5·x0²): held-out
  NLPD on 1000 fresh points, N = 50 and 100 (seeds 0-2).

    python experiments/risk_seeking/noise_priors.py --runs /tmp/risk_seeking   # a few minutes
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path
from typing import Any

# isort: off
import varisk_cli  # noqa: F401  (first: single-threaded BLAS before numpy loads)
# isort: on
import numpy as np

from varisk_cli.models._numerics import ModelWarning
from varisk_cli.models.predictive import log_density
from varisk_cli.models.vhgp import VHGP
from varisk_cli.store.run import RunStore

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from experiments.risk_seeking import two_basins as tb  # noqa: E402

SETTINGS: dict[str, dict[str, Any]] = {
    "default": {},
    "sg N(0, 0.5²)": {"log_sg_prior": (0.0, 0.5)},
    "ls_g N(log 0.3, 0.5²)": {"log_ls_g_prior": (math.log(0.3), 0.5)},
    "both": {"log_sg_prior": (0.0, 0.5), "log_ls_g_prior": (math.log(0.3), 0.5)},
}


def bench_data(N: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(N, 4))
    f = np.sin(3 * X[:, 0]) + np.cos(2 * X[:, 1]) + 0.5 * X[:, 2] ** 2 - X[:, 3]
    return X, f + (0.05 + 0.5 * X[:, 0] ** 2) * rng.normal(size=N)


def tb_draws(X: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    mean, sd = tb.truth(X)
    return mean + sd * rng.standard_normal(len(X))


def nlpd(model: VHGP, X: np.ndarray, y: np.ndarray) -> float:
    return float(-np.mean(log_density(model.moments(X), y)))


def main(runs: Path | None, n_fresh: int) -> None:
    warnings.simplefilter("ignore", ModelWarning)
    sets: list[tuple[str, np.ndarray, np.ndarray]] = []
    if runs is not None:
        for d in sorted(runs.glob("*/seed_*")):
            h = RunStore.open(d).history()
            sets.append((f"{d.parent.name}/{d.name}", h.theta, h.cost))
    rng = np.random.default_rng(0)
    for s in range(n_fresh):
        X = rng.uniform(size=(50, 2))
        sets.append((f"uniform50/{s}", X, tb_draws(X, rng)))
    Xt = rng.uniform(size=(2000, 2))
    yt = tb_draws(Xt, rng)
    C = np.array([tb.QUIET, tb.NOISY])
    print("| prior | data | noise sd quiet / noisy (true 0.02 / 0.3) | σ_g | sd of g at noisy | held-out NLPD |")
    print("|---|---|---|---|---|---|")
    agg: dict[str, dict[str, list[float]]] = {}
    for name, kw in SETTINGS.items():
        a = agg.setdefault(name, {"ratio": [], "nlpd": [], "noisy": [], "bench50": [], "bench100": []})
        for label, X, y in sets:
            m = VHGP(**kw).fit(X, y)
            mm = m.moments(C)
            sdn = np.sqrt(np.exp(mm.mu + 0.5 * mm.s2))
            v = nlpd(m, Xt, yt)
            a["ratio"].append(float(sdn[1] / sdn[0]))
            a["noisy"].append(float(sdn[1]))
            a["nlpd"].append(v)
            print(f"| {name} | {label} | {sdn[0]:.3f} / {sdn[1]:.3f} | {m.signal_sd_g_:.2f} | {math.sqrt(mm.s2[1]):.2f} | {v:.3f} |",
                  flush=True)
        for N in (50, 100):
            for seed in range(3):
                X, y = bench_data(N, seed)
                Xq, yq = bench_data(1000, 100 + seed)
                a[f"bench{N}"].append(nlpd(VHGP(**kw).fit(X, y), Xq, yq))
    print("\n| prior | two-basin data sets | noisy/quiet noise sd > 5 | median noise sd noisy (true 0.3) "
          "| median NLPD two-basin | median NLPD bench N=50 | N=100 |")
    print("|---|---|---|---|---|---|---|")
    for name, a in agg.items():
        print(f"| {name} | {len(a['ratio'])} | {sum(r > 5 for r in a['ratio'])}/{len(a['ratio'])} | "
              f"{np.median(a['noisy']):.3f} | {np.median(a['nlpd']):.3f} | {np.median(a['bench50']):.3f} | "
              f"{np.median(a['bench100']):.3f} |")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=None, help="a run.py --out folder: its runs' data are fitted too")
    ap.add_argument("--fresh", type=int, default=5, help="data sets of 50 uniform θ")
    a = ap.parse_args()
    main(a.runs, a.fresh)
