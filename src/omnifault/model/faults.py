"""Actuator fault modes and fault schedules.

Wheels are numbered from 1 in every public interface (as in the paper and the scenario files).
A fault maps the commanded wheel speed ``omega_j`` to the actual one:

* ``locked``  -> ``0`` (paper: ``gamma_j = 0``);
* ``stuck``   -> ``value`` [rad/s] whatever is commanded (``gamma_j = 0``, ``offset_j = value``);
* ``partial`` -> ``gamma * omega_j`` with ``gamma`` in (0, 1) (loss of effectiveness);
* ``free``    -> motor dead, wheel free-spinning: it drives nothing and constrains nothing. The
  controller and detector models treat it like ``locked`` (``gamma_j = 0``); only the physics
  plant simulates the free wheel, the kinematic plant approximates it as locked.

In vector form the actual speeds are ``gamma * omega + offset`` (see
:func:`omnifault.model.kinematics.actual_wheel_speeds`).

A fault is permanent unless it has an end time ``until`` [s]: a transient jam (the wheel blocks
at ``time`` and turns again at ``until``). The plants release the wheel at ``until``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class FaultKind(StrEnum):
    LOCKED = "locked"
    STUCK = "stuck"
    PARTIAL = "partial"
    FREE = "free"


@dataclass(frozen=True)
class Fault:
    """One actuator fault.

    Parameters
    ----------
    wheel : int
        Failed wheel, 1-based.
    time : float
        Onset time [s], >= 0.
    kind : FaultKind or str
        ``locked``, ``stuck`` or ``partial``.
    value : float, optional
        Stuck speed [rad/s] (``stuck`` only).
    gamma : float, optional
        Remaining effectiveness in (0, 1) (``partial`` only).
    until : float, optional
        End time [s] of a transient fault (> ``time``); ``None``: permanent.
    """

    wheel: int
    time: float = 0.0
    kind: FaultKind = FaultKind.LOCKED
    value: float | None = None
    gamma: float | None = None
    until: float | None = None

    def __post_init__(self) -> None:
        try:
            kind = FaultKind(self.kind)
        except ValueError:
            allowed = ", ".join(k.value for k in FaultKind)
            raise ValueError(f"fault kind must be one of {allowed}; got {self.kind!r}") from None
        object.__setattr__(self, "kind", kind)
        if isinstance(self.wheel, bool) or not isinstance(self.wheel, int | np.integer):
            raise ValueError(f"fault wheel must be an integer (1-based), got {self.wheel!r}")
        if self.wheel < 1:
            raise ValueError(f"fault wheel is 1-based and must be >= 1, got {self.wheel}")
        if not math.isfinite(self.time) or self.time < 0:
            raise ValueError(f"fault time must be a finite number >= 0 s, got {self.time}")
        if self.until is not None and (
            isinstance(self.until, bool) or not math.isfinite(self.until)
            or self.until <= self.time
        ):  # fmt: skip
            raise ValueError(
                f"fault until must be a finite end time after its onset ({self.time} s), "
                f"got {self.until}"
            )
        if kind is FaultKind.STUCK:
            if self.value is None or not math.isfinite(self.value):
                raise ValueError(f"a stuck fault needs a finite value [rad/s], got {self.value}")
            if self.gamma is not None:
                raise ValueError("a stuck fault takes 'value', not 'gamma'")
        elif kind is FaultKind.PARTIAL:
            if self.gamma is None or not math.isfinite(self.gamma) or not 0 < self.gamma < 1:
                raise ValueError(
                    f"a partial fault needs gamma strictly between 0 and 1, got {self.gamma}"
                )
            if self.value is not None:
                raise ValueError("a partial fault takes 'gamma', not 'value'")
        elif self.value is not None or self.gamma is not None:
            raise ValueError(f"a {kind.value} fault takes neither 'value' nor 'gamma'")

    @property
    def index(self) -> int:
        """0-based wheel index."""
        return int(self.wheel) - 1

    def active_at(self, t: float) -> bool:
        """The fault acts at time ``t`` [s]: from its onset, before its end (if any)."""
        return self.time <= t + 1e-12 and (self.until is None or t + 1e-12 < self.until)

    @property
    def effectiveness(self) -> float:
        return float(self.gamma) if self.gamma is not None else 0.0

    @property
    def offset(self) -> float:
        return float(self.value) if self.value is not None else 0.0


def fault_vectors(faults: Iterable[Fault], n_wheels: int) -> tuple[FloatArray, FloatArray]:
    """``(gamma, offset)`` arrays of length ``n_wheels`` for a set of active faults."""
    gamma = np.ones(n_wheels)
    offset = np.zeros(n_wheels)
    for f in faults:
        if f.wheel > n_wheels:
            raise ValueError(f"fault wheel {f.wheel} is out of range 1..{n_wheels}")
        gamma[f.index] = f.effectiveness
        offset[f.index] = f.offset
    return gamma, offset


def mode_gamma(mode: int, n_wheels: int = 3) -> FloatArray:
    """Fault matrix diagonal of the paper's mode: 0 healthy, ``j`` = wheel ``j`` locked."""
    if not 0 <= mode <= n_wheels:
        raise ValueError(f"mode must be in 0..{n_wheels}, got {mode}")
    gamma = np.ones(n_wheels)
    if mode:
        gamma[mode - 1] = 0.0
    return gamma


def locked_gamma(wheels: Sequence[int], n_wheels: int = 3) -> FloatArray:
    """Fault matrix diagonal with every listed (1-based) wheel locked."""
    gamma = np.ones(n_wheels)
    for w in wheels:
        if not 1 <= w <= n_wheels:
            raise ValueError(f"wheel {w} is out of range 1..{n_wheels}")
        gamma[w - 1] = 0.0
    return gamma


@dataclass(frozen=True)
class FaultSchedule:
    """Faults with onset times; maps commanded to actual wheel speeds at time ``t``.

    >>> s = FaultSchedule([Fault(wheel=3, time=10.0)], n_wheels=3)
    >>> s.apply([1.0, 2.0, 3.0], t=12.0).tolist()
    [1.0, 2.0, 0.0]
    """

    faults: tuple[Fault, ...]
    n_wheels: int = 3

    def __init__(self, faults: Iterable[Fault] = (), n_wheels: int = 3) -> None:
        fs = tuple(sorted(faults, key=lambda f: f.time))
        seen: set[int] = set()
        for f in fs:
            if f.wheel > n_wheels:
                raise ValueError(f"fault wheel {f.wheel} is out of range 1..{n_wheels}")
            if f.wheel in seen:
                raise ValueError(f"wheel {f.wheel} has more than one fault; give one per wheel")
            seen.add(f.wheel)
        object.__setattr__(self, "faults", fs)
        object.__setattr__(self, "n_wheels", n_wheels)

    def active(self, t: float) -> tuple[Fault, ...]:
        """Faults acting at ``t``: onset at or before ``t``, end (if any) after it."""
        return tuple(f for f in self.faults if f.active_at(t))

    def change_times(self) -> tuple[float, ...]:
        """Times [s] at which the set of active faults changes (onsets and ends), sorted."""
        ends = [f.until for f in self.faults if f.until is not None]
        return tuple(sorted({f.time for f in self.faults} | set(ends)))

    def vectors(self, t: float) -> tuple[FloatArray, FloatArray]:
        """``(gamma, offset)`` in force at time ``t``."""
        return fault_vectors(self.active(t), self.n_wheels)

    def apply(self, omega_cmd: ArrayLike, t: float) -> FloatArray:
        """Actual wheel speeds [rad/s] for commanded ``omega_cmd`` at time ``t``."""
        gamma, offset = self.vectors(t)
        return gamma * np.asarray(omega_cmd, dtype=float) + offset

    def failed_wheels(self, t: float) -> tuple[int, ...]:
        """1-based wheels with a complete failure (locked or stuck) at time ``t``."""
        return tuple(sorted(f.wheel for f in self.active(t) if f.kind is not FaultKind.PARTIAL))
