"""Wheel geometry of a general omnidirectional base: one wheel's row of the inverse kinematics.

Conventions
-----------
Body frame: ``x`` forward, ``y`` to the left, angles counter-clockwise from ``x``. A wheel sits
at the contact point ``p = (x, y)`` [m]; its *drive direction* ``d = (cos delta, sin delta)`` is
where its contact moves when the wheel turns at a positive speed and its rollers do not; its
*roller angle* ``alpha`` is the angle from the wheel's axle ``a = (sin delta, -cos delta)``
(``d`` turned by -90 deg) to the axis of the roller touching the ground, counter-clockwise.
``alpha = 90 deg`` is an omni wheel (roller axis along ``d``), ``45`` / ``135 deg`` the two
hands of a mecanum wheel; ``alpha = 0`` (rollers along the axle) drives nothing and is refused.

Derivation
----------
With body twist ``xi = [vx, vy, w]`` the contact point moves at
``v_c = (vx - w y, vy + w x)`` (``v + w x p``). A roller spins freely about its own axis
``n = cos(alpha) a + sin(alpha) d = (sin(delta + alpha), -cos(delta + alpha))``, so it absorbs
any contact motion perpendicular to ``n`` and none along it: the wheel itself must supply the
component along ``n``. The wheel turning at ``omega`` moves the contact by ``r omega d``, whose
component along ``n`` is ``r omega sin(alpha)``. Hence

    omega = n . v_c / (r sin(alpha))
          = [sin(delta+alpha), -cos(delta+alpha), -x cos(delta+alpha) - y sin(delta+alpha)] . xi
            / (r sin(alpha)),

one row of ``omega = J xi``. For the radial omni wheel of the three-wheel base (``p = L (cos
theta, sin theta)``, ``delta = theta + 90 deg``, ``alpha = 90 deg``) the row is the paper's
``[-sin theta, cos theta, L] / r``; for a mecanum base it is the textbook matrix (see
:func:`mecanum_wheels`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from omnifault.model.validation import check_finite

#: |sin(roller angle)| below this: the rollers run along the axle and the wheel drives nothing.
MIN_ROLLER_SINE = 1e-6


@dataclass(frozen=True)
class Wheel:
    """One wheel of a general base (body frame, SI units, angles in radians).

    Parameters
    ----------
    x, y : float
        Contact point on the body [m].
    drive_angle : float
        Direction ``delta`` [rad] in which the contact moves at a positive wheel speed.
    roller_angle : float
        ``alpha`` [rad] from the axle to the roller axis: ``pi/2`` omni, ``pi/4`` or ``3 pi/4``
        mecanum.
    radius : float
        Wheel radius [m], > 0.
    max_speed : float
        Bound on the wheel's angular speed [rad/s], > 0.
    """

    x: float
    y: float
    drive_angle: float
    roller_angle: float = math.pi / 2
    radius: float = 0.05
    max_speed: float = 20.0

    def check(self, label: str = "wheel") -> None:
        """Raise ``ValueError`` naming the field when the wheel is not physical."""
        for name in ("x", "y", "drive_angle", "roller_angle", "radius", "max_speed"):
            check_finite(f"{label}.{name}", getattr(self, name))
        if self.radius <= 0:
            raise ValueError(f"{label}.radius must be > 0 m, got {self.radius}")
        if self.max_speed <= 0:
            raise ValueError(f"{label}.max_speed must be > 0 rad/s, got {self.max_speed}")
        if abs(math.sin(self.roller_angle)) < MIN_ROLLER_SINE:
            raise ValueError(
                f"{label}.roller_angle = {math.degrees(self.roller_angle):g} deg puts the rollers "
                "along the axle: the wheel would drive nothing (use 90 for omni, 45 or 135 for "
                "mecanum)"
            )


def wheel_row(
    x: Any, y: Any, drive_angle: Any, roller_angle: Any, radius: Any, lib: Any = math
) -> list[Any]:
    """Row of ``omega = J xi`` for one wheel: ``[dvx, dvy, dw]`` [rad/s per m/s, rad/s per rad/s].

    ``lib`` supplies ``sin`` and ``cos``: :mod:`math` or :mod:`numpy` for numbers, :mod:`casadi`
    or :mod:`sympy` for symbols (the Lie analysis builds its exact fields with this very row).

    >>> [round(v, 12) for v in wheel_row(0.2, 0.15, 0.0, math.pi / 4, 0.05)]
    [20.0, -20.0, -7.0]
    """
    s, c = lib.sin(drive_angle + roller_angle), lib.cos(drive_angle + roller_angle)
    k = 1 / (radius * lib.sin(roller_angle))
    return [s * k, -c * k, (-x * c - y * s) * k]


def radial_omni_wheels(
    angles: tuple[float, ...], body_radius: float, radius: float, max_speed: float
) -> tuple[Wheel, ...]:
    """Omni wheels at ``body_radius`` and mounting angles ``theta_i`` [rad], driving
    tangentially (counter-clockwise): the three-wheel base of the paper and its N-wheel kin."""
    return tuple(
        Wheel(body_radius * math.cos(t), body_radius * math.sin(t), t + math.pi / 2,
              math.pi / 2, radius, max_speed)  # fmt: skip
        for t in angles
    )


def mecanum_wheels(lx: float, ly: float, radius: float, max_speed: float) -> tuple[Wheel, ...]:
    """The four wheels of a mecanum base, in the order front-left, front-right, rear-left,
    rear-right, at ``(+-lx, +-ly)`` [m], every one driving forward (``+x``).

    Rollers: ``45 deg`` on the front-left and rear-right wheel, ``135 deg`` on the other two (the
    usual "X" assembly: seen from above the rollers touching the ground form an X). The wheel
    speeds are then the textbook ``omega = (1/r) [[1, -1, -(lx+ly)], [1, 1, lx+ly],
    [1, 1, -(lx+ly)], [1, -1, lx+ly]] xi``.
    """
    q = math.pi / 4
    corners = ((lx, ly, q), (lx, -ly, 3 * q), (-lx, ly, 3 * q), (-lx, -ly, q))
    return tuple(Wheel(x, y, 0.0, a, radius, max_speed) for x, y, a in corners)
