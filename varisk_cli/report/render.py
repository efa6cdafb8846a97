"""`varisk render`: which film a stored trial gets — the impact, bracing and switching tasks'
side view (`filmstrip`) or the heavy lift's (`lift_film`, which builds on `filmstrip`'s renderer
and strip layout). Kept apart from both so each arrow points down: render → lift_film → filmstrip.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.report.filmstrip import frame_times, render_frames, replay, write_gif, write_strip
from varisk_cli.report.lift_film import render_lift_trial
from varisk_cli.tasks._ubot import UbotTask
from varisk_cli.tasks.ubot_lift import UbotLift


def theta_text(cfg: Any, theta: np.ndarray) -> str:
    """θ by name with units for a title: ``λ_left = 15 1/s, ...`` (``t1 = 0.3 s``)."""
    from varisk_cli.factory import make_policy

    policy = make_policy(cfg.to_dict()["policy"])
    return ", ".join(f"{n} = {v:.3g}" + (f" {policy.units[n]}" if policy.units.get(n) else "")
                     for n, v in zip(policy.names, theta, strict=True))


def renderable_tasks() -> list[str]:
    """The registered tasks `render_trial` can draw (the MuJoCo ones)."""
    from varisk_cli.tasks.registry import get_task_class, task_names

    return [n for n in task_names() if issubclass(get_task_class(n), (UbotTask, UbotLift))]


def render_trial(run_dir: str | Path, trial: int, *, out: Path | None = None, frames: int = 8,
                 duration: float = 1.5, gif: bool = False) -> dict[str, Any]:
    """Replay trial ``trial`` of a stored run and write its filmstrip (and GIF); return a summary.

    Raises:
        UserError: the run's task is not a MuJoCo task, the trial does not exist, or there is no GL.
    """
    from varisk_cli.factory import build_task, task_spec
    from varisk_cli.offline import stored_config
    from varisk_cli.store.run import RunStore
    from varisk_cli.tasks.base import total_cost

    store = RunStore.open(run_dir)
    cfg = stored_config(store)
    task = build_task(task_spec(cfg))
    if isinstance(task, UbotLift):  # the heavy lift (Fig. 5.3): its own replay and camera
        rows = store.trials()
        if not 0 <= trial < store.n_trials:
            raise store.missing_trial(trial)
        theta = np.asarray(rows["theta"][trial], dtype=float)
        target = out or store.dir / "render" / f"trial_{trial:06d}.png"
        res = render_lift_trial(task, theta, int(rows["seed"][trial]), float(rows["cost"][trial]), store.weights,
                                Path(target), frames=frames, gif=gif,
                                title=f"{cfg.name} trial {trial}: {theta_text(cfg, theta)}")
        res.update(trial=trial, theta=theta.tolist(),
                   mjcf_matches=store.provenance().get("mjcf_sha256") == task.provenance()["mjcf_sha256"])
        return res
    if not isinstance(task, UbotTask):
        raise UserError("RUN", f"task {cfg.task.name!r} is not a MuJoCo task, so there is nothing to render",
                        f"render runs of {', '.join(renderable_tasks())}")
    rows = store.trials()
    if not 0 <= trial < store.n_trials:
        raise store.missing_trial(trial)
    theta = np.asarray(rows["theta"][trial], dtype=float)
    seed = int(rows["seed"][trial])
    rep = replay(task, theta, seed)
    stored = float(rows["cost"][trial])
    cost = total_cost(rep.rollout.terms, store.weights)
    matches = bool(np.isclose(cost, stored, rtol=1e-9, atol=1e-12) or (math.isnan(cost) and math.isnan(stored)))
    times = frame_times(rep.rollout, frames, duration)
    images = render_frames(task, rep, times)
    target = out or store.dir / "render" / f"trial_{trial:06d}.png"
    r = rep.rollout
    outcome = (f"failed at {r.info['fail_time'] - r.info['window_start']:+.2f} s" if r.failed else "recovered")
    if "damage_probability" in r.info:  # ubot_brace: the failure flag is the hardware damage
        outcome = "braced, " + ("an elbow cable broke" if r.failed else "no damage")
    elif r.info.get("braced") == 1.0:  # ubot_switch
        outcome = "braced (the switch chose it)"
    elif r.info.get("late_brace") == 1.0:
        outcome += ", braced late"
    if r.diverged:
        outcome = "diverged"
    title = (f"{cfg.name} trial {trial}: {theta_text(cfg, theta)}; {r.info['momentum']:.2f} Ns, {outcome}, "
             f"cost {cost:.4g}" + ("" if matches else f" (stored {stored:.4g}: the simulator changed)"))
    write_strip(Path(target), images, times, r, title)
    result: dict[str, Any] = {
        "png": str(target), "trial": trial, "theta": theta.tolist(), "seed": seed, "stored_cost": stored,
        "replayed_cost": cost, "matches": matches, "failed": r.failed, "diverged": r.diverged, "outcome": outcome,
        "momentum": r.info["momentum"], "frame_times": (times - r.info["window_start"]).tolist(),
        "mjcf_matches": store.provenance().get("mjcf_sha256") == task.provenance()["mjcf_sha256"],
    }
    if gif:
        anim_times = frame_times(rep.rollout, max(2, round(25.0 * (duration + 0.1)) + 1), duration)
        result["gif"] = str(write_gif(Path(target).with_suffix(".gif"), render_frames(task, rep, anim_times)))
    return result
