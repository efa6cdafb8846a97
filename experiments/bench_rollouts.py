"""Throughput of the uBot-5 simulation, in physics steps per second (one JSON line per measurement).

(i)   ``mj_step`` on the uBot model, no control, one thread;
(ii)  open-loop ``mujoco.rollout`` of a batch, all cores, one call;
(iii) the varisk closed-loop engine (`simulate_batch`): a batch of impact episodes, the LQR, the
      detectors and the arm controller evaluated every control tick, all cores;
(iv)  the naive per-step Python loop (`simulate_reference`).
Target: (iii) ≥ 0.8 × (ii).

    python experiments/bench_rollouts.py --batch 64 --horizon 2.0
"""

from __future__ import annotations

import argparse
import json
import os
import time

import mujoco
import mujoco.rollout
import numpy as np

from varisk_cli.sim import HoldArms, UbotParams, simulate_batch, simulate_reference
from varisk_cli.sim.model import build_model, initial_state, release_angle


def emit(name: str, steps: int, seconds: float, **extra: object) -> float:
    rate = steps / seconds
    print(json.dumps({"bench": name, "steps": steps, "seconds": round(seconds, 4), "steps_per_s": round(rate),
                      **extra}), flush=True)
    return rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--horizon", type=float, default=2.0, help="simulated seconds per episode")
    ap.add_argument("--reference-episodes", type=int, default=2)
    args = ap.parse_args()
    p = UbotParams()
    m = build_model(p)
    nthread = os.cpu_count() or 1
    n_steps = round(args.horizon / p.timestep)
    s0 = initial_state(m, p, release_angle(p, 6.7))
    print(json.dumps({"mujoco": mujoco.__version__, "cpus": nthread, "batch": args.batch,
                      "horizon_s": args.horizon, "timestep": p.timestep, "control_substeps": p.control_substeps}))

    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, s0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n_steps)
    emit("i_mj_step_no_control", n_steps, time.perf_counter() - t0, threads=1)

    states = np.tile(s0, (args.batch, 1))
    ctrl = np.zeros((args.batch, n_steps, m.nu))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with mujoco.rollout.Rollout(nthread=nthread) as pool:
        t0 = time.perf_counter()
        pool.rollout(m, datas, states, ctrl)
        open_loop = emit("ii_rollout_open_loop", args.batch * n_steps, time.perf_counter() - t0, threads=nthread)

    rngs = [np.random.default_rng(i) for i in range(args.batch)]
    t0 = time.perf_counter()
    simulate_batch(p, HoldArms(p), 6.7, rngs, args.horizon)
    closed = emit("iii_varisk_closed_loop", args.batch * n_steps, time.perf_counter() - t0, threads=nthread,
                  control_hz=round(1.0 / p.control_dt))

    k = args.reference_episodes
    t0 = time.perf_counter()
    simulate_reference(p, HoldArms(p), 6.7, [np.random.default_rng(i) for i in range(k)], args.horizon)
    emit("iv_python_per_step_loop", k * n_steps, time.perf_counter() - t0, threads=1)

    print(json.dumps({"closed_over_open_loop": round(closed / open_loop, 3), "target": 0.8}))


if __name__ == "__main__":
    main()
