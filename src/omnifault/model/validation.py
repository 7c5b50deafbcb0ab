"""Argument checks shared by every layer: each names the argument, the value and what is allowed.

The controller, the estimators, the plants and the configuration all check their numeric
arguments with these functions, so the same mistake gets the same message everywhere.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Smallest pose standard deviation used in a measurement covariance [m, rad]: a noise-free
#: sensor is modelled as this.
MIN_POSE_STD = 1e-5

#: Gamma estimates may overshoot [0, 1] by this much through rounding; beyond it is an error.
GAMMA_SLACK = 1e-6


def is_number(value: Any) -> bool:
    """A real number that is not a bool (``True`` is not a time step)."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def check_finite(name: str, value: Any) -> float:
    """A finite real number (not a bool)."""
    if not is_number(value) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def check_positive(name: str, value: Any, unit: str = "") -> float:
    """A finite number > 0."""
    v = check_finite(name, value)
    if v <= 0:
        raise ValueError(f"{name} must be > 0{' ' + unit if unit else ''}, got {value!r}")
    return v


def check_nonnegative(name: str, value: Any, unit: str = "") -> float:
    """A finite number >= 0."""
    if not is_number(value) or not math.isfinite(float(value)) or float(value) < 0:
        raise ValueError(
            f"{name} must be a finite number >= 0{' ' + unit if unit else ''}, got {value!r}"
        )
    return float(value)


def check_dt(dt: Any) -> float:
    """A sample time: a finite number > 0 [s]."""
    if not is_number(dt) or not math.isfinite(float(dt)) or float(dt) <= 0:
        raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
    return float(dt)


def check_vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    """``n`` finite numbers as a float array of shape ``(n,)``."""
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {value!r}") from None
    if v.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got {v.shape[0]}")
    if not np.isfinite(v).all():
        raise ValueError(f"{name} must be finite, got {v.tolist()}")
    return v


def check_pose(name: str, value: ArrayLike) -> FloatArray:
    """A pose ``[x, y, phi]`` [m, m, rad]."""
    return check_vector(name, value, 3)


def check_gamma(value: ArrayLike, n: int, name: str = "gamma") -> FloatArray:
    """Wheel effectiveness in [0, 1] (rounding overshoot of :data:`GAMMA_SLACK` clipped)."""
    g = check_vector(name, value, n)
    if np.any(g < -GAMMA_SLACK) or np.any(g > 1.0 + GAMMA_SLACK):
        raise ValueError(f"{name} must lie in [0, 1], got {g.tolist()}")
    return np.clip(g, 0.0, 1.0)


def check_pose_std(pose_std: ArrayLike) -> FloatArray:
    """Three standard deviations >= 0 [m, m, rad], floored at :data:`MIN_POSE_STD`."""
    try:
        s = np.asarray(pose_std, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"pose_std must be 3 numbers [m, m, rad], got {pose_std!r}") from None
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s < 0):
        raise ValueError(f"pose_std must be 3 finite values >= 0 [m, m, rad], got {s.tolist()}")
    return np.maximum(s, MIN_POSE_STD)


def check_wheel_std(wheel_std: Any) -> float:
    """Wheel-speed noise: a finite number >= 0 [rad/s]."""
    return check_nonnegative("wheel_std", wheel_std, "rad/s")


def measurement_or_none(z: ArrayLike | None) -> FloatArray | None:
    """A pose measurement as a (3,) array, or ``None`` when missing or not finite."""
    if z is None:
        return None
    try:
        v = np.asarray(z, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"a pose measurement must be 3 numbers or None, got {z!r}") from None
    if v.shape != (3,):
        raise ValueError(f"a pose measurement must have 3 entries [x, y, phi], got {v.shape[0]}")
    if not np.isfinite(v).all():
        return None
    return v


def printable(text: object) -> str:
    """``str(text)`` with control characters escaped (``\\n`` as ``\\\\n``): user-supplied names
    inside a one-line message stay on one line."""
    s = str(text)
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in s)
