"""Validated real-time settings of the robot-side stack (the ``navigator:`` block of a scenario
file; :class:`omnifault.runtime.Navigator`)."""

from __future__ import annotations

from pydantic import Field

from omnifault.config.types import Strict


class NavigatorSettings(Strict):
    """Watchdog, stop deceleration and compute deadline of a navigator (SI units)."""

    watchdog_s: float = Field(
        0.5, gt=0, le=60.0, description="no measurement for longer than this: ramp to a stop [s]"
    )
    stop_decel: float | None = Field(
        None, gt=0, le=1.0e5,
        description="wheel deceleration of a watchdog stop [rad/s^2] (default: the robot's "
        "max_wheel_accel, else 50)",
    )
    deadline_s: float | None = Field(
        None, gt=0, le=10.0, description="compute deadline of a step [s] (none: no limit)"
    )
