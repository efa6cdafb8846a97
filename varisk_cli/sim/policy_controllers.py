"""Arm controllers that execute the learned policies of the uBot-5 experiments (`ArmController`s).

`SplineArms` (sec. 3.3.3): both arms follow the symmetric cubic-spline shoulder/elbow-pitch
reference of `varisk_cli.policies.spline` (eqs. 3.1-3.5), its angles offsets from the arm pose, tracked by the fixed joint PD controllers
of the motor drivers ("pd" mode); roll and yaw hold their initial angles.

`ExponentialArms` (sec. 4.4.3): each joint group gets the commanded motor power τ_i(t) = e^{−λ_i t}
of `varisk_cli.policies.exponential` as a signed terminal-voltage fraction ("power" mode), in the
direction `direction` says for that joint; once every τ_i(t) < r the arms are retracted to the
nominal pose by the low-gain controller `varisk_cli.sim.arms.retraction_power`; before the response
starts the drivers hold the rest pose with their usual PD gains (`varisk_cli.sim.arms.hold_power`).

Both are evaluated once per control tick for a batch of B episodes whose responses start at
different times. Episodes are grouped by their response time and each group is evaluated with one
call of the policy's function at that scalar time, so an episode's command is bit-identical
whatever other episodes share its batch (the task's ``rollout_batch == rollout`` contract).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence

import numpy as np

from varisk_cli.policies import exponential, spline
from varisk_cli.sim.arms import ArmObs, hold_power, retraction_power
from varisk_cli.sim.model import ArmMode
from varisk_cli.sim.params import UbotParams

Array = np.ndarray

#: Columns (in `ARM_JOINTS` order) of the shoulder pitch and elbow of the left and right arm.
SHOULDER_PITCH = [0, 4]
ELBOW = [3, 7]
#: Joint group of every arm joint for the exponential policy: 0 left pitch (shoulder pitch, elbow),
#: 1 right pitch, 2 lateral (shoulder roll and yaw of both arms, mirrored by the joint axes).
POWER_GROUP = [0, 2, 2, 0, 1, 2, 2, 1]
_POWER_GROUP = np.array(POWER_GROUP)  # as an index array, converted once
_ZERO = np.zeros(2)


def by_response_time(t_response: Array, fn: Callable[[Array, float], Array], out: Array) -> Array:
    """Fill ``out[i]`` with ``fn(idx, t)`` for the episodes ``idx`` whose response time is t >= 0.

    Args:
        t_response: (B,) time since the response began (s); negative or -inf before it.
        fn: ``(indices (n,), t) -> (n, ...)`` evaluated once per distinct response time.
        out: (B, ...) array to fill in place (rows of episodes not yet responding are left as they are).

    Returns:
        ``out``.
    """
    started = t_response >= 0.0
    n = np.count_nonzero(started)
    if not n:
        return out
    times = t_response[started]
    if n == 1 or not np.count_nonzero(times != times[0]):  # one response time (always so at B = 1)
        idx = started.nonzero()[0]  # np.flatnonzero(started), without its wrappers
        out[idx] = fn(idx, float(times[0]))
        return out
    for t in np.unique(times):
        idx = np.flatnonzero(t_response == t)
        out[idx] = fn(idx, float(t))
    return out


class SplineArms:
    """PD references (B, 2, 8) from the cubic-spline policy θ (B, 4) (sec. 3.3.3).

    The waypoint angles are offsets from the nominal pose, as in the thesis: its θ_low and θ_high
    lie on the joint-speed boundary of eqs. 3.8-3.9 with Δα = α (`varisk_cli.policies.spline`).

    Args:
        thetas: (B, 4) [alpha_shoulder, alpha_elbow, t_wp, t_f] per episode.
        params: the simulation parameters (the non-pitch joints hold `UbotParams.arm_initial`).
        nominal: (2,) nominal [shoulder, elbow] pitch of both arms (rad): the spline's start and end,
            the zero of its waypoint angles.
    """

    mode: ArmMode = "pd"

    def __init__(self, thetas: Array, params: UbotParams, nominal: Array | Sequence[float]) -> None:
        self.thetas = np.asarray(thetas, dtype=float)
        self.nominal = np.asarray(nominal, dtype=float)
        self.hold = np.asarray(params.arm_initial, dtype=float)

    def take(self, idx: Array) -> SplineArms:
        out = copy.copy(self)
        out.thetas = self.thetas[np.asarray(idx, dtype=int)]
        return out

    def _pitch(self, idx: Array, t: float) -> Array:
        pos, vel = spline.reference(self.thetas[idx], t, _ZERO)  # (n, 2) each, offsets from the pose
        pos = pos + self.nominal
        return np.stack([pos, vel], axis=1)  # (n, 2 [pos, vel], 2 [shoulder, elbow])

    def __call__(self, obs: ArmObs) -> Array:
        b = obs.q.shape[0]
        pitch = np.empty((b, 2, 2))
        pitch[:, 0] = self.nominal
        pitch[:, 1] = 0.0
        by_response_time(obs.t_response, self._pitch, pitch)
        ref = np.zeros((b, 2, 8))
        ref[:, 0] = self.hold
        for cols, j in ((SHOULDER_PITCH, 0), (ELBOW, 1)):
            ref[:, :, cols] = pitch[:, :, j, None]
        return ref


class ExponentialArms:
    """Power commands (B, 8) from the exponential policy θ (B, 3) (sec. 4.4.3).

    Args:
        thetas: (B, 3) [lam_left, lam_right, lam_lateral] per episode (1/s).
        params: the simulation parameters (retraction gains, `UbotParams.arm_initial` = nominal pose).
        direction: (8,) sign (or scale, in [-1, 1]) of the voltage applied to each arm joint while
            its group is powered: the joint's command is direction_j · τ_{group(j)}(t).
        retract_below: r: retract once every τ_i(t) < r (thesis: 0.25).
    """

    mode: ArmMode = "power"

    def __init__(self, thetas: Array, params: UbotParams, direction: Array | Sequence[float],
                 retract_below: float) -> None:
        self.thetas = np.asarray(thetas, dtype=float)
        self.params = params
        self.direction = np.asarray(direction, dtype=float)
        self.retract_below = float(retract_below)
        self.nominal = np.asarray(params.arm_initial, dtype=float)
        self._retract_for: Array | None = None  # the thetas `_retracted_after` was computed for
        self._retract_at = np.zeros(0)

    def take(self, idx: Array) -> ExponentialArms:
        out = copy.copy(self)
        out.thetas = self.thetas[np.asarray(idx, dtype=int)]
        return out

    def _power(self, idx: Array, t: float) -> Array:
        return exponential.power(self.thetas[idx], t)  # (n, 3)

    def _retracted_after(self) -> Array:
        """(B,) response times after which episode i is surely retracted: every τ_j(t) < r.

        t_r = ln(1/r)/min_j λ_j (`exponential.retract_time`) plus a relative margin of 1e-6: there
        τ_j ≤ r^(1+1e-6) < r by far more than the rounding of exp, so computing τ would give
        "retracted" too (the shortcut changes no bit). inf where that is not sure (λ ≤ 0 or not finite,
        r outside (0, 1 − 1e-6]).
        Cached for the current ``thetas`` object (`take` and reassignments get their own)."""
        if self._retract_for is not self.thetas:
            lam = self.thetas.min(axis=1) if self.thetas.ndim == 2 and self.thetas.shape[1] else np.zeros(0)
            r = self.retract_below
            # ln(1/r) ≥ 1e-6: the relative margin 1e-6·ln(1/r) on τ stays far above rounding
            valid = 0.0 < r < 1.0 and math.log(1.0 / r) >= 1e-6
            ok = np.isfinite(lam) & (lam > 0.0) if valid else np.zeros(lam.shape, dtype=bool)
            with np.errstate(divide="ignore", over="ignore"):
                t_r = math.log(1.0 / r) / np.where(ok, lam, 1.0) if valid else np.ones(lam.shape)
            self._retract_at = np.where(ok, t_r * (1.0 + 1e-6) + 1e-9, np.inf)
            self._retract_for = self.thetas
        return self._retract_at

    def __call__(self, obs: ArmObs) -> Array:
        # The same commands as np.where(powered, drive, where(started, retract, hold)) for every tick,
        # without computing the branches no episode takes (before the impact: only the hold law;
        # after every episode's retraction: no drive)
        b = obs.q.shape[0]
        started = obs.t_response >= 0.0
        n_started = np.count_nonzero(started)
        if not n_started:
            return hold_power(obs.q, obs.qd, self.nominal, self.params)
        if np.count_nonzero(obs.t_response >= self._retracted_after()) == b:  # all retracted: no τ needed
            return retraction_power(obs.q, obs.qd, self.nominal, self.params)
        tau = by_response_time(obs.t_response, self._power, np.zeros((b, 3)))
        powered = started & np.logical_or.reduce(tau >= self.retract_below, axis=1)  # np.any(·, axis=1)
        if n_started == b:
            hold = retraction_power(obs.q, obs.qd, self.nominal, self.params)
        else:  # before its response an episode's drivers hold the rest pose; after it they retract
            hold = np.where(started[:, None], retraction_power(obs.q, obs.qd, self.nominal, self.params),
                            hold_power(obs.q, obs.qd, self.nominal, self.params))
        if not np.count_nonzero(powered):
            return hold
        drive = self.direction * tau[:, _POWER_GROUP]
        return np.where(powered[:, None], drive, hold)
