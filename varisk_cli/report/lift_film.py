"""Filmstrips of stored `ubot_lift` rollouts (thesis Fig. 5.3): the lift with the bottle and its contents.

The stored trial is run again from its θ and rollout seed (`varisk_cli.sim.lift.simulate_lift`
keeps the full state at every 100 Hz sample), its cost compared with the stored one, and chosen
instants drawn from the side with MuJoCo's offscreen renderer: the bottle's shell is translucent,
so the liquid (blue: the rigid part m₀ as a cylinder, the sloshing mass m₁ as a sphere on its
pendulum) shows inside it. Frames are spread evenly over the episode, to its early end or the fall.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from varisk_cli.report.filmstrip import _RENDER_ASSETS, make_renderer, write_gif, write_strip
from varisk_cli.seeding import rng_from_seed
from varisk_cli.sim.lift import lift_xml
from varisk_cli.tasks.base import Rollout
from varisk_cli.tasks.ubot_lift import UbotLift

Array = np.ndarray
_ROBOT = ((("l_", "r_"), (0.95, 0.6, 0.1, 1.0)), (("torso",), (0.2, 0.4, 0.8, 1.0)),
          (("wheel",), (0.15, 0.15, 0.15, 1.0)), (("base",), (0.3, 0.3, 0.35, 1.0)))


def render_model(task: UbotLift) -> mujoco.MjModel:
    """The lifting model with colours, a sky and a checker floor (a copy for pictures only)."""
    xml = lift_xml(task.sim_params, task.bottle).replace("<worldbody>", _RENDER_ASSETS + "<worldbody>", 1)
    m = mujoco.MjModel.from_xml_string(xml)
    own = {m.geom(n).id for n in ("bottle", "liquid", "slosh", "handle", "claw_l", "claw_r")}
    for g in range(m.ngeom):
        if g in own:
            continue
        body = m.body(m.geom_bodyid[g]).name
        for prefixes, rgba in _ROBOT:
            if body.startswith(prefixes):
                m.geom_rgba[g] = rgba
                break
    m.geom_rgba[m.geom("bob").id] = (0, 0, 0, 0)  # the idle impact pendulum is not part of the lift
    floor = m.geom("floor").id
    m.geom_matid[floor] = m.material("grid").id
    m.geom_rgba[floor] = (1.0, 1.0, 1.0, 1.0)
    m.vis.headlight.ambient[:] = 0.45
    m.vis.headlight.diffuse[:] = 0.55
    return m


def render_lift(task: UbotLift, states: list[Array] | Array, *, width: int = 360, height: int = 480) -> list[Array]:
    """Images (height, width, 3) of the lift at the given FULLPHYSICS states, from the robot's right
    side (the lifting arm faces the camera), following the robot and the bottle."""
    m = render_model(task)
    d = mujoco.MjData(m)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth, cam.elevation = 90.0, -10.0
    tan_half = math.tan(math.radians(m.vis.global_.fovy) / 2.0)
    cam.distance = 0.7 / tan_half  # a 1.4 m tall view
    renderer = make_renderer(m, height, width)
    images = []
    try:
        for st in states:
            mujoco.mj_setState(m, d, np.asarray(st, dtype=float), mujoco.mjtState.mjSTATE_FULLPHYSICS)
            mujoco.mj_forward(m, d)
            x = 0.5 * (float(d.body("base").xpos[0]) + float(d.site("bottle").xpos[0]))
            cam.lookat[:] = (x, 0.0, 0.55)
            renderer.update_scene(d, camera=cam)
            images.append(renderer.render().copy())
    finally:
        renderer.close()
    return images


def render_lift_trial(task: UbotLift, theta: Array, seed: int, stored_cost: float, weights: dict[str, float],
                      target: Path, *, frames: int = 8, gif: bool = False, title: str = "") -> dict[str, Any]:
    """Replay one stored lift and write its filmstrip (and GIF); the summary `varisk render` prints."""
    from varisk_cli.tasks.base import total_cost

    res = task.simulate(np.asarray(theta, dtype=float)[None, :], [rng_from_seed(seed)], keep_states=True)
    r: Rollout = task.episode(res, 0)
    cost = total_cost(r.terms, weights)
    matches = bool(np.isclose(cost, stored_cost, rtol=1e-9, atol=1e-12))
    n = len(res.states[0])
    idx = np.unique(np.linspace(0, n - 1, frames).round().astype(int))
    times = res.t[idx]
    outcome = ("fell" if r.failed else f"goal at {r.info['end_time']:.2f} s" if r.info["reached"] else "no goal by T")
    info = {**r.info, "window_start": 0.0, "fail_time": r.info["fail_time"]}
    shown = Rollout(terms=r.terms, series=r.series, failed=r.failed, diverged=r.diverged, info=info)
    write_strip(target, render_lift(task, res.states[0][idx]), times, shown,
                f"{title}: {outcome}, cost {cost:.4g}" + ("" if matches else f" (stored {stored_cost:.4g}: the simulator changed)"))
    out: dict[str, Any] = {"png": str(target), "seed": seed, "stored_cost": stored_cost, "replayed_cost": cost,
                           "matches": matches, "failed": r.failed, "diverged": r.diverged, "momentum": 0.0,
                           "reached": bool(r.info["reached"]), "end_time": r.info["end_time"],
                           "frame_times": times.tolist()}
    if gif:
        every = np.arange(0, n, 4)  # 25 frames/s from the 100 Hz samples
        out["gif"] = str(write_gif(target.with_suffix(".gif"), render_lift(task, res.states[0][every])))
    return out
