"""PNG figures of a run's cost model, its selections and evaluations (matplotlib, Agg backend).

Each function draws what `model_data` computed from the stored run, writes one file and returns
its path. Costs are in the run's cost units (the weighted sum of its cost terms).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.report import model_data
from varisk_cli.report.files import save_figure
from varisk_cli.report.model_data import RunModel
from varisk_cli.report.plots import _plt

BLUE, RED, GREY, DARK, ORANGE, GREEN = "#4477aa", "#cc3311", "#999999", "#222222", "#ee7733", "#228833"
Array = np.ndarray


def _save(fig: Any, path: Path) -> Path:
    save_figure(fig, path)
    _plt().close(fig)
    return path


def _no_cost_band(ax: Any, y0: float, y1: float) -> None:
    """Shade the band (axes fractions y0..y1) where failures without a finite cost are drawn."""
    from matplotlib.patches import Rectangle

    ax.add_patch(Rectangle((0.0, y0), 1.0, y1 - y0, transform=ax.transAxes, color=RED, alpha=0.08, lw=0))
    ax.text(0.005, y1 - 0.005, "failed, no cost", transform=ax.transAxes, fontsize=6, color=RED, va="top")


def _fit_legend_markers(legend: Any, area: float = 60.0) -> None:
    """Cap the legend's scatter markers at ``area`` (pt²): the θ* stars (s = 150) and the
    extrapolation rings (s = 420) are drawn large on the plot and would overflow the legend box."""
    for handle in legend.legend_handles:
        if hasattr(handle, "get_sizes") and len(handle.get_sizes()):
            handle.set_sizes(np.minimum(handle.get_sizes(), area))


def _data_points(ax: Any, rm: RunModel, xi: int, yi: int | None, y: Array | None = None) -> None:
    """Trials on an axis: model data (filled), trials the model has not seen (hollow), failed (×).

    ``yi`` is the θ index on the y-axis (2-D), or None with ``y`` the costs to plot (1-D); there a
    failed trial without a finite cost is drawn as × in a shaded band along the bottom edge.
    """
    yv = rm.theta[:, yi] if yi is not None else y
    assert yv is not None
    seen, fail = rm.in_model & ~rm.failed, rm.failed
    unseen = ~rm.in_model & ~rm.failed
    edge = "white" if yi is not None else BLUE
    ax.plot(rm.theta[seen, xi], yv[seen], "o", ms=4, color=BLUE, mec=edge, mew=0.6, label="trial (model data)")
    if unseen.any():
        ax.plot(rm.theta[unseen, xi], yv[unseen], "o", ms=4, mfc="none", color=ORANGE,
                label="trial (not in the model)")
    if not fail.any():
        return
    text = f"failed trial ({int(fail.sum())})"
    label: str | None = text
    if yi is None and not np.isfinite(yv[fail]).all():
        lost = fail & ~np.isfinite(yv)
        _no_cost_band(ax, 0.0, 0.07)
        ax.plot(rm.theta[lost, xi], np.full(int(lost.sum()), 0.025), "x", ms=6, mew=1.5, color=RED,
                transform=ax.get_xaxis_transform(), label=text)
        fail, label = fail & ~lost, None
    ax.plot(rm.theta[fail, xi], yv[fail], "x", ms=6, mew=1.5, color=RED, label=label)


def _kappa_text(k: np.ndarray, points: list[dict[str, Any]], idx: list[int]) -> str:
    """``κ=-1.5,0`` for picks with a κ, the criterion's name (``cvar``) for those without."""
    ks = sorted({float(k[j]) for j in idx if math.isfinite(k[j])})
    names = sorted({str(points[j].get("criterion", "")) for j in idx if not math.isfinite(k[j])})
    return ", ".join(([("κ=" + ",".join(f"{v:g}" for v in ks))] if ks else []) + names)


def _selections(ax: Any, points: list[dict[str, Any]], name_x: str, name_y: str | None,
                mean_at: Any = None, flags: list[dict[str, Any]] | None = None) -> Any:
    """θ* of the selections, coloured by κ (coolwarm: blue risk-seeking, red risk-averse).

    Picks at the same place are drawn once and annotated with all their κ — with the selection's id
    (``#2 κ=1.5``) when the plot holds picks of several selections, so two κ = 1.5 stars say which
    fit they come from; a stale pick (`selection.describe`: fitted on fewer trials than the run
    has) is a hollow star; a pick flagged by `model_data.extrapolation` gets a "!" and an orange
    ring; stars are not clipped at the frame."""
    if not points:
        return None
    k = np.array([p["kappa"] for p in points], dtype=float)
    kk = np.where(np.isfinite(k), k, 0.0)
    lim = max(float(np.abs(kk).max()), 1e-9)
    x = np.array([p["theta"][name_x] for p in points])
    y = np.array([p["theta"][name_y] for p in points]) if name_y is not None else mean_at(x)
    stale = np.array([bool(p.get("stale", False)) for p in points])
    sc = ax.scatter(x[~stale], y[~stale], c=kk[~stale], cmap="coolwarm", vmin=-lim, vmax=lim, marker="*", s=150,
                    edgecolors=DARK, linewidths=0.7, zorder=5, clip_on=False,
                    label="selected θ*(κ)" if (~stale).any() else None)
    if stale.any():
        import matplotlib

        colours = matplotlib.colormaps["coolwarm"]((kk[stale] + lim) / (2 * lim))
        ax.scatter(x[stale], y[stale], marker="*", s=150, facecolors="none", edgecolors=colours, linewidths=1.2,
                   zorder=5, clip_on=False, label="stale θ* (fitted before the run's last trials)")
    several = len({p.get("selection") for p in points}) > 1
    from matplotlib import patheffects

    # coinciding picks (closer than 1.5 % of the axis span): one label listing their κ
    xr = float(np.ptp(ax.get_xlim())) or 1.0
    yr = float(np.ptp(np.concatenate([y, ax.get_ylim()]))) or 1.0
    done: set[int] = set()
    placed: list[tuple[float, float, int]] = []  # anchors of the labels so far, and their lines
    ring_label: str | None = "! θ* where the model extrapolates"
    for i in range(len(points)):
        if i in done:
            continue
        same = [j for j in range(len(points)) if abs(x[j] - x[i]) < 0.015 * xr and abs(y[j] - y[i]) < 0.015 * yr]
        done.update(same)
        # κ where the criterion has one, else its name (a CVaR pick: "cvar", not "κ=0")
        if several:  # "#0 κ=1.5" over "#2 κ=1.5": which selection each pick belongs to
            by_sel: dict[Any, list[int]] = {}
            for j in same:
                by_sel.setdefault(points[j].get("selection"), []).append(j)
            text = "\n".join(f"#{sid} " + _kappa_text(k, points, js) for sid, js in by_sel.items())
        else:
            text = _kappa_text(k, points, same)
        flagged = flags is not None and any(flags[j]["flag"] for j in same)
        if flagged:
            ax.scatter([x[i]], [y[i]], s=420, facecolors="none", edgecolors=ORANGE, linewidths=1.6, zorder=4, clip_on=False,
                       label=ring_label)
            ring_label = None
            text = "! " + text
        # labels of nearby picks (within 15 % of the axes) are stacked upwards instead of overprinted
        lift = sum(n for px, py, n in placed if abs(px - x[i]) < 0.15 * xr and abs(py - y[i]) < 0.15 * yr)
        placed.append((float(x[i]), float(y[i]), text.count("\n") + 1))
        # a white halo keeps the label legible on the dark end of a heatmap's colormap (2-D maps)
        colour = ORANGE if flagged else DARK
        ax.annotate(text, (x[i], y[i]), xytext=(7 + 14 * bool(lift), 7 + 11 * lift), textcoords="offset points",
                    fontsize=8.5, color=colour, zorder=6, annotation_clip=False, va="bottom",
                    path_effects=[patheffects.withStroke(linewidth=2.5, foreground="white")],
                    # a lifted label keeps a leader line to its star
                    arrowprops=dict(arrowstyle="-", color=colour, lw=0.7, shrinkA=0, shrinkB=4) if lift else None)
    return sc


def model_figure(rm: RunModel, points: list[dict[str, Any]], path: Path, title: str,
                 flags: list[dict[str, Any]] | None = None) -> Path:
    """The model over θ. D = 1: predicted mean, ±2 sd of the cost (√V_q, eq. 4.10) and ±2 c* (the
    latent mean's uncertainty), with the trials and the selected θ* (as Fig. 4.3). D ≥ 2: heatmaps
    of the predicted mean and sd (as Fig. 4.4b), trials and θ* overlaid; for D > 2 a slice through
    `model_data.anchor` over the two most sensitive parameters."""
    plt = _plt()
    if rm.dim == 1:
        g = model_data.grid_1d(rm)
        fig, ax = plt.subplots(figsize=(7.5, 4.0), dpi=110, layout="constrained")
        x, m = g["x"], g["mean"]
        ax.fill_between(x, m - 2 * g["sd"], m + 2 * g["sd"], color=BLUE, alpha=0.18,
                        label="± 2 sd of the cost (√V_q, eq. 4.10)" if rm.kind == "vhgp" else "± 2 √(c*² + σ_n²) (GP: constant noise)")
        ax.fill_between(x, m - 2 * g["latent_sd"], m + 2 * g["latent_sd"], color=BLUE, alpha=0.35, label="± 2 c* (latent mean)")
        ax.plot(x, m, "-", color=DARK, lw=1.5, label="predicted mean")
        _data_points(ax, rm, 0, None, rm.cost)
        sc = _selections(ax, points, rm.names[0], None, lambda t: model_data.predictive(rm, t[:, None])["mean"], flags)
        ax.set_xlabel(rm.policy.label(rm.names[0]))
        ax.set_ylabel("cost")
        _fit_legend_markers(ax.legend(fontsize=7, loc="best"))
        if sc is not None:
            fig.colorbar(sc, ax=ax, label="κ", pad=0.01)
    else:
        g = model_data.grid_2d(rm)
        i, j = g["dims"]
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), dpi=110, layout="constrained")
        extent = (g["xs"][0], g["xs"][-1], g["ys"][0], g["ys"][-1])
        sd_lab = "predicted sd √V_q (eq. 4.10)" if rm.kind == "vhgp" else "predicted sd √(c*² + σ_n²) (GP: constant noise)"
        for ax, values, lab in zip(axes, (g["mean"], g["sd"]), ("predicted mean", sd_lab), strict=True):
            im = ax.imshow(values, origin="lower", aspect="auto", extent=extent, cmap="viridis")
            fig.colorbar(im, ax=ax, label="cost")
            _data_points(ax, rm, i, j)
            sc = _selections(ax, points, rm.names[i], rm.names[j], flags=flags)
            ax.set_xlim(extent[0], extent[1])
            ax.set_ylim(extent[2], extent[3])
            ax.set_xlabel(rm.policy.label(rm.names[i]))
            ax.set_ylabel(rm.policy.label(rm.names[j]))
            ax.set_title(lab, fontsize=10)
        if sc is not None:
            fig.colorbar(sc, ax=axes.tolist(), label="κ of θ*", location="bottom", shrink=0.4)
        if g["fixed"] is not None:
            title += " — slice at " + ", ".join(f"{n}={v:.3g}" for d, (n, v) in enumerate(zip(rm.names, g["fixed"], strict=True))
                                                if d not in (i, j))
        handles, labels = axes[0].get_legend_handles_labels()
        _fit_legend_markers(fig.legend(handles, labels, fontsize=7, loc="outside lower left", ncol=2, frameon=False))
    fig.suptitle(title)
    return _save(fig, path)


def criterion_figure(rm: RunModel, path: Path, title: str,
                     kappas: tuple[float, ...] = model_data.CURVE_KAPPAS) -> tuple[Path, dict[str, float]]:
    """Selection criteria over θ for a 1-D run (as Fig. 4.2): EI and ERI(κ) (each scaled to a
    maximum of 1 for display, as in the thesis) above, CB(κ) below; each curve's optimum marked.

    Returns:
        the path and each criterion's optimising θ (argmax for EI/ERI, argmin for CB).
    """
    plt = _plt()
    g = model_data.grid_1d(rm)
    x = g["x"]
    curves = model_data.criterion_curves(rm, x, kappas)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5.6), dpi=110, layout="constrained", sharex=True)
    best: dict[str, float] = {}
    eri_colours = iter([BLUE, RED, GREEN, ORANGE])
    for key, v in curves.items():
        if not key.startswith("CB"):
            colour = DARK if key == "EI" else next(eri_colours, GREY)
            peak = float(np.max(v))
            shown = v / peak if peak > 0 else v
            line = top.plot(x, shown, "-" if key == "EI" else "--", color=colour, label=key)[0]
            k = int(np.argmax(v))
            top.plot(x[k], shown[k], "o", color=line.get_color(), ms=6)
        else:
            line = bottom.plot(x, v, "-", label=key)[0]
            k = int(np.argmin(v))
            bottom.plot(x[k], v[k], "o", color=line.get_color(), ms=6)
        best[key] = float(x[k])
    top.set_ylabel("criterion / its max")
    top.set_title("improvement criteria (maximised; ξ = 0)", fontsize=10)
    top.legend(fontsize=7)
    bottom.set_ylabel("cost")
    bottom.set_title("confidence bound E + κ·s (minimised)", fontsize=10)
    bottom.legend(fontsize=7)
    bottom.set_xlabel(rm.policy.label(rm.names[0]))
    fig.suptitle(title)
    return _save(fig, path), best


def kappa_sweep_figure(sweep: dict[str, Any], names: list[str], lower: Array, upper: Array, path: Path,
                       title: str, extra: dict[str, Array] | None = None) -> Path:
    """θ* components, predicted mean and predicted sd of one selection against κ (as Fig. 6.7);
    ``extra``: further panels, ``label -> (K,)`` values per κ (e.g. the brace rate of a switch)."""
    plt = _plt()
    k = sweep["kappa"]
    d = len(names)
    n_extra = len(extra or {})
    fig, axes = plt.subplots(d + 2 + n_extra, 1, figsize=(7, 1.6 * (d + 2 + n_extra) + 0.6), dpi=110,
                             layout="constrained", sharex=True)
    for n in range(d):
        ax = axes[n]
        # θ*(κ) jumps between basins: steps between the κ evaluated, not lines through θ never picked
        ax.step(k, sweep["theta"][:, n], where="mid", color=BLUE, lw=1.2)
        ax.plot(k, sweep["theta"][:, n], "o", color=BLUE, ms=4)
        ax.set_ylim(lower[n] - 0.03 * (upper[n] - lower[n]), upper[n] + 0.03 * (upper[n] - lower[n]))
        ax.set_ylabel(f"θ*: {names[n]}")
    axes[d].plot(k, sweep["pred_mean"], "o-", color=DARK, ms=4)
    axes[d].set_ylabel("predicted mean")
    axes[d + 1].plot(k, sweep["pred_sd"], "o-", color=RED, ms=4)
    axes[d + 1].set_ylabel("predicted sd")
    for j, (label, values) in enumerate((extra or {}).items()):
        axes[d + 2 + j].plot(k, values, "o-", color=ORANGE, ms=4)
        axes[d + 2 + j].set_ylabel(label)
        axes[d + 2 + j].set_ylim(-0.03, 1.03)
    axes[-1].set_xlabel("κ (risk-seeking < 0 < risk-averse)")
    for ax in axes:
        ax.axvline(0.0, color=GREY, lw=0.7, ls=":")
    fig.suptitle(title)
    return _save(fig, path)


def lengthscale_figure(ls: dict[str, Any], names: list[str], path: Path, title: str) -> Path:
    """Relative sensitivity (1/ℓ_d)/max_d(1/ℓ_d) of the cost mean (f) and, for a VHGP, of the log
    noise variance (g) to each parameter, from unit-scaled length-scales (thesis 3.5)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(4.5, 1.1 * len(names) + 2.5), 3.4), dpi=110, layout="constrained")
    keys = [k for k in ("f", "g") if k in ls]
    width = 0.8 / len(keys)
    pos = np.arange(len(names))
    labels = {"f": "cost mean f", "g": "log noise variance g"}
    for n, (key, colour) in enumerate(zip(keys, (BLUE, ORANGE), strict=False)):
        ax.bar(pos + (n - (len(keys) - 1) / 2) * width, ls[f"sens_{key}"], width, color=colour, label=labels[key])
    ax.set_xticks(pos, names)
    ax.set_ylim(0, 1.08)
    ax.set_ylabel("1/ℓ, normalised to max 1")
    ax.legend(fontsize=8)
    ax.set_title(title)
    return _save(fig, path)


def evaluation_figure(ev: dict[str, Any], path: Path, title: str) -> Path:
    """Per evaluated policy: every rollout's cost (failures ×, those without a finite cost in the
    band near the top, count above the column), the sample mean ± 2 sd, and beside it the model's
    predicted mean ± 2 sd when the policies came from a selection (as Figs. 4.6 and 5.4). Above a
    column, ★ / ▲: significantly lower mean / variance than the column before (p < 0.05)."""
    plt = _plt()
    labels, costs, failed = ev["labels"], ev["costs"], ev["failed"]
    p = len(labels)
    fig, ax = plt.subplots(figsize=(min(12.0, max(5.0, 1.3 * p + 2.0)), 4.2), dpi=110, layout="constrained")
    rng = np.random.default_rng(0)  # display jitter only
    top = np.nanmax(np.where(np.isfinite(costs), costs, np.nan)) if np.isfinite(costs).any() else 1.0
    has_pred = ev["pred_mean"] is not None
    fail_label: str | None = "failed rollout"
    any_lost = False
    marks = model_data.significance_marks(ev) if ev.get("tests") else [""] * p
    for n in range(p):
        c, f = costs[n], failed[n]
        jit = n - 0.12 + rng.uniform(-0.08, 0.08, size=c.size)
        ax.plot(jit[~f], c[~f], "o", ms=3.5, color=BLUE, alpha=0.55, label="rollout" if n == 0 else None)
        if f.any():
            lost = f & ~np.isfinite(c)
            ax.plot(jit[f & ~lost], c[f & ~lost], "x", ms=6, mew=1.5, color=RED, label=fail_label)
            ax.plot(jit[lost], np.full(int(lost.sum()), 0.87), "x", ms=6, mew=1.5, color=RED,
                    transform=ax.get_xaxis_transform())
            any_lost = any_lost or bool(lost.any())
            fail_label = None
        ax.errorbar(n + 0.05, ev["mean"][n], yerr=2 * ev["sd"][n], fmt="s", color=DARK, capsize=5, ms=6,
                    label="sample mean ± 2 sd" if n == 0 else None)
        if has_pred:
            ax.errorbar(n + 0.25, ev["pred_mean"][n], yerr=2 * ev["pred_sd"][n], fmt="D", color=ORANGE, capsize=5, ms=5,
                        label="predicted mean ± 2 sd" if n == 0 else None)
        ax.annotate(f"{int(ev['n_failed'][n])}/{c.size} failed", (n, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(0, -12), textcoords="offset points", ha="center", fontsize=7,
                    color=RED if ev["n_failed"][n] else GREY)
        if marks[n]:
            ax.annotate(marks[n], (n, 1.0), xycoords=("data", "axes fraction"), xytext=(0, -24),
                        textcoords="offset points", ha="center", fontsize=10, color=DARK)
    ax.set_xticks(range(p), labels)
    ax.set_xlim(-0.6, p - 0.4)
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, max(hi, top) + 0.25 * (max(hi, top) - lo))
    if any_lost:
        _no_cost_band(ax, 0.83, 0.91)
    ax.set_ylabel("cost")
    handles, names = ax.get_legend_handles_labels()
    if ev.get("tests"):
        from matplotlib.lines import Line2D

        handles += [Line2D([], [], ls="none", marker="$★$", ms=9, color=DARK),
                    Line2D([], [], ls="none", marker="$▲$", ms=8, color=DARK)]
        names += ["mean significantly lower than the column to the left (Welch, p < 0.05)",
                  "variance significantly lower than the column to the left (F-test, p < 0.05)"]
    ax.legend(handles, names, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, frameon=False)
    ax.set_title(title)
    return _save(fig, path)


def comparison_model_figure(models: list[tuple[str, RunModel]], path: Path, title: str) -> Path:
    """Runs of one task side by side on one scale. D = 1: each run's predicted mean ± 2 sd with
    its trials (as Fig. 4.3b vs c), and a last panel overlaying every run's predicted sd.
    D = 2: each run's predicted-sd heatmap on a shared colour scale, trials overlaid."""
    plt = _plt()
    n = len(models)
    if models[0][1].dim == 1:
        fig, axes = plt.subplots(1, n + 1, figsize=(3.6 * (n + 1), 3.8), dpi=110, layout="constrained", sharex=True)
        for ax, (name, rm) in zip(axes[:-1], models, strict=False):
            g = model_data.grid_1d(rm)
            ax.fill_between(g["x"], g["mean"] - 2 * g["sd"], g["mean"] + 2 * g["sd"], color=BLUE, alpha=0.2, label="± 2 sd")
            ax.plot(g["x"], g["mean"], "-", color=DARK, lw=1.3, label="predicted mean")
            _data_points(ax, rm, 0, None, rm.cost)
            ax.set_title(f"{name} ({rm.kind.upper()}, {rm.n_fit} points)", fontsize=9)
            ax.set_xlabel(rm.policy.label(rm.names[0]))
            axes[-1].plot(g["x"], g["sd"], "-", lw=1.5, label=name)
        axes[0].set_ylabel("cost")
        axes[0].legend(fontsize=7)
        for ax in axes[1:-1]:
            ax.sharey(axes[0])
        axes[-1].set_title("predicted sd", fontsize=9)
        axes[-1].set_xlabel(models[0][1].policy.label(models[0][1].names[0]))
        axes[-1].set_ylabel("cost sd")
        axes[-1].legend(fontsize=7)
    else:
        grids = [(name, rm, model_data.grid_2d(rm)) for name, rm in models]
        finite = [g["sd"][np.isfinite(g["sd"])] for _, _, g in grids]
        vmax = max((float(v.max()) for v in finite if v.size), default=1.0)
        fig, axes = plt.subplots(1, n, figsize=(4.4 * n + 1, 3.9), dpi=110, layout="constrained", squeeze=False)
        im = None
        for ax, (name, rm, g) in zip(axes[0], grids, strict=True):
            i, j = g["dims"]
            extent = (g["xs"][0], g["xs"][-1], g["ys"][0], g["ys"][-1])
            im = ax.imshow(g["sd"], origin="lower", aspect="auto", extent=extent, cmap="viridis", vmin=0.0, vmax=vmax)
            _data_points(ax, rm, i, j)
            ax.set_xlim(extent[0], extent[1])
            ax.set_ylim(extent[2], extent[3])
            ax.set_title(f"{name} ({rm.kind.upper()}, {rm.n_fit} points)", fontsize=9)
            ax.set_xlabel(rm.policy.label(rm.names[i]))
            ax.set_ylabel(rm.policy.label(rm.names[j]))
        fig.colorbar(im, ax=axes[0].tolist(), label="predicted sd (cost)")
    fig.suptitle(title)
    return _save(fig, path)
