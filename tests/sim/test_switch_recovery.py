"""The switch's recovery branch (sim/switch.py) is `ExponentialArms` exactly, and the arm energy
integrand of eqs. 6.1/6.3 (tasks/ubot_brace.arm_power) counts only power delivered to the motors."""

from __future__ import annotations

import numpy as np

from varisk_cli.sim import brace
from varisk_cli.sim.arms import ArmObs, hold_power, retraction_power
from varisk_cli.sim.damage import DamageParams
from varisk_cli.sim.params import UbotParams
from varisk_cli.sim.policy_controllers import ExponentialArms
from varisk_cli.sim.switch import RECOVER, UNDECIDED, SwitchArms
from varisk_cli.tasks.ubot_variable_risk import DORSAL_LATERAL

P = UbotParams()
LAM = np.array([3.0, 2.0, 8.0])


def _switch(b: int) -> SwitchArms:
    return SwitchArms(np.full((b, 1), 1.5), np.full(b, 0.99), P, brace.BraceParams(), DamageParams(), LAM, 0.5,
                      np.asarray(DORSAL_LATERAL), 0.25, 0.3, 1.0, 50.0)


def test_recovery_branch_is_the_exponential_policy_with_its_pd_hold() -> None:
    """Undecided, waiting and recovering episodes get `ExponentialArms`' voltages, response time at
    the branch's start: the drivers' PD hold (`hold_power`) before it, never the low-gain retraction."""
    rng = np.random.default_rng(0)
    b = 4
    sw = _switch(b)
    sw.branch[:] = [UNDECIDED, RECOVER, RECOVER, RECOVER]
    sw.t_start[:] = [np.inf, 0.9, 0.5, -0.6]  # episode 1 waits for its response; 2 is powered; 3 retracts
    q, qd = 0.2 * rng.standard_normal((b, 8)), rng.standard_normal((b, 8))
    t = np.full(b, 0.6)
    ref = sw(ArmObs(t=t, t_response=t - 0.4, q=q, qd=qd))
    expect = ExponentialArms(np.tile(LAM, (b, 1)), P, DORSAL_LATERAL, 0.25)(
        ArmObs(t=t, t_response=np.array([-np.inf, -0.3, 0.1, 1.2]), q=q, qd=qd))
    np.testing.assert_allclose(ref, brace.voltage_reference(expect, P), rtol=1e-12, atol=1e-12)
    nominal = np.asarray(P.arm_initial)
    hold = hold_power(q, qd, nominal, P)
    np.testing.assert_allclose(ref[:2], brace.voltage_reference(hold, P)[:2], rtol=1e-12, atol=1e-12)
    assert not np.allclose(hold[:2], retraction_power(q, qd, nominal, P)[:2])  # the two holds differ here
    np.testing.assert_allclose(ref[3], brace.voltage_reference(retraction_power(q, qd, nominal, P), P)[3], rtol=1e-12, atol=1e-12)
    assert np.all(sw.variant == 0)  # the voltage model: nothing braces


def test_arm_power_counts_delivered_power_only() -> None:
    from types import SimpleNamespace

    from varisk_cli.tasks.ubot_brace import arm_power

    i = np.zeros((1, 2, 11))
    v = np.zeros((1, 2, 11))
    i[0, 0, 3:5], v[0, 0, 3:5] = [2.0, -1.5], [6.0, -4.0]  # two motors driven: 12 + 6 W
    i[0, 1, 3:5], v[0, 1, 3:5] = [2.0, -1.5], [-3.0, 5.0]  # both back-driven (generating): 0 W
    i[0, :, :3], v[0, :, :3] = 5.0, 13.0  # wheels and trunk are not arm motors
    got = arm_power(SimpleNamespace(current=i, voltage=v))  # type: ignore[arg-type]
    np.testing.assert_allclose(got, [[18.0, 0.0]])
