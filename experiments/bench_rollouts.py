"""Throughput of the uBot-5 simulation, in physics steps per second (one JSON line per measurement).

(i)   ``mj_step`` on the uBot model, no control, one thread;
(ii)  open-loop ``mujoco.rollout`` of a batch, all cores, one call, zero controls (the robot
      falls over and lies on the floor);
(ii') open-loop ``mujoco.rollout`` of the *same* episodes as (iii): the controls the closed loop
      produced, recorded and replayed in one call from the same initial states — identical physics,
      no Python between the steps, so (iii)/(ii') is the cost of closing the loop;
(iii) the varisk closed-loop engine (`simulate_batch`): a batch of impact episodes, the LQR, the
      detectors and the arm controller evaluated every control tick, all cores;
(iv)  the naive per-step Python loop (`simulate_reference`).
Target: (iii) ≥ 0.8 × (ii). A balancing robot with its wheels and arms driven costs MuJoCo more per
step than a fallen one with zero controls, which is why (ii') is reported too. Each measurement
is the best of ``--repeats`` rounds of (ii), (iii) and (ii') in turn (the machine may be shared); the
ratios are given for the best times and as the median of the per-round ratios.

    python experiments/bench_rollouts.py --batch 64 --horizon 2.0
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
from varisk_cli.sim.model import build_model, initial_state, release_angle


def best_time(fn: Callable[[], object], repeats: int) -> float:
    """Shortest wall time (s) of ``repeats`` calls."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def emit(name: str, steps: int, seconds: float, **extra: object) -> float:
    rate = steps / seconds
    print(json.dumps({"bench": name, "steps": steps, "seconds": round(seconds, 4), "steps_per_s": round(rate),
                      **extra}), flush=True)
    return rate


def record_closed_loop(p: UbotParams, batch: int, horizon: float) -> tuple[np.ndarray, np.ndarray]:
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

    def setup(*a: object, **k: object) -> tuple:  # type: ignore[type-arg]
        out = original_setup(*a, **k)  # type: ignore[arg-type]
        starts.append(out[3].copy())
        return out

    engine._Loop.controls, engine._setup = controls, setup  # type: ignore[method-assign, assignment]
    try:
        # one group (nthread=1), so the wrapped callback sees the whole batch in order
        simulate_batch(p, HoldArms(p), 6.7, [np.random.default_rng(i) for i in range(batch)], horizon, nthread=1)
    finally:
        engine._Loop.controls, engine._setup = original_controls, original_setup  # type: ignore[method-assign]
    per_tick = np.stack(captured, axis=1)  # (B, ticks, nu)
    return starts[0], np.repeat(per_tick, p.control_substeps, axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--horizon", type=float, default=2.0, help="simulated seconds per episode")
    ap.add_argument("--reference-episodes", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    p = UbotParams()
    m = build_model(p)
    nthread = os.cpu_count() or 1
    n_steps = round(args.horizon / p.timestep)
    s0 = initial_state(m, p, release_angle(p, 6.7))
    print(json.dumps({"mujoco": mujoco.__version__, "cpus": nthread, "batch": args.batch,
                      "horizon_s": args.horizon, "timestep": p.timestep, "control_substeps": p.control_substeps}))

    d = mujoco.MjData(m)

    def plain() -> None:
        mujoco.mj_setState(m, d, s0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_step(m, d, nstep=n_steps)

    emit("i_mj_step_no_control", n_steps, best_time(plain, args.repeats), threads=1)

    states = np.tile(s0, (args.batch, 1))
    ctrl = np.zeros((args.batch, n_steps, m.nu))
    datas = [mujoco.MjData(m) for _ in range(nthread)]

    def closed_loop() -> None:
        simulate_batch(p, HoldArms(p), 6.7, [np.random.default_rng(i) for i in range(args.batch)], args.horizon)

    replay_states, replay_ctrl = record_closed_loop(p, args.batch, args.horizon)

    # (ii) and (iii) alternate, so a busy machine slows both alike; the best of each is reported
    runs_open: list[float] = []
    runs_closed: list[float] = []
    runs_replay: list[float] = []
    m_replay = build_model(p, "pd")
    datas_replay = [mujoco.MjData(m_replay) for _ in range(nthread)]
    with mujoco.rollout.Rollout(nthread=nthread) as pool:
        for _ in range(args.repeats):
            runs_open.append(best_time(lambda: pool.rollout(m, datas, states, ctrl), 1))
            runs_closed.append(best_time(closed_loop, 1))
            runs_replay.append(best_time(lambda: pool.rollout(m_replay, datas_replay, replay_states, replay_ctrl), 1))
    # per-round ratios: each round's three runs are seconds apart, so a shared machine's slow
    # phases affect them alike; their median is steadier than the ratio of the best times
    pair_open = float(np.median(np.array(runs_open) / np.array(runs_closed)))
    pair_replay = float(np.median(np.array(runs_replay) / np.array(runs_closed)))
    t_open, t_closed, t_replay = min(runs_open), min(runs_closed), min(runs_replay)
    open_loop = emit("ii_rollout_open_loop", args.batch * n_steps, t_open, threads=nthread)
    replay = emit("ii_prime_rollout_replay_of_closed_loop", args.batch * n_steps, t_replay, threads=nthread)
    closed = emit("iii_varisk_closed_loop", args.batch * n_steps, t_closed, threads=nthread,
                  control_hz=round(1.0 / p.control_dt), includes="episode setup and LQR")

    k = args.reference_episodes

    def reference() -> None:
        simulate_reference(p, HoldArms(p), 6.7, [np.random.default_rng(i) for i in range(k)], args.horizon)

    emit("iv_python_per_step_loop", k * n_steps, best_time(reference, 1), threads=1)

    print(json.dumps({"closed_over_open_loop": round(closed / open_loop, 3),
                      "closed_over_replay": round(closed / replay, 3),
                      "median_round_closed_over_open_loop": round(pair_open, 3),
                      "median_round_closed_over_replay": round(pair_replay, 3), "target": 0.8}))


if __name__ == "__main__":
    main()
