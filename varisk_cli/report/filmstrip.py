"""Filmstrips of stored uBot-5 rollouts (like thesis Figs. 3.4 and 4.7), replayed in MuJoCo.

A stored trial keeps its θ and its rollout seed, and an episode's randomness comes only from the
generator built from that seed (`varisk_cli.seeding.rng_from_seed`), so the episode can be run
again exactly. `replay` runs it through the engine's per-step reference loop
(`varisk_cli.sim.engine.simulate_reference`, bit-identical to the batched engine the run used)
while a MuJoCo control callback copies ``qpos`` at every physics step; the replayed cost is
compared with the stored one, which tells whether the simulator changed since the run.
`render_frames` draws chosen instants with MuJoCo's offscreen renderer (``mujoco.Renderer``:
EGL or OSMesa, selected by the ``MUJOCO_GL`` environment variable before mujoco is imported) from a
side camera that follows the robot; `write_strip` lays them out left to right with their times, frames after a
failure outlined in red (as in Fig. 3.4); `write_gif` writes an animation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from varisk_cli.errors import UserError
from varisk_cli.report.files import replacing, save_figure
from varisk_cli.seeding import rng_from_seed
from varisk_cli.sim.engine import simulate_reference
from varisk_cli.sim.lqr import design_lqr
from varisk_cli.sim.model import build_model, ubot_xml
from varisk_cli.tasks._ubot import UbotTask
from varisk_cli.tasks.base import Rollout

Array = np.ndarray

GL_HELP = ("Rendering needs an offscreen OpenGL context, chosen by the MUJOCO_GL environment variable. "
           "Hardware or Mesa EGL: `apt-get install -y libegl1` and run with MUJOCO_GL=egl (varisk's default); "
           "pure software rendering: `apt-get install -y libosmesa6` and run with MUJOCO_GL=osmesa. "
           "Everything else in varisk works without OpenGL.")

#: Colours (RGBA) by body-name prefix, so robot, arms and pendulum stand apart in the frames.
_COLOURS = (("bob", (0.85, 0.15, 0.1, 1.0)), ("l_", (0.95, 0.6, 0.1, 1.0)), ("r_", (0.95, 0.6, 0.1, 1.0)),
            ("torso", (0.2, 0.4, 0.8, 1.0)), ("wheel", (0.15, 0.15, 0.15, 1.0)), ("base", (0.3, 0.3, 0.35, 1.0)))

#: A sky and a 10 cm checker floor (so wheel travel is visible), added to the render copy only.
_RENDER_ASSETS = """<asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="1 1 1" rgb2="0.75 0.85 0.95" width="64" height="64"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.7 0.7 0.7" width="64" height="64"/>
    <material name="grid" texture="grid" texrepeat="10 10" texuniform="true"/>
  </asset>
  """


@dataclass
class Replay:
    """One stored episode run again.

    Attributes:
        rollout: what the task reports for the replayed episode (terms, series, flags, info).
        times: (S,) physics-step times (s) from the bob's release.
        qpos: (S, nq) MuJoCo positions at those times.
    """

    rollout: Rollout
    times: Array
    qpos: Array


def replay(task: UbotTask, theta: Array, seed: int) -> Replay:
    """Run the episode of θ (shape (D,)) with the rollout seed ``seed`` again, recording every step."""
    params = task.sim_params
    # compile the models and design the LQR before the callback is installed: a model compiled while
    # a Python control callback is set fails in MuJoCo's engine
    build_model(params, task.mode)
    design_lqr(params)
    steps: dict[int, Array] = {}

    def capture(m: Any, d: Any) -> None:
        # Called by mj_forward in every mj_step. Setup code (LQR design, initial state) runs mj_forward
        # on other MjData at t = 0 first, so the last call per step index is the episode's own.
        steps[round(d.time / params.timestep)] = np.array(d.qpos)

    mujoco.set_mjcb_control(capture)
    try:
        res = task.simulate(np.asarray(theta, dtype=float)[None, :], [rng_from_seed(seed)], engine=simulate_reference)
    finally:
        mujoco.set_mjcb_control(None)
    keys = sorted(steps)
    return Replay(task.rollouts(res)[0], np.array(keys) * params.timestep, np.stack([steps[k] for k in keys]))


def frame_times(rollout: Rollout, n: int, duration: float, before: float = 0.1, impact_span: float = 0.12) -> Array:
    """(n,) instants (s) from ``before`` s ahead of the detected impact to ``duration`` s after it.

    For n ≥ 4 the first third of the frames fall within ``impact_span`` s of the impact (the bob
    closing in, contact, the push), the rest evenly up to ``duration`` — evenly spaced frames
    straddle the impact with none showing it. Frames stay sorted and distinct.
    """
    start = rollout.info["window_start"]
    if n < 4 or duration <= impact_span:
        return np.asarray(start - before + np.linspace(0.0, duration + before, n))
    k = max(3, n // 3)
    near = np.linspace(-before, impact_span, k)
    far = np.linspace(impact_span, duration, n - k + 1)[1:]
    return np.asarray(start + np.concatenate([near, far]))


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """``mujoco.Renderer``, or a `UserError` explaining how to get OpenGL when there is none."""
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as err:
        raise UserError("render", f"MuJoCo could not open an offscreen OpenGL context ({type(err).__name__}: {err})",
                        GL_HELP) from None


def _render_model(task: UbotTask) -> mujoco.MjModel:
    """A private copy of the simulated model with colours and lighting for pictures."""
    xml = ubot_xml(task.sim_params, task.mode).replace("<worldbody>", _RENDER_ASSETS + "<worldbody>", 1)
    m = mujoco.MjModel.from_xml_string(xml)
    for g in range(m.ngeom):
        body = m.body(m.geom_bodyid[g]).name
        for prefix, rgba in _COLOURS:
            if body.startswith(prefix):
                m.geom_rgba[g] = rgba
                break
    floor = m.geom("floor").id
    m.geom_matid[floor] = m.material("grid").id
    m.geom_rgba[floor] = (1.0, 1.0, 1.0, 1.0)
    m.vis.headlight.ambient[:] = 0.45
    m.vis.headlight.diffuse[:] = 0.55
    m.vis.rgba.haze[:] = (1.0, 1.0, 1.0, 1.0)
    return m


def _camera_targets(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[Array, Array]:
    """World x–z extents (2,), (2,) of the robot's bodies and, when it hangs within 0.6 m of them,
    the bob: what a frame must show."""
    bob = m.body("bob").id
    robot = [b for b in range(1, m.nbody) if b != bob]
    pts = [d.xpos[b][[0, 2]] for b in robot]
    bob_xz = d.geom_xpos[m.geom("bob").id][[0, 2]]
    lo, hi = np.min(pts, axis=0), np.max(pts, axis=0)
    if float(np.max(np.maximum(lo - bob_xz, bob_xz - hi))) < 0.6:
        lo, hi = np.minimum(lo, bob_xz), np.maximum(hi, bob_xz)
    return lo, hi


def render_frames(task: UbotTask, rep: Replay, times: Array | Sequence[float], *, width: int = 360,
                  height: int = 480) -> list[Array]:
    """Images (height, width, 3) uint8 of the replayed episode at ``times`` (s), from the side.

    The camera looks along +y (the robot faces right, the pendulum hangs on the left) and follows
    the robot frame by frame: it centres on the robot's bodies (and the bob while it is within
    0.6 m of them); one distance for the strip, as close as lets every frame's bodies fit with a
    0.25 m margin, between a 1.0 m and a 1.6 m wide view — so a fallen robot stays large and is
    seen lying on the floor, where one fixed shot over the base's whole travel left it ~10 % of
    the frame. The checker floor shows how far it moved.
    """
    m = _render_model(task)
    d = mujoco.MjData(m)
    idx = [int(np.clip(np.searchsorted(rep.times, t, side="right") - 1, 0, len(rep.times) - 1)) for t in times]
    # visible half-width at distance r is r·tan(fovy/2)·width/height (and r·tan(fovy/2) high)
    tan_half = math.tan(math.radians(m.vis.global_.fovy) / 2.0)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth, cam.elevation = 90.0, -8.0
    extents = []
    for i in idx:
        d.qpos[:] = rep.qpos[i]
        mujoco.mj_forward(m, d)
        extents.append(_camera_targets(m, d))
    # one distance for the whole strip (so sizes compare across frames): the closest that fits
    # every frame's robot (+ bob) with a margin, between a 1.0 m and a 1.6 m wide view
    need = max(max((0.5 * float(hi[0] - lo[0]) + 0.25) / (tan_half * width / height),
                   (0.5 * max(float(hi[1]), 0.0) + 0.2) / tan_half) for lo, hi in extents)
    cam.distance = float(np.clip(need, 0.5 / (tan_half * width / height), 0.8 / (tan_half * width / height)))
    renderer = make_renderer(m, height, width)
    try:
        images = []
        for i, (lo, hi) in zip(idx, extents, strict=True):
            d.qpos[:] = rep.qpos[i]
            mujoco.mj_forward(m, d)
            cam.lookat[:] = (0.5 * float(lo[0] + hi[0]), 0.0, max(0.5 * max(float(hi[1]), 0.0), 0.25))
            renderer.update_scene(d, camera=cam)
            images.append(renderer.render().copy())
    finally:
        renderer.close()
    return images


def write_strip(path: Path, images: Sequence[Array], times: Array | Sequence[float], rollout: Rollout, title: str) -> Path:
    """A PNG: the frames left to right, each labelled with its time after the impact; frames at or after
    the latched failure are outlined in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = rollout.info["window_start"]
    fail = rollout.info["fail_time"]
    import textwrap

    n = len(images)
    # wrap the title to the strip's width (about 11 characters per inch at 9 pt) instead of cutting it
    lines = textwrap.wrap(title, width=max(30, int(11 * 1.9 * n)))
    fig, axes = plt.subplots(1, n, figsize=(1.9 * n, 3.0 + 0.17 * len(lines)), squeeze=False)
    for ax, img, t in zip(axes[0], images, times, strict=True):
        ax.imshow(img)
        ax.set_xticks([])
        ax.set_yticks([])
        failed = math.isfinite(fail) and t >= fail
        for spine in ax.spines.values():
            spine.set_edgecolor("red" if failed else "0.6")
            spine.set_linewidth(3.0 if failed else 0.8)
        ax.set_title(f"t = {t - t0:+.2f} s", fontsize=9, color="red" if failed else "black")
    fig.suptitle("\n".join(lines), fontsize=9)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.05 * len(lines)))
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def write_gif(path: Path, images: Sequence[Array], fps: float = 25.0) -> Path:
    """An animated GIF of the frames at ``fps`` (the thesis' video ran at 25 frames/s)."""
    from PIL import Image

    frames = [Image.fromarray(img) for img in images]
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=round(1000.0 / fps),
                       loop=0)
    return path
