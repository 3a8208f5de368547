"""A discrete PI controller with output limits and conditional-integration anti-windup."""

from __future__ import annotations

import math


class PiController:
    """u = kp·e + ki·∫e dt, clamped to [-limit, +limit].

    Anti-windup: the integrator only accumulates when that does not drive an already saturated
    output further into saturation, and it is itself clamped so that ki·∫e stays within the
    limit. Gains may be changed between updates (gain scheduling); the integral state is kept
    as ∫e dt, so a gain change scales the integral contribution, as in the paper's Kp/Ki
    adaptation. Units follow the caller (e.g. e in mm, u in m/s).
    """

    __slots__ = ("integral", "ki", "kp", "limit")

    def __init__(self, kp: float, ki: float, limit: float) -> None:
        self.kp = kp
        self.ki = ki
        self.limit = limit
        self.integral = 0.0

    def reset(self, integral: float = 0.0) -> None:
        """Clear the integrator (or seed it, for bumpless transfer)."""
        self.integral = integral if math.isfinite(integral) else 0.0

    def update(self, error: float, dt_s: float, integrate: bool = True) -> float:
        """One step; returns the clamped output. Non-finite errors give 0 and leave the state.
        With ``integrate`` False the integral is held (the caller knows the actuator cannot
        deliver what is asked)."""
        if not math.isfinite(error):
            return 0.0
        kp, ki, limit = self.kp, self.ki, self.limit
        proportional = kp * error
        candidate = self.integral + error * dt_s if integrate else self.integral
        unclamped = proportional + ki * candidate
        # integrate only if not pushing further into saturation
        if (unclamped > limit and error > 0.0) or (unclamped < -limit and error < 0.0):
            candidate = self.integral
        if ki > 0.0:
            bound = limit / ki
            if candidate > bound:
                candidate = bound
            elif candidate < -bound:
                candidate = -bound
        self.integral = candidate
        output = proportional + ki * candidate
        if output > limit:
            return limit
        if output < -limit:
            return -limit
        return output
