"""Validated real-time settings of the robot-side stack (the ``navigator:`` block of a scenario
file; :class:`omnifault.runtime.Navigator`)."""

from __future__ import annotations

from pydantic import Field

from omnifault.config.types import Strict


class ProbeSettings(Strict):
    """The self-test's probing manoeuvre in place (:mod:`omnifault.runtime.self_test`)."""

    duration_s: float = Field(
        4.0, gt=0, le=10.0, description="length of the manoeuvre [s] (whole control periods)"
    )
    max_displacement_m: float = Field(
        0.03, gt=0, le=1.0, description="largest distance from the start pose [m]"
    )
    max_heading_deg: float = Field(
        5.0, gt=0, le=45.0, description="largest heading change from the start [deg]"
    )
    margin: float = Field(
        0.75, gt=0, le=1.0,
        description="the design uses this share of both bounds (lag and calibration errors "
        "change the motion a little)",
    )
    hold_steps: int = Field(
        5, ge=1, le=10,
        description="control periods spent on each leg of the manoeuvre (one: the fastest "
        "alternation, for motors whose lag the detector does not allow for)",
    )
    settle_s: float = Field(
        0.2, ge=0, le=5.0, description="wheels at rest after the manoeuvre, still measured [s]"
    )


class NavigatorSettings(Strict):
    """Watchdog, stop deceleration and compute deadline of a navigator (SI units); the
    blindness watch and the self-test before departure."""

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
    blind_window_s: float = Field(
        2.0, gt=0, le=60.0,
        description="a failed wheel the plan would not show within this long is counted blind "
        "[s] (omnifault.estimation.blindness)",
    )
    blind_every: int = Field(
        10, ge=1, le=1000,
        description="the blindness forecast is computed every this many control periods",
    )
    self_test: bool = Field(
        False, description="run the probing self-test in place before departure"
    )
    probe: ProbeSettings = Field(default_factory=lambda: ProbeSettings())
