"""A simulator in another process, for the `command` task: varisk's noisy pendulum (thesis 4.4.2).

Reads one JSON line ``{"trial", "theta": {"t1", "t2"}, "seed", "horizon"}`` on stdin, rolls the
pendulum out once with the noise drawn from ``numpy.random.default_rng(seed)`` — the generator
varisk's in-process task gets for that seed — and prints ``{"angle", "effort", "info"}`` as the
last line of stdout. So `configs/pendulum_command.yaml` gives the trials table of
`configs/pendulum_vbo.yaml`, and ``echo '{"theta": {"t1": 0.5, "t2": 1.0}, "seed": 7}' |
python examples/pendulum_sim.py`` replays one episode by hand.

A real simulator keeps the same three steps: read the line, simulate with the seed, print the terms.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from varisk_cli.policies.bang_bang import BangBang
from varisk_cli.tasks.noisy_pendulum import NoisyPendulum, PendulumParams


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tau-mean", type=float, default=PendulumParams.tau_mean, help="mean of τ_max (Nm)")
    ap.add_argument("--tau-sd", type=float, default=PendulumParams.tau_sd, help="sd of τ_max (Nm)")
    args = ap.parse_args()
    request = json.loads(sys.stdin.readline())
    horizon = request.get("horizon")
    params = PendulumParams(tau_mean=args.tau_mean, tau_sd=args.tau_sd,
                            horizon=PendulumParams.horizon if horizon is None else float(horizon))
    task = NoisyPendulum(params, BangBang(dict(BangBang.default_bounds)))
    theta = np.array([request["theta"]["t1"], request["theta"]["t2"]], dtype=float)
    r = task.rollout(theta, np.random.default_rng(request["seed"]))
    if r.diverged:
        print(f"pendulum diverged: {r.error}", file=sys.stderr)
        return 1  # an error row: no cost
    print(json.dumps({**r.terms, "failed": r.failed, "info": r.info}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
