"""Wheel-rate limits: ``|u_k - u_{k-1}| <= du_max`` per wheel and stage.

``u_{-1}`` is the command applied last and ``du_max = max_wheel_accel * dt`` [rad/s per
step]. The NMPC's problem holds the limit as hard constraints (both back-ends); these
functions are what the controller and the back-ends do with plans outside the problem: clip
an initial guess or a solver's rounding into the limit, brake at the limit, and measure a
plan's largest change. The compiled solver clips its initial guesses the same way
(``clip_rates`` in ``csrc/omf_sqp.c``).

>>> clip_rates(np.array([[4.0], [4.0], [-4.0]]), np.array([0.0]), 2.5).ravel().tolist()
[2.5, 4.0, 1.5]
>>> braking_plan(np.array([6.0, -1.0]), 2.5, 4).tolist()
[[3.5, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0]]
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from omnifault.model import RobotParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: a plan whose changes exceed ``du_max`` by at most this is left as it is [rad/s]
#: (rounding of ``u_{k-1} + du_max``); anything more is clipped
RATE_SLACK = 1e-12


def rate_limit(params: RobotParams, dt: float) -> float | None:
    """Largest change of a wheel command per step, ``max_wheel_accel * dt`` [rad/s]
    (``None``: no limit)."""
    a = params.max_wheel_accel
    return None if a is None else float(a) * float(dt)


def max_rate(U: FloatArray, u_prev: FloatArray, free: BoolArray | None = None) -> float:
    """Largest ``|u_k - u_{k-1}|`` of the plan ``U`` (N, n) [rad/s per step], from
    ``u_{-1} = u_prev``, over the wheels where ``free`` holds (default: all)."""
    if U.shape[0] == 0:
        return 0.0
    d = np.abs(np.diff(U, axis=0, prepend=u_prev[None, :]))
    if free is not None:
        d = d[:, free]
    return float(d.max(initial=0.0))


def clip_rates(
    U: FloatArray, u_prev: FloatArray, du_max: float, free: BoolArray | None = None
) -> FloatArray:
    """``U`` (N, n) with each command clipped into ``[u_{k-1} - du_max, u_{k-1} + du_max]``,
    stage after stage from ``u_{-1} = u_prev`` (in place; wheels where ``free`` is False are
    left alone). A plan within ``[-umax, umax]`` stays within it if ``|u_prev| <= umax``:
    each clipped command lies between its own value and the previous command.
    """
    prev = np.array(u_prev, dtype=float)
    cols = slice(None) if free is None else free
    for k in range(U.shape[0]):
        row = U[k]
        row[cols] = np.clip(row[cols], prev[cols] - du_max, prev[cols] + du_max)
        prev = row.copy()
    return U


def within_rates(
    U: FloatArray, u_prev: FloatArray, du_max: float, free: BoolArray | None = None
) -> bool:
    """Whether every change of ``U`` is within ``du_max`` (plus :data:`RATE_SLACK`)."""
    return max_rate(U, u_prev, free) <= du_max + RATE_SLACK


def braking_plan(u_prev: FloatArray, du_max: float, N: int) -> FloatArray:
    """Commands (N, n) that bring ``u_prev`` to zero at the rate limit (then stay at zero)."""
    steps = np.arange(1, N + 1, dtype=float)[:, None] * du_max
    mag = np.maximum(np.abs(u_prev)[None, :] - steps, 0.0)
    return np.asarray(np.sign(u_prev)[None, :] * mag + 0.0, dtype=float)  # no -0.0
