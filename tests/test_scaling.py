"""UnitBox and Standardizer."""

import numpy as np
import pytest

from varisk_cli.scaling import Standardizer, UnitBox


def test_unit_box_round_trip_any_leading_shape():
    box = UnitBox([1.0, -2.0], [15.0, 2.0])
    theta = np.random.default_rng(0).uniform([1, -2], [15, 2], size=(3, 5, 2))
    u = box.to_unit(theta)
    assert u.shape == theta.shape
    assert np.all((u >= 0) & (u <= 1))
    assert np.allclose(box.from_unit(u), theta)
    assert np.allclose(box.scale, [14.0, 4.0])
    assert np.allclose(box.to_unit(np.array([1.0, 2.0])), [0.0, 1.0])


def test_unit_box_rejects_bad_bounds():
    with pytest.raises(ValueError, match="upper must exceed lower"):
        UnitBox([0.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="finite"):
        UnitBox([0.0], [np.inf])


def test_constraints_in_unit_chain_rule():
    box = UnitBox([1.0, 0.0], [3.0, 10.0])

    def c(theta):
        return np.array([theta[0] ** 2 + theta[1] - 5.0]), np.array([[2 * theta[0], 1.0]])

    cu = box.constraints_in_unit(c)
    u = np.array([0.3, 0.6])
    val, grad = cu(u)
    assert np.allclose(val, c(box.from_unit(u))[0])
    h = 1e-6
    for d in range(2):
        e = np.zeros(2)
        e[d] = h
        fd = (cu(u + e)[0] - cu(u - e)[0]) / (2 * h)
        assert np.allclose(grad[:, d], fd, rtol=1e-7)


def test_standardizer():
    y = np.array([1.0, 2.0, 4.0])
    s = Standardizer().fit(y)
    z = s.transform(y)
    assert np.isclose(z.mean(), 0.0) and np.isclose(z.std(), 1.0)
    assert np.allclose(s.inverse(z), y)
    assert Standardizer().fit(np.array([3.0])).sd_ == 1.0
    c = Standardizer().fit(np.full(5, 7.0))
    assert c.sd_ == 1.0 and c.mean_ == 7.0
    tiny = Standardizer().fit(1e-6 * y)
    assert np.isclose(tiny.sd_, 1e-6 * np.std(y))
