"""Closed-loop uBot-5 rollouts against open-loop ``mujoco.rollout``, in CPU seconds on one thread
(one JSON line per measurement, so the figures read the same on a loaded machine).

For each controller and batch size B, in rounds that alternate the three (a shared machine slows
them alike):

(ii)  open-loop ``mujoco.rollout`` of B episodes, zero controls, one call (the robot falls over and
      lies on the floor) — the issue's yardstick;
(ii') open-loop ``mujoco.rollout`` of the *same* episodes as (iii): the controls the closed loop
      produced, recorded and replayed in one call from the same initial states — identical physics,
      no Python between the steps, so (iii)/(ii') is the cost of closing the loop alone;
(iii) the varisk closed-loop engine (`simulate_batch`, ``nthread=1``): the sensors, the LQR, the
      detectors and the arm controller evaluated every control tick, episode setup included. Both
      controllers here run on the compiled episode loop (`varisk_cli.sim.compiled`; timed after its
      first call has loaded its machine code); ``numpy_engine_over_open`` is the same with
      ``VARISK_SIM_JIT=0`` (the numpy engine, which every other controller runs on).

Each is timed with ``time.thread_time`` (everything runs on the calling thread: the rollouts with
``nthread=0``, the engine with ``nthread=1``). ``closed_over_open`` = t(ii)/t(iii) on the best times
(1.0: closing the loop costs nothing); ``median_round_*`` is the median of the per-round ratios.
Goals (issue 25): ≥ 0.8 at B = 1, ≥ 0.95 at B ≥ 32. Also printed once: (i) plain ``mj_step`` and
(iv) the per-step Python reference (`simulate_reference`).

Controllers: ``hold`` (`HoldArms`, fixed arms; the figure the issue quotes), ``spline``
(`SplineArms`, the cubic-spline responses of ``ubot_impact``, ch. 3) and ``exponential``
(`ExponentialArms`, the power profiles of ``ubot_variable_risk``, θ drawn in its default bounds).

    OMP_NUM_THREADS=1 python experiments/bench_rollouts.py --batch 1 32 64 --horizon 2.0 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable

import mujoco
import mujoco.rollout
import numpy as np

from varisk_cli.sim import HoldArms, UbotParams, simulate_batch, simulate_reference
from varisk_cli.sim.arms import ArmController
from varisk_cli.sim.model import build_model, initial_state, release_angle
from varisk_cli.sim.policy_controllers import ExponentialArms, SplineArms

MOMENTUM = 6.7
GOAL_B1, GOAL_BATCH = 0.8, 0.95
#: `ubot_variable_risk`'s default power_direction and retraction threshold
DIRECTION = [-1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0]


def cpu_time(fn: Callable[[], object]) -> float:
    """CPU seconds of the calling thread spent in ``fn()``."""
    t0 = time.thread_time()
    fn()
    return time.thread_time() - t0


def make_controller(name: str, p: UbotParams, batch: int) -> ArmController:
    if name == "hold":
        return HoldArms(p)
    if name == "spline":  # the cubic-spline responses of ubot_impact (ch. 3), θ inside its speed limits
        rng = np.random.default_rng(0)
        t_wp = rng.uniform(0.2, 0.5, batch)
        thetas = np.column_stack([rng.uniform(-0.6, 0.6, (batch, 2)), t_wp, t_wp + rng.uniform(0.4, 1.0, batch)])
        return SplineArms(thetas, p, [0.0, 0.0])
    if name == "exponential":
        thetas = np.random.default_rng(0).uniform(1.0, 15.0, (batch, 3))
        return ExponentialArms(thetas, p, DIRECTION, 0.25)
    raise SystemExit(f"--controllers: unknown {name!r}; known: hold, spline, exponential")


def record_closed_loop(p: UbotParams, ctl: ArmController, batch: int, horizon: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Initial states (B, nstate) and per-step controls (B, T, nu) of the closed-loop episodes that
    (iii) simulates, captured by wrapping the engine's control callback (benchmark instrumentation)."""
    from varisk_cli.sim import engine

    captured: list[np.ndarray] = []
    starts: list[np.ndarray] = []
    original_controls, original_setup = engine._Loop.controls, engine._setup

    def controls(self: engine._Loop, tick: int, state: np.ndarray, sens: np.ndarray) -> np.ndarray:
        ctrl = original_controls(self, tick, state, sens)
        captured.append(ctrl.copy())
        return ctrl

    def setup(*a: object, **k: object) -> tuple[object, ...]:
        out = original_setup(*a, **k)  # type: ignore[arg-type]
        starts.append(out[3].copy())
        return out

    engine._Loop.controls, engine._setup = controls, setup  # type: ignore[method-assign, assignment]
    jit = os.environ.get("VARISK_SIM_JIT")
    os.environ["VARISK_SIM_JIT"] = "0"  # the numpy engine, whose callback can be wrapped (same bits)
    try:
        # one group (nthread=1), so the wrapped callback sees the whole batch in order
        simulate_batch(p, ctl, MOMENTUM, [np.random.default_rng(i) for i in range(batch)], horizon, nthread=1)
    finally:
        engine._Loop.controls, engine._setup = original_controls, original_setup  # type: ignore[method-assign]
        _restore_jit(jit)
    per_tick = np.stack(captured, axis=1)  # (B, ticks, nu)
    return starts[0], np.repeat(per_tick, p.control_substeps, axis=1)


def _restore_jit(value: str | None) -> None:
    if value is None:
        os.environ.pop("VARISK_SIM_JIT", None)
    else:
        os.environ["VARISK_SIM_JIT"] = value


def bench(p: UbotParams, name: str, batch: int, horizon: float, repeats: int) -> dict[str, object]:
    ctl = make_controller(name, p, batch)
    m = build_model(p, ctl.mode)
    n_steps = round(horizon / p.timestep)
    s0 = initial_state(m, p, release_angle(p, MOMENTUM))
    states = np.tile(s0, (batch, 1))
    zeros = np.zeros((batch, n_steps, m.nu))
    replay_states, replay_ctrl = record_closed_loop(p, ctl, batch, horizon)
    datas = [mujoco.MjData(m)]

    def closed() -> None:
        simulate_batch(p, ctl, MOMENTUM, [np.random.default_rng(i) for i in range(batch)], horizon, nthread=1)

    def closed_numpy() -> None:
        jit = os.environ.get("VARISK_SIM_JIT")
        os.environ["VARISK_SIM_JIT"] = "0"
        try:
            closed()
        finally:
            _restore_jit(jit)

    closed()  # the compiled loop's first call loads (or, on a fresh checkout, compiles) its machine code
    runs: dict[str, list[float]] = {"open": [], "closed": [], "replay": [], "numpy": []}
    with mujoco.rollout.Rollout(nthread=0) as pool:
        for _ in range(repeats):
            runs["open"].append(cpu_time(lambda: pool.rollout(m, datas, states, zeros)))
            runs["closed"].append(cpu_time(closed))
            runs["replay"].append(cpu_time(lambda: pool.rollout(m, datas, replay_states, replay_ctrl)))
            runs["numpy"].append(cpu_time(closed_numpy))
    o, c, r, nump = (np.array(runs[k]) for k in ("open", "closed", "replay", "numpy"))
    goal = GOAL_B1 if batch == 1 else GOAL_BATCH
    ticks = n_steps // p.control_substeps
    ratio = float(o.min() / c.min())
    return {"bench": "closed_vs_open_loop", "controller": name, "batch": batch, "steps": batch * n_steps,
            "cpu_s_open": round(float(o.min()), 5), "cpu_s_replay": round(float(r.min()), 5),
            "cpu_s_closed": round(float(c.min()), 5),
            "us_per_episode_tick_open": round(float(o.min()) / (batch * ticks) * 1e6, 2),
            "us_per_episode_tick_closed": round(float(c.min()) / (batch * ticks) * 1e6, 2),
            "closed_over_open": round(ratio, 3), "closed_over_replay": round(float(r.min() / c.min()), 3),
            "cpu_s_closed_numpy_engine": round(float(nump.min()), 5),
            "numpy_engine_over_open": round(float(o.min() / nump.min()), 3),
            "median_round_closed_over_open": round(float(np.median(o / c)), 3),
            "median_round_closed_over_replay": round(float(np.median(r / c)), 3),
            "goal": goal, "meets_goal": ratio >= goal}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 32, 64])
    ap.add_argument("--horizon", type=float, default=2.0, help="simulated seconds per episode")
    ap.add_argument("--controllers", nargs="+", default=["hold", "spline", "exponential"])
    ap.add_argument("--reference-episodes", type=int, default=1, help="episodes of (iv); 0: skip it")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    p = UbotParams()
    m = build_model(p)
    n_steps = round(args.horizon / p.timestep)
    s0 = initial_state(m, p, release_angle(p, MOMENTUM))
    print(json.dumps({"mujoco": mujoco.__version__, "numpy": np.__version__, "cpus": os.cpu_count(),
                      "omp_num_threads": os.environ.get("OMP_NUM_THREADS"), "batch": args.batch,
                      "horizon_s": args.horizon, "timestep": p.timestep, "control_substeps": p.control_substeps,
                      "timer": "time.thread_time, one thread"}), flush=True)

    d = mujoco.MjData(m)

    def plain() -> None:
        mujoco.mj_setState(m, d, s0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_step(m, d, nstep=n_steps)

    best = min(cpu_time(plain) for _ in range(args.repeats))
    print(json.dumps({"bench": "i_mj_step_no_control", "steps": n_steps, "cpu_s": round(best, 5)}), flush=True)
    for name in args.controllers:
        for batch in args.batch:
            print(json.dumps(bench(p, name, batch, args.horizon, args.repeats)), flush=True)
    k = args.reference_episodes
    if k > 0:
        t = cpu_time(lambda: simulate_reference(p, HoldArms(p), MOMENTUM, [np.random.default_rng(i) for i in range(k)],
                                                args.horizon))
        print(json.dumps({"bench": "iv_python_per_step_loop", "controller": "hold", "steps": k * n_steps,
                          "cpu_s": round(t, 5)}), flush=True)


if __name__ == "__main__":
    main()
