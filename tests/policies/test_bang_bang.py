"""Bang-bang torque of thesis 4.4.2: switching values, batching, exact impulse."""

import numpy as np
import pytest

from varisk_cli.errors import UserError
from varisk_cli.policies.bang_bang import BangBang, impulse, torque
from varisk_cli.policies.registry import get_policy_class


def test_switching_values_at_the_boundaries() -> None:
    theta = np.array([0.5, 0.7])
    t = np.array([0.0, 0.5, 0.5 + 1e-12, 1.2, 1.2 + 1e-12, 3.5])
    np.testing.assert_array_equal(torque(theta, t, 4.0), [4.0, 4.0, -4.0, -4.0, 4.0, 4.0])


def test_zero_t1_starts_negative_and_zero_t2_never_is() -> None:
    assert torque(np.array([0.0, 1.0]), 1e-9, 2.0) == -2.0
    np.testing.assert_array_equal(torque(np.array([0.4, 0.0]), np.linspace(0, 2, 41), 2.0), 2.0)


def test_batched_form_matches_one_by_one() -> None:
    rng = np.random.default_rng(0)
    thetas = rng.uniform(0, 1.5, (5, 2))
    taus = rng.normal(4, 0.3, 5)
    t = np.linspace(0, 3.5, 36)
    batched = torque(thetas, t, taus)
    assert batched.shape == (5, 36)
    for b in range(5):
        np.testing.assert_array_equal(batched[b], torque(thetas[b], t, taus[b]))
    assert torque(thetas, 1.0, taus).shape == (5,)


def test_impulse_is_the_integral_of_the_torque() -> None:
    theta = np.array([[0.3, 0.9], [1.5, 1.5]])
    t = np.linspace(0, 3.5, 70001)
    u = torque(theta, t, np.array([4.0, 3.0]))
    numeric = np.concatenate([np.zeros((2, 1)), np.cumsum(0.5 * (u[:, 1:] + u[:, :-1]) * np.diff(t), axis=1)], axis=1)
    np.testing.assert_allclose(impulse(theta, t, np.array([4.0, 3.0])), numeric, atol=1e-3)
    # closed form: +τ(t1) − τ(t2) + τ(t − t1 − t2)
    assert impulse(theta[0], 3.5, 4.0) == pytest.approx(4.0 * (0.3 - 0.9 + 2.3))


def test_registered_with_thesis_bounds_and_feasible_samples() -> None:
    cls = get_policy_class("bang_bang")
    assert cls is BangBang
    policy = BangBang(BangBang.default_bounds)
    samples = policy.sample(np.random.default_rng(1), 50)
    assert samples.shape == (50, 2)
    assert all(policy.violation(s) == "" for s in samples)


def test_wrong_names_are_a_user_error() -> None:
    with pytest.raises(UserError, match="t1"):
        BangBang({"a": (0, 1), "b": (0, 1)})
