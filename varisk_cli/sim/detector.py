"""Impact-magnitude sensing and the brace-or-recover switch of the uBot-5 (thesis 6.4, eq. 6.2).

The robot senses the impact with a low-pass filter on the gyro's pitch rate,

    α̇_filt,k = (1 − β)·α̇_filt,k−1 + β·α̇_k,   β = 0.3,   α̇_filt,−1 = 0,

and infers an impact of magnitude I = |α̇_filt,k−1| at the first step k where the filtered rate's
magnitude decreases, |α̇_filt,k−1| > |α̇_filt,k|, having exceeded 1.0 rad/s (|α̇_filt,k−1| > 1.0).
It then braces with probability (eq. 6.2)

    p(brace | I, θ) = 1 / (1 + e^{−50 (I − θ)}),

θ being the switching threshold. Pure numpy and scipy; `ImpactDetector` is the online form, one
update per control tick for a batch, `filter_rates` and `detect` the offline one (tested against a
hand-computed sequence in tests/sim/test_detector.py).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import expit

Array = np.ndarray

BETA = 0.3
"""Filter coefficient β (6.4)."""
THRESHOLD = 1.0
"""Magnitude the filtered rate must exceed before a decrease counts as an impact (rad/s; 6.4)."""
GAIN = 50.0
"""Slope of the switch's sigmoid (1/(rad/s); eq. 6.2)."""


def filter_rates(rates: ArrayLike, beta: float = BETA) -> Array:
    """The filtered rates α̇_filt,k of a sequence of gyro rates (…, K), along the last axis."""
    rates = np.asarray(rates, dtype=float)
    out = np.empty_like(rates)
    f = np.zeros(rates.shape[:-1])
    for k in range(rates.shape[-1]):
        f = (1.0 - beta) * f + beta * rates[..., k]
        out[..., k] = f
    return out


def detect(rates: ArrayLike, beta: float = BETA, threshold: float = THRESHOLD) -> tuple[int, float]:
    """(k, I) for a 1-D sequence of gyro rates: the first step k at which the filtered magnitude
    decreased from above ``threshold``, and I = |α̇_filt,k−1|; (-1, nan) if none."""
    mag = np.abs(filter_rates(np.asarray(rates, dtype=float), beta))
    for k in range(1, mag.size):
        if mag[k - 1] > mag[k] and mag[k - 1] > threshold:
            return k, float(mag[k - 1])
    return -1, float("nan")


def brace_probability(magnitude: Array | float, theta: Array | float, gain: float = GAIN) -> Array:
    """p(brace | I, θ) = 1 / (1 + e^{−gain (I − θ)}) (eq. 6.2), elementwise."""
    return np.asarray(expit(gain * (np.asarray(magnitude, dtype=float) - np.asarray(theta, dtype=float))))


class ImpactDetector:
    """The filter and detector for B episodes, updated once per control tick.

    Attributes:
        filtered: (B,) α̇_filt. detected: (B,) an impact was inferred. magnitude: (B,) I (NaN before).
        tick: (B,) the update index k at which it was inferred (-1 before).
    """

    def __init__(self, b: int, beta: float = BETA, threshold: float = THRESHOLD) -> None:
        self.beta, self.threshold = beta, threshold
        self.filtered = np.zeros(b)
        self.detected = np.zeros(b, dtype=bool)
        self.magnitude = np.full(b, np.nan)
        self.tick = np.full(b, -1)
        self._k = 0

    def update(self, rate: Array) -> Array:
        """Filter the new rates (B,); returns the (B,) mask of impacts inferred at this update."""
        prev = np.abs(self.filtered)
        self.filtered = (1.0 - self.beta) * self.filtered + self.beta * np.asarray(rate, dtype=float)
        new = ~self.detected & (prev > np.abs(self.filtered)) & (prev > self.threshold) & (self._k > 0)
        self.detected |= new
        self.magnitude[new] = prev[new]
        self.tick[new] = self._k
        self._k += 1
        return new
