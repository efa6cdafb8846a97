"""Report sections beyond the learning curve: selections, the cost model, length-scales, κ sweeps,
evaluations, comparisons of runs."""

from __future__ import annotations

import html as _html
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.report import model_check, model_data, model_plots, plots
from varisk_cli.report.data import selection_rows
from varisk_cli.report.files import save_figure
from varisk_cli.report.html import figure, table
from varisk_cli.store.run import RunStore


def _note(r: dict[str, Any]) -> str:
    """The selection row's caveats: other weights, stale, extrapolated."""
    notes = []
    if r["weights"]:
        notes.append("weights " + ", ".join(f"{k}={v:g}" for k, v in r["weights"].items()))
    if r["stale"]:
        notes.append(f"stale ({r['trials_then']} trials then)" if r["trials_then"] is not None else "stale")
    if r["extrapolates"]:
        notes.append("! extrapolates: " + r["extrapolates"])
    return "; ".join(notes) or "—"


def evaluation_rows(store: RunStore) -> list[dict[str, Any]]:
    rows = []
    for eid in store.evaluation_ids():
        ev = store.evaluation(eid)
        rows.append({"evaluation": eid, **{k: v for k, v in ev.items() if not isinstance(v, np.ndarray)},
                     **{k: np.asarray(v).tolist() for k, v in ev.items() if isinstance(v, np.ndarray)}})
    return rows


def sections(store: RunStore, out: Path, name: str, progress: Callable[[str], None] = lambda step: None,
             ) -> tuple[list[tuple[str, str]], list[tuple[Path, str]], dict[str, Any]]:
    """The run's sections after the learning curve: selections, cost model, criteria, length-scales,
    κ sweeps, evaluations. Figures are embedded in these sections (the returned figure list, for
    the run's figures section, stays empty); their paths are in ``summary["figure_files"]``.
    ``progress(step)`` is called as each step starts."""
    secs: list[tuple[str, str]] = []
    figs: list[tuple[Path, str]] = []
    summary: dict[str, Any] = {"figure_files": {}}
    sel = selection_rows(store)
    if sel:
        summary["selections"] = sel
        secs.append((f"{name}: selected policies", table(
            ["selection", "label", "criterion (κ, α, spread)", "fitted on", "θ*", "predicted mean", "predicted sd", "note"],
            [(r["selection"], r["label"], r["what"], f"{r['fitted_on']} trials" if r["fitted_on"] else "—",
              ", ".join(f"{k}={v:.4g}" for k, v in r["theta"].items()), r["pred_mean"], r["pred_sd"], _note(r))
             for r in sel], left=5)
            + "<p>Each selection is a fit of the model on the trials the run had then: a <b>stale</b> one was "
              "made before the run had its present trials (an extension adds new end-of-run selections and keeps "
              "the old ones); weights are listed where they differ from the run's.</p>"))
    progress("cost model, its held-out check and criteria figures")
    secs += model_sections(store, out, name, sel, summary)
    progress("κ sweeps")
    secs += sweep_sections(store, out, name, sel, summary)
    ev = evaluation_rows(store)
    if ev:
        progress("evaluations")
        summary["evaluations"] = ev
        secs += evaluation_sections(store, out, name, summary)
    return secs, figs, summary


def model_sections(store: RunStore, out: Path, name: str, sel: list[dict[str, Any]],
                   summary: dict[str, Any]) -> list[tuple[str, str]]:
    """Cost model over θ with data and θ*; criterion curves (1-D); length-scales. Fills
    ``summary["model"]`` (or ``summary["model_note"]`` when the run has no model-capable data)."""
    rm, note = model_data.run_model(store)
    if rm is None:
        summary["model_note"] = note
        return [(f"{name}: cost model", f"<p>No model figures: {_html.escape(note)}.</p>")]
    files = summary["figure_files"]
    points = model_data.selection_points(store, sel)
    info: dict[str, Any] = {"kind": rm.kind, "source": rm.source, "snapshot_trial": rm.snapshot_trial, "n_fit": rm.n_fit}
    if note:
        info["note"] = note
    where = ""
    if rm.dim > 2:
        i, j = model_data.slice_dims(rm)
        fixed = model_data.anchor(rm)
        info["slice"] = {"dims": [rm.names[i], rm.names[j]],
                         "fixed": {n: float(v) for d, (n, v) in enumerate(zip(rm.names, fixed, strict=True)) if d not in (i, j)}}
        where = (f" Slice over the two most sensitive parameters ({rm.names[i]}, {rm.names[j]}: shortest length-scales) "
                 "with the others fixed at the model's best data point ("
                 + ", ".join(f"{k}={v:.4g}" for k, v in info["slice"]["fixed"].items())
                 + "); trials are projected onto the slice.")
    if rm.policy.n_constraints and rm.dim >= 2:
        where += " Infeasible θ (policy constraints) is left blank."
    flags = model_data.extrapolation(rm, points)
    path = model_plots.model_figure(rm, points, out / f"{name}_model.png", f"{name}: cost model over θ", flags)
    files["model"] = str(path)
    several = len({p["selection"] for p in points}) > 1
    sel_txt = (f" Stars: θ* of the stored selections ({len(points)} picks), coloured by κ and labelled with it"
               + (" and the selection's id (#N: the row of the table above that says what it was fitted on)" if several else "")
               + " (picks at the same θ share one label)."
               + (" Hollow stars: stale picks, made before the run had its present trials."
                  if any(p.get("stale") for p in points) else "") if points else "")
    if len(points) < len(sel):
        sel_txt += f" {len(sel) - len(points)} pick(s) made under other cost weights are not shown."
    flagged = [(p, f) for p, f in zip(points, flags, strict=True) if f["flag"]]
    if flagged:
        sel_txt += (f" Orange ring and “!”: {len(flagged)} pick(s) where the model extrapolates (farther than "
                    f"{model_data.EXTRAPOLATION_LENGTHSCALES:g} length-scale from every trial, or where the model's "
                    "uncertainty about the mean is a real part of the predicted variance and the data have not pinned "
                    f"it down: over {100 * model_data.PRIOR_SHARE_HIGH:.0f} % of its prior uncertainty left while it "
                    f"is over {100 * model_data.LATENT_SHARE_LOW:.0f} % of the predicted variance, or over "
                    f"{100 * model_data.PRIOR_SHARE:.0f} % left while it is over {100 * model_data.LATENT_SHARE:.0f} % "
                    "of it): their predicted mean and sd are the model's guess, not evidence of a risky or a safe "
                    "policy.")
    sd_text = model_data.sd_label(rm.kind)
    html = figure(path, f"{rm.describe()}" + (f" ({note})" if note else "") + ". "
                  + (f"Predicted mean with ± 2 × the {sd_text} (wide band) and ± 2 c* (latent mean, narrow band)"
                     if rm.dim == 1 else f"Predicted mean (left) and the {sd_text} (right)")
                  + "; filled circles: trials the model was fitted on, hollow: trials it was not, ×: failed trials."
                  + sel_txt + where)
    info["extrapolation"] = [{"selection": p["selection"], "kappa": p["kappa"], **f} for p, f in zip(points, flags, strict=True)]
    if flagged:
        html += ("<p class='warn'>⚠ Picks where the model extrapolates — evaluate them before trusting their "
                 "predicted risk:</p>" + table(["selection", "κ", "θ*", "distance (length-scales)", "c*² / V_q", "why"],
                                               [(p["selection"], p["kappa"], ", ".join(f"{k}={v:.4g}" for k, v in p["theta"].items()),
                                                 f["distance"], f["latent_share"], f["why"]) for p, f in flagged], left=1))
    if rm.dim == 1:
        own = model_data.run_kappas(store)
        kappas = own or model_data.CURVE_KAPPAS
        cpath, best = model_plots.criterion_figure(rm, out / f"{name}_criteria.png", f"{name}: selection criteria over θ",
                                                   kappas)
        files["criteria"] = str(cpath)
        info["criterion_optima"] = best
        info["criterion_kappas"] = list(kappas)
        html += figure(cpath, "EI and ERI(κ) (eq. 4.20, 4.39; ξ = 0, each scaled to max 1 as in Fig. 4.2) and CB(κ) = E + κ s "
                              f"(eq. 4.41) from the same model, at the run's κ = {', '.join(f'{k:g}' for k in kappas)}"
                              + ("" if own else " (the thesis' ±2: the run names no κ in evaluation.kappas)")
                              + "; dots mark each criterion's optimum over θ.")
        html += table(["criterion", f"optimum {rm.names[0]}"], list(best.items()))
    secs = [(f"{name}: cost model", html)]
    ls = model_data.lengthscales(rm)
    if "f" in ls:
        info["lengthscales"] = {k: dict(zip(rm.names, map(float, ls[k]), strict=True)) for k in ("f", "g") if k in ls}
        info["sensitivity"] = {k: dict(zip(rm.names, map(float, ls[f"sens_{k}"]), strict=True)) for k in ("f", "g") if k in ls}
        headers = ["parameter", "ℓ_f (unit)", "ℓ_f (θ units)", "sensitivity f"]
        if "g" in ls:
            headers += ["ℓ_g (unit)", "ℓ_g (θ units)", "sensitivity g"]
        rows = [[n, ls["f"][d], ls["physical_f"][d], ls["sens_f"][d]]
                + ([ls["g"][d], ls["physical_g"][d], ls["sens_g"][d]] if "g" in ls else []) for d, n in enumerate(rm.names)]
        html = table(headers, rows)
        if rm.dim > 1:
            lpath = model_plots.lengthscale_figure(ls, rm.names, out / f"{name}_lengthscales.png",
                                                   f"{name}: relative sensitivity per parameter")
            files["lengthscales"] = str(lpath)
            html = figure(lpath, "1/ℓ_d normalised to a maximum of 1, from the model's unit-scaled length-scales: the longer "
                                 "the length-scale, the less the cost (f) or its noise (g) changes with that parameter "
                                 "(thesis 3.5).") + html
        secs.append((f"{name}: length-scales (relative sensitivity)", html))
    secs.append(model_check.section(rm, name, summary))
    summary["model"] = info
    return secs


def sweep_sections(store: RunStore, out: Path, name: str, sel: list[dict[str, Any]],
                   summary: dict[str, Any]) -> list[tuple[str, str]]:
    """One κ-sweep figure (Fig. 6.7) per selection with two or more κ."""
    from varisk_cli.factory import make_policy
    from varisk_cli.offline import stored_config

    sweeps = model_data.kappa_sweeps(sel, store.theta_names)
    if not sweeps:
        return []
    policy = make_policy(stored_config(store).to_dict()["policy"])
    html = ""
    for sw in sweeps:
        sid = sw["selection"]
        extra = switch_brace_rate(store, sw["theta"][:, 0]) if len(store.theta_names) == 1 else None
        path = model_plots.kappa_sweep_figure(sw, [policy.label(n) for n in store.theta_names], policy.lower, policy.upper,
                                              out / f"{name}_kappa_sweep_{sid}.png",
                                              f"{name}: selection {sid} ({sw['criterion']}) against κ", extra=extra)
        summary["figure_files"][f"kappa_sweep_{sid}"] = str(path)
        note = (" The last panel is the brace rate at θ*: eq. 6.2's p(brace | I, θ*) averaged over the impact "
                "magnitudes I the run's trials sensed (the impacts do not depend on θ)." if extra else "")
        html += figure(path, f"Selection {sid} ({sw['label']}, {len(sw['kappa'])} values of κ): θ* per parameter (axes span "
                             "the policy bounds), then the model's predicted mean and sd at θ*, as stored with the selection."
                       + note)
    return [(f"{name}: selected policy against κ", html)]


def switch_brace_rate(store: RunStore, thresholds: Any) -> dict[str, Any] | None:
    """For a `ubot_switch` run: the brace rate at each threshold, p(brace | I, θ) (eq. 6.2) averaged over
    the impact magnitudes its trials sensed (none sensed: no brace); None for other tasks."""
    from varisk_cli.offline import stored_config
    from varisk_cli.sim.detector import brace_probability

    cfg = stored_config(store).to_dict()
    if cfg["task"]["name"] != "ubot_switch":
        return None
    infos = [json.loads(str(s) or "{}") for s in store.trials()["rollout_info"]]
    mags = np.array([float(i.get("magnitude", float("nan"))) for i in infos])
    if not mags.size:
        return None
    gain = float(cfg["task"]["params"].get("switch_gain", 50.0))
    rate = [float(np.mean(np.where(np.isfinite(mags), brace_probability(np.nan_to_num(mags), t, gain), 0.0)))
            for t in np.asarray(thresholds, dtype=float)]
    return {"brace rate at θ*": np.array(rate)}


def evaluation_sections(store: RunStore, out: Path, name: str, summary: dict[str, Any]) -> list[tuple[str, str]]:
    """Per evaluation: the bar figure (Figs. 4.6, 5.4) and the table of Welch and F tests."""
    html = ""
    stats = []
    for eid in store.evaluation_ids():
        ev = model_data.evaluation_data(store, eid)
        path = model_plots.evaluation_figure(ev, out / f"{name}_evaluation_{eid}.png",
                                             f"{name}: evaluation {eid}"
                                             + (f" of selection {ev['selection']}" if ev["selection"] >= 0 else ""))
        summary["figure_files"][f"evaluation_{eid}"] = str(path)
        has_pred = ev["pred_mean"] is not None
        html += figure(path, f"Evaluation {eid}: {ev['costs'].shape[1]} new rollouts per policy; dots are rollouts (× failed), "
                             "black: sample mean ± 2 sd"
                             + (", orange: the selection's predicted mean ± 2 sd (√V_q)" if has_pred else "")
                             + "; the count of failed rollouts is written above each column, with ★ (▲) where the "
                             "mean (variance) is significantly lower than the column before's (Welch / F-test, p < 0.05; "
                             "as Fig. 5.4)."
                             + ("" if ev["weights"] == store.weights else " Costs under the reweighted cost "
                                + ", ".join(f"{k}={v:g}" for k, v in ev["weights"].items())
                                + " (the selection's, not the run's)."))
        html += table(["policy", "n", "mean", "sd", "failed", "predicted mean", "predicted sd"],
                      [(lab, ev["costs"].shape[1], ev["mean"][i], ev["sd"][i], int(ev["n_failed"][i]),
                        ev["pred_mean"][i] if has_pred else None, ev["pred_sd"][i] if has_pred else None)
                       for i, lab in enumerate(ev["labels"])])
        if ev["tests"]:
            html += table(["a", "b", "Welch t", "df", "p (means)", "F", "df₁", "df₂", "p (variances)", "p < 0.05"],
                          [(t["a"], t["b"], t["welch_t"], t["welch_df"], t["welch_p"], t["f"], t["f_df1"], t["f_df2"], t["f_p"],
                            ", ".join(w for w, q in (("means", t["welch_p"]), ("variances", t["f_p"])) if q < 0.05) or "—")
                           for t in ev["tests"]], left=2)
        stats.append({"evaluation": eid, "selection": ev["selection"], "figure": str(path), "tests": ev["tests"],
                      "policies": [{"label": lab, "n": int(ev["costs"].shape[1]), "mean": float(ev["mean"][i]),
                                    "sd": float(ev["sd"][i]), "n_failed": int(ev["n_failed"][i]),
                                    "pred_mean": float(ev["pred_mean"][i]) if has_pred else None,
                                    "pred_sd": float(ev["pred_sd"][i]) if has_pred else None}
                                   for i, lab in enumerate(ev["labels"])]})
    summary["evaluation_stats"] = stats
    return [(f"{name}: evaluations", html)]


def comparison(stores: list[RunStore], out: Path) -> tuple[list[tuple[str, str]], dict[str, Any]]:
    """Runs side by side: one table, best-so-far curves on one figure, a table of the runs' models,
    and, per task, the runs' models over θ on one scale (1-D and 2-D runs of the same parameters)."""
    from varisk_cli.report.aggregate import run_curve
    from varisk_cli.report.data import trial_summary

    plt = plots._plt()
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    rows = []
    for store in stores:
        s = trial_summary(store)
        curve, kind = run_curve(store)
        ax.plot(curve, "-" if kind == "incumbent" else ":", label=f"{s['name']} ({'model incumbent' if kind == 'incumbent' else 'running median'})")
        rows.append((s["name"], s["task"], s["algorithm"], s["n_trials"], s["failed"],
                     None if s["best"] is None else s["best"]["cost"]))
    ax.set_xlabel("trial")
    ax.set_ylabel("cost")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "comparison_learning.png"
    save_figure(fig, path)
    plt.close(fig)
    html = table(["run", "task", "algorithm", "trials", "failed", "best cost"], rows, left=3) + _joint_table(stores) + figure(path, "All runs: solid, the model's predicted mean cost at its incumbent after each trial; dotted, "
                                                                                   "for runs without model snapshots, the running median of the trial costs.")
    summary: dict[str, Any] = {"comparison": [list(r) for r in rows], "comparison_figure": str(path)}
    model_html, model_summary = _compare_models(stores, out)
    summary.update(model_summary)
    return [("comparison", html + model_html)], summary


def _joint_table(stores: list[RunStore]) -> str:
    """Selections and evaluations of all runs in one table: per run and κ of its end-of-run
    selection, θ*, the predicted mean and sd there, and the evaluated sample mean, sd and failures."""
    from varisk_cli.report.aggregate import end_of_run_picks

    rows = []
    for store in stores:
        sid, picks = end_of_run_picks(store)
        for k, r in sorted(picks.items()):
            rows.append((store.attrs.get("name"), sid, k, ", ".join(f"{n}={v:.4g}" for n, v in zip(store.theta_names, r["theta"], strict=True)),
                         r["pred_mean"], r["pred_sd"], r["eval_mean"] if r["n"] else None, r["eval_sd"] if r["n"] else None,
                         f"{r['n_failed']}/{r['n']}" if r["n"] else None))
    if not rows:
        return ""
    return ("<h3>selections and evaluations, all runs</h3>"
            + table(["run", "selection", "κ", "θ*", "predicted mean", "predicted sd", "evaluated mean", "evaluated sd", "failed"],
                    rows, left=1)
            + "<p>Per run, its end-of-run selection (label “evaluation”, else its latest selection with κ): the model's "
              "prediction at θ* and, where that selection was evaluated, the sample mean and sd of the new rollouts.</p>")


def _compare_models(stores: list[RunStore], out: Path) -> tuple[str, dict[str, Any]]:
    """The models table and one side-by-side model figure per group of ≥ 2 runs (same task and
    parameters, D ≤ 2) that all have a model."""
    models: list[tuple[str, str, model_data.RunModel | None, str]] = []
    for store in stores:
        rm, note = model_data.run_model(store)
        models.append((str(store.attrs.get("name")), str(store.attrs.get("task")), rm, note))
    rows: list[tuple[Any, ...]] = []
    for name, _, rm, note in models:
        if rm is None:
            rows.append((name, "—", None, note, None))
            continue
        ls = model_data.lengthscales(rm)
        rows.append((name, f"{rm.kind.upper()} ({rm.source})", rm.n_fit,
                     ", ".join(f"{n}={v:.3g}" for n, v in zip(rm.names, ls.get("f", []), strict=False)),
                     ", ".join(f"{n}={v:.3g}" for n, v in zip(rm.names, ls.get("g", []), strict=False)) or None))
    html = table(["run", "model", "fitted on", "ℓ_f (unit)", "ℓ_g (unit)"], rows, left=2)
    groups: dict[tuple[str, tuple[str, ...]], list[tuple[str, model_data.RunModel]]] = {}
    for name, task, rm, _ in models:
        if rm is not None and rm.dim <= 2:
            groups.setdefault((task, tuple(rm.names)), []).append((name, rm))
    files = {}
    for n, ((task, names), runs) in enumerate(sorted(groups.items())):
        if len(runs) < 2:
            continue
        path = model_plots.comparison_model_figure(runs, out / f"comparison_models_{n}.png",
                                                   f"{task}: the runs' models over {', '.join(names)}")
        files[task if task not in files else f"{task} ({n})"] = str(path)
        what = ("each run's predicted mean ± 2 sd (√V_q, eq. 4.10) with its trials (× failed), and every run's predicted sd "
                "in the last panel (as Fig. 4.3b vs c)" if len(names) == 1 else
                "each run's predicted sd (√V_q, eq. 4.10) on one colour scale, trials overlaid")
        html += figure(path, f"Runs of {task}: " + what + ". Models as in each run's own section: "
                       + "; ".join(f"{name}: {rm.describe()}" for name, rm in runs) + ".")
    return html, {"comparison_models": [{"run": r[0], "model": r[1], "n_fit": r[2]} for r in rows],
                  "comparison_model_figures": files}
