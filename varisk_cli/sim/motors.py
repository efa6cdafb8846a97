"""Motor current, terminal voltage and electrical energy from MuJoCo ``dcmotor`` outputs.

MuJoCo's quasi-static DC motor (``dcmotor`` without inductance): the motor-side torque is
τ_m = K·i (the actuator force, clamped by the driver's current limit) and the terminal voltage is
v = i·R + K·ω_m, with ω_m = G·q̇ the motor speed (the actuator velocity). So the current of every
motor is an output, i = τ_m / K, and the energy drawn from the supply is the thesis' ∫ I(t)·V dt with
I the total absolute current and V = 13.1 V (eq. 3.10). Eq. 4.43 uses each motor's own terminal
voltage V(t): its integrand is the terminal power Σ_motors |v|·|i| (`terminal_power`).
"""

from __future__ import annotations

import numpy as np

Array = np.ndarray


def motor_current(actuator_force: Array, motorconst: Array) -> Array:
    """Current i = τ_m / K (A), shape of ``actuator_force`` (…, n_motors); ``motorconst`` (n_motors,)."""
    return actuator_force / motorconst


def terminal_voltage(current: Array, actuator_velocity: Array, motorconst: Array, resistance: Array) -> Array:
    """Terminal voltage v = i·R + K·ω_m (V), shape (…, n_motors)."""
    return current * resistance + motorconst * actuator_velocity


def ordered_sum(a: Array, axis: int) -> Array:
    """Sum along ``axis`` in index order: bit-identical whatever the other dimensions (numpy's
    vectorised reductions change their summation order with the array's shape)."""
    a = np.moveaxis(a, axis, 0)
    total = a[0].copy()
    for part in a[1:]:
        total += part
    return total


def supply_power(current: Array, supply_voltage: float) -> Array:
    """Power drawn from the supply, P = V · Σ_motors |i| (W), shape (…) from current (…, n_motors);
    the integrand of the energy term of eqs. 3.10 and 4.43."""
    return supply_voltage * ordered_sum(np.abs(current), axis=-1)


def terminal_power(current: Array, voltage: Array) -> Array:
    """Σ_motors |v|·|i| (W), shape (…) from current and terminal voltage (…, n_motors): the integrand
    I(t)·V(t) of eq. 4.43 with each motor's own voltage."""
    return ordered_sum(np.abs(voltage) * np.abs(current), axis=-1)
