"""Exponential power policies of thesis 4.4.3: τ_i(t) = e^{−λ_i t}, ordering constraint, retraction."""

import numpy as np
import pytest

from varisk_cli.errors import UserError
from varisk_cli.policies.exponential import ExponentialPower, power, retract_time
from varisk_cli.policies.registry import get_policy_class


def policy() -> ExponentialPower:
    return ExponentialPower(ExponentialPower.default_bounds)


def test_power_values_and_shapes() -> None:
    theta = np.array([[2.0, 1.0, 5.0], [15.0, 15.0, 1.0]])
    assert power(theta, 0.0).shape == (2, 3)
    np.testing.assert_array_equal(power(theta, 0.0), 1.0)
    np.testing.assert_allclose(power(theta, 0.5), np.exp(-0.5 * theta))
    t = np.linspace(0, 1, 11)
    series = power(theta, t)
    assert series.shape == (2, 11, 3)
    np.testing.assert_allclose(series[1, :, 2], np.exp(-t))
    assert power(theta[0], t).shape == (11, 3)


def test_retraction_starts_when_every_fraction_is_below_the_threshold() -> None:
    theta = np.array([[4.0, 2.0, 8.0], [10.0, 3.0, 12.0]])
    t_r = retract_time(theta, 0.25)
    np.testing.assert_allclose(t_r, np.log(4.0) / np.array([2.0, 3.0]))
    for b in range(2):
        assert np.all(power(theta[b], t_r[b] + 1e-9) < 0.25)
        assert np.any(power(theta[b], t_r[b] - 1e-9) >= 0.25)
    assert policy().retract_time(theta[0]) == pytest.approx(np.log(4.0) / 2.0)


def test_ordering_constraint_and_jacobian() -> None:
    p = policy()
    theta = np.array([3.0, 7.0, 2.0])
    c, dc = p.constraints(theta)
    assert c.shape == (1,) and dc.shape == (1, 3)
    assert c[0] == pytest.approx(4.0)
    assert "lam_left" in p.violation(theta)
    assert p.violation(np.array([7.0, 3.0, 2.0])) == ""
    eps = 1e-6
    fd = np.array([(p.constraints(theta + eps * e)[0] - p.constraints(theta - eps * e)[0]) / (2 * eps)
                   for e in np.eye(3)]).T
    np.testing.assert_allclose(dc, fd, atol=1e-8)


def test_samples_are_feasible() -> None:
    p = get_policy_class("exponential")(ExponentialPower.default_bounds)
    samples = p.sample(np.random.default_rng(0), 100)
    assert np.all(samples[:, 0] >= samples[:, 1])
    assert np.all((samples >= 1.0) & (samples <= 15.0))


def test_bad_threshold_is_a_user_error() -> None:
    with pytest.raises(UserError, match="retract_below"):
        ExponentialPower(ExponentialPower.default_bounds, retract_below=1.5)
