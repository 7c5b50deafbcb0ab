"""Wheel motors of the kinematic plant: a first-order lag with an acceleration limit, integrated
exactly over a held command.

Each motor's speed ``m`` follows ``dm/dt = clip((u - m) / tau, -a, a)`` for the held command
``u`` (``tau = 0``: ``m`` ramps to ``u`` at the rate ``a``; ``a = None``: no limit, the lag alone,
or ``m = u`` at once when ``tau = 0`` too). Over ``h`` seconds the speed first ramps at ``a``
while ``|u - m| > a tau``, then decays exponentially; :meth:`Motors.advance` returns the mean
speed over the interval (what moves the base) in closed form and keeps the end speed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class Motors:
    """The speeds of ``n`` motors with lag ``tau`` [s] and acceleration limit ``accel``
    [rad/s^2] (``None``: unlimited)."""

    def __init__(self, n: int, tau: float = 0.0, accel: float | None = None) -> None:
        if tau < 0:
            raise ValueError(f"motor_tau must be >= 0 s, got {tau}")
        if accel is not None and accel <= 0:
            raise ValueError(f"max_wheel_accel must be > 0 rad/s^2 or None, got {accel}")
        self.tau = float(tau)
        self.accel = None if accel is None else float(accel)
        self.speed = np.zeros(n)

    def reset(self) -> None:
        self.speed[:] = 0.0

    def advance(self, u: FloatArray, h: float) -> FloatArray:
        """Hold the command ``u`` for ``h`` seconds; return the mean speeds over it."""
        m, tau, a = self.speed, self.tau, self.accel
        if a is None:
            if tau <= 0:
                self.speed = np.array(u, dtype=float)
                return u
            decay = np.exp(-h / tau)
            mean = u + (m - u) * (1 - decay) * tau / h
            self.speed = u + (m - u) * decay
            return mean
        e0 = u - m
        sign = np.sign(e0)
        band = a * tau  # below this gap the lag, not the limit, sets the rate
        t_ramp = np.clip((np.abs(e0) - band) / a, 0.0, h)
        m1 = m + sign * a * t_ramp
        area = m * t_ramp + 0.5 * sign * a * t_ramp**2
        rest = h - t_ramp
        if tau > 0:
            e1 = u - m1
            decay = np.exp(-rest / tau)
            area = area + u * rest - e1 * tau * (1 - decay)
            end = u - e1 * decay
        else:
            area = area + u * rest  # reached the command (or no time left: rest = 0)
            end = np.where(rest > 0, u, m1)
        self.speed = end
        return area / h
