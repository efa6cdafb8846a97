"""`ExponentialArms`' shortcuts (hold only before a response, retraction only once τ < r surely)
give the commands of the full formula bit for bit."""

from __future__ import annotations

import numpy as np

from varisk_cli.policies import exponential
from varisk_cli.sim import UbotParams
from varisk_cli.sim.arms import ArmObs, hold_power, retraction_power
from varisk_cli.sim.policy_controllers import POWER_GROUP, ExponentialArms

P = UbotParams()
DIRECTION = [-1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0]


def full_formula(ctl: ExponentialArms, obs: ArmObs) -> np.ndarray:
    """The commands with every branch computed, one response time per episode."""
    started = obs.t_response >= 0.0
    tau = np.zeros((len(started), 3))
    for i in np.flatnonzero(started):
        tau[i] = exponential.power(ctl.thetas[i:i + 1], float(obs.t_response[i]))[0]
    powered = started & np.any(tau >= ctl.retract_below, axis=1)
    hold = np.where(started[:, None], retraction_power(obs.q, obs.qd, ctl.nominal, P),
                    hold_power(obs.q, obs.qd, ctl.nominal, P))
    return np.where(powered[:, None], ctl.direction * tau[:, POWER_GROUP], hold)


def test_exponential_arms_equal_the_full_formula_around_the_retraction() -> None:
    rng = np.random.default_rng(5)
    thetas = np.vstack([rng.uniform(1.0, 15.0, (6, 3)), [[0.0, 2.0, 3.0], [np.nan, 1.0, 1.0], [1e-12, 5.0, 5.0]]])
    b = len(thetas)
    q, qd = rng.normal(0.0, 0.3, (b, 8)), rng.normal(0.0, 1.0, (b, 8))
    for r in (0.25, 0.9, 1.0 - 1e-9):
        ctl = ExponentialArms(thetas, P, DIRECTION, r)
        t_r = np.log(1.0 / r) / np.nanmin(np.where(thetas > 0, thetas, np.nan), axis=1)
        offsets = [-1e-3, -1e-9, 0.0, 1e-12, 1e-9, 1e-6, 1e-3, 0.5]
        for frac in offsets:
            for t_resp in (t_r + frac, np.full(b, -np.inf), np.where(np.arange(b) % 2 == 0, t_r + frac, -np.inf)):
                obs = ArmObs(t=np.zeros(b), t_response=t_resp, q=q, qd=qd)
                np.testing.assert_array_equal(ctl(obs), full_formula(ctl, obs))
                for i in range(b):  # one episode alone (the q = 1 path), through take()
                    one = ctl.take(np.array([i]))
                    obs1 = ArmObs(t=np.zeros(1), t_response=t_resp[i:i + 1], q=q[i:i + 1], qd=qd[i:i + 1])
                    np.testing.assert_array_equal(one(obs1), full_formula(one, obs1))
