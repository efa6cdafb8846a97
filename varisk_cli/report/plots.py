"""PNG figures (matplotlib, Agg backend). Each function writes one file and returns its path."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.report.data import running_median
from varisk_cli.report.files import save_figure


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: Above this many trials the learning curve draws the trials' costs as a density (hexbin).
DENSITY_ABOVE = 2000


def learning_curve(cost: np.ndarray, failed: np.ndarray, phase: np.ndarray, path: Path, title: str,
                   incumbent: dict[str, np.ndarray] | None = None, cost_label: str = "cost") -> Path:
    """Cost per trial (failed trials ×), the running median of the costs, and — for runs with
    model snapshots — the model's predicted mean at its incumbent after each decision with ± 2 c*
    (`model_data.incumbent_curve`); dashed lines separate the phases. No "best so far": the
    lowest single rollout of a noisy cost is a lucky draw, not a policy's cost."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
    x = np.arange(len(cost))
    ok = ~failed.astype(bool)
    fin = ok & np.isfinite(cost)
    if len(cost) > DENSITY_ABOVE and fin.any():
        hb = ax.hexbin(x[fin], cost[fin], gridsize=(90, 30), bins="log", cmap="Blues", mincnt=1, linewidths=0)
        fig.colorbar(hb, ax=ax, label="trials per cell", pad=0.01)
        ax.plot([], [], "h", color="#4477aa", label=f"trial costs ({int(fin.sum())}, density)")
        if (~ok).any():
            ax.plot([], [], " ", label=f"{int((~ok).sum())} failed trials (not drawn)")
    else:
        ax.plot(x[ok], cost[ok], "o", ms=3.5, color="#4477aa", alpha=0.6, label="trial cost (one rollout)")
        if (~ok).any():
            ax.plot(x[~ok], cost[~ok], "x", ms=6, color="#cc3311", label="failed")
    med = running_median(cost)
    ax.plot(x, med, "-", color="#999999", lw=1.5, label=f"running median (last {max(5, len(cost) // 10)} trials)")
    if incumbent is not None:
        t, m, s = incumbent["trial"] - 0.5, incumbent["mean"], incumbent["latent_sd"]
        ax.fill_between(t, m - 2 * s, m + 2 * s, step="post", color="#222222", alpha=0.15, lw=0)
        ax.step(t, m, where="post", color="#222222", lw=1.6, label="model: predicted mean at its incumbent (± 2 c*)")
    for p in np.unique(phase)[1:]:
        ax.axvline(np.argmax(phase == p) - 0.5, color="#999999", lw=0.8, ls="--")
    ax.set_xlabel("trial")
    ax.set_ylabel(cost_label)
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def grid_figure(stats: dict[str, Any], path: Path, title: str) -> Path:
    """Sample mean and sd of the cost per grid point: curves (1-D) or heatmaps (2-D)."""
    plt = _plt()
    theta, mean, sd = stats["theta"], stats["mean"], stats["sd"]
    names = stats.get("labels", stats["names"])  # with units where the policy knows them
    if theta.shape[1] == 1:
        fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
        order = np.argsort(theta[:, 0])
        x = theta[order, 0]
        ax.plot(x, mean[order], "-", color="#4477aa", label="sample mean")
        ax.fill_between(x, mean[order] - 2 * sd[order], mean[order] + 2 * sd[order], color="#4477aa", alpha=0.2, label="± 2 sd")
        ax.set_xlabel(names[0])
        ax.set_ylabel("cost")
        ax.legend(fontsize=8)
    else:
        xs, ys = np.unique(theta[:, 0]), np.unique(theta[:, 1])
        grids = []
        for values in (mean, sd):
            g = np.full((len(ys), len(xs)), np.nan)
            ix, iy = np.searchsorted(xs, theta[:, 0]), np.searchsorted(ys, theta[:, 1])
            g[iy, ix] = values
            grids.append(g)
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.8), dpi=110)
        for ax, g, lab in zip(axes, grids, ("sample mean", "sample sd"), strict=True):
            # cells centred on the grid nodes: the extent runs half a spacing past the outer nodes
            hx = (xs[1] - xs[0]) / 2 if len(xs) > 1 else 0.5
            hy = (ys[1] - ys[0]) / 2 if len(ys) > 1 else 0.5
            im = ax.imshow(g, origin="lower", aspect="auto", extent=(xs[0] - hx, xs[-1] + hx, ys[0] - hy, ys[-1] + hy),
                           cmap="viridis")
            ax.set_xlabel(names[0])
            ax.set_ylabel(names[1])
            ax.set_title(lab)
            fig.colorbar(im, ax=ax)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path
