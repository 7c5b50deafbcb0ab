"""Validated real-time settings of the robot-side stack (the ``navigator:`` block of a scenario
file; :class:`omnifault.runtime.Navigator`)."""

from __future__ import annotations

from typing import Literal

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


class MissionProbeSettings(Strict):
    """Probing inside a mission (:mod:`omnifault.runtime.mission_probe`): a zero-mean square wave
    that turns a wheel the plan leaves the detector blind to, added to the planned command."""

    max_displacement_m: float = Field(
        0.03, gt=0, le=1.0,
        description="largest extra displacement the probe may give a healthy robot [m]",
    )
    max_heading_deg: float = Field(
        30.0, gt=0, le=45.0,
        description="largest extra heading change the probe may give a healthy robot [deg] "
        "(a round robot's footprint does not turn with it; for a heading-sensitive payload 5 "
        "with direction: wheel and half_period_steps: 2, at the cost of a slower diagnosis)",
    )
    margin: float = Field(
        0.6, gt=0, le=1.0,
        description="the amplitude uses this share of both bounds: the open-loop bound; the "
        "planner's feedback on the displaced pose, the motor limits and calibration errors "
        "make the closed-loop excursion larger (measured up to 1.6 times on the blind start)",
    )
    direction: Literal["corner", "wheel"] = Field(
        "corner",
        description="the wave's direction: corner, the body twist that turns the blind wheel "
        "fastest within both bounds (its drive direction and a rotation); wheel, the blind "
        "wheel alone",
    )
    half_period_steps: int = Field(
        4, ge=1, le=50, description="control periods of each half of the square wave"
    )
    blind_before_s: float = Field(
        0.2, ge=0, le=60.0,
        description="time blind to some wheel before a probing spell starts [s]",
    )
    max_spell_s: float = Field(
        3.0, gt=0, le=60.0, description="longest probing spell [s]"
    )
    rest_s: float = Field(
        2.0, ge=0, le=60.0,
        description="no probing for this long after a spell ends by its evidence or its "
        "length [s] (how often a blind wheel is checked again)",
    )
    resolution_gamma: float = Field(
        0.3, ge=0, lt=1.0,
        description="a spell ends once the commands sent in it would have shown every probed "
        "wheel turning at this share of its command or less (0: only a locked wheel; 0.3 "
        "asks twice the evidence a locked wheel needs) and the healthy hypothesis holds the "
        "detector's threshold",
    )
    clearance_excursions: float = Field(
        3.0, ge=0, le=100.0,
        description="no probing closer to an obstacle's inflated boundary than this many "
        "max_displacement_m",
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
    probing: Literal["auto", "off"] = Field(
        "auto",
        description="auto: probe a wheel the plan leaves the detector blind to "
        "(mission_probe); off: passive detection only",
    )
    mission_probe: MissionProbeSettings = Field(default_factory=lambda: MissionProbeSettings())
