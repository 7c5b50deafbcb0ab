"""The scenario model (pydantic; unknown fields, NaN, infinities and coercions are refused).

The file format is documented in :mod:`omnifault.config` and the README ("Scenario files");
the limits below keep a scenario's cost bounded and known before it runs.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

import numpy as np
import yaml
from pydantic import (
    Field,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from omnifault.config.plant import PlantConfig
from omnifault.config.runtime import NavigatorSettings
from omnifault.config.types import Strict
from omnifault.control import NMPCSettings
from omnifault.estimation import DetectorSettings
from omnifault.model import (
    PRESETS,
    Fault,
    FaultKind,
    FaultSchedule,
    Obstacle,
    RobotParams,
    Wheel,
)

#: Limits that keep a scenario's cost bounded and known before it runs (a file beyond them is
#: refused when it is loaded, in well under a second).
MAX_WAYPOINTS = 10_000
MAX_OBSTACLES = 10_000
MAX_FAULTS = 64
MAX_STEPS = 200_000  # duration / dt: 5.5 h at 10 Hz, about 0.2 GB of per-step logs
MAX_COORDINATE_M = 1.0e6  # |x|, |y| of poses, waypoints and obstacles
MAX_PATH_KNOTS = 10_000  # knots of one obstacle's path
MAX_OBSTACLE_SPEED = 100.0  # |vx|, |vy| of a moving obstacle [m/s]
MAX_TIME_S = 1.0e6  # |t| of path knots and of at_time [s]


class WheelConfig(Strict):
    """One wheel of the general form (:class:`omnifault.model.geometry.Wheel`), in degrees."""

    x: float = Field(ge=-20.0, le=20.0, description="contact point x on the body [m]")
    y: float = Field(ge=-20.0, le=20.0, description="contact point y on the body [m]")
    drive_angle_deg: float = Field(
        ge=-3600.0, le=3600.0, description="direction the contact moves at a positive speed [deg]"
    )
    roller_angle_deg: float = Field(
        90.0, ge=-3600.0, le=3600.0,
        description="axle to roller axis [deg]: 90 omni, 45 or 135 mecanum",
    )
    radius: float | None = Field(
        None, gt=0, le=2.0, description="wheel radius [m] (default robot.wheel_radius)"
    )
    max_speed: float | None = Field(
        None, gt=0, le=1.0e4, description="speed bound [rad/s] (default robot.max_wheel_speed)"
    )

    @model_serializer(mode="wrap")
    def _without_unset(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        return {k: v for k, v in handler(self).items() if v is not None}

    def to_wheel(self, radius: float, max_speed: float) -> Wheel:
        return Wheel(
            self.x, self.y, math.radians(self.drive_angle_deg),
            math.radians(self.roller_angle_deg),
            radius if self.radius is None else self.radius,
            max_speed if self.max_speed is None else self.max_speed,
        )  # fmt: skip


#: Fields of the radial form that a preset or a wheel list replaces.
_RADIAL_ONLY = ("body_radius", "wheel_angles_deg")


class RobotConfig(Strict):
    """Geometry and wheel-speed limit of the base (physically plausible ranges), in one of
    three forms:

    * radial (today's): ``wheel_radius, body_radius, wheel_angles_deg``;
    * a preset (:data:`omnifault.model.PRESETS`) with any of its fields overridden:
      ``{preset: mecanum4, lx: 0.25}``;
    * a wheel list: ``{wheels: [{x, y, drive_angle_deg, roller_angle_deg, radius, max_speed},
      ...]}``, ``wheel_radius`` and ``max_wheel_speed`` being the defaults of every wheel.

    Fields that a form does not use are refused, naming them.
    """

    preset: str | None = Field(None, description="named geometry: " + ", ".join(PRESETS))
    wheel_radius: float = Field(0.05, gt=0, le=2.0, description="wheel radius r [m]")
    body_radius: float = Field(
        0.20, ge=0.01, le=20.0, description="centre to wheel contact L [m]"
    )
    wheel_angles_deg: list[float] = Field(
        default_factory=lambda: [0.0, 120.0, 240.0], min_length=3, max_length=16,
        description="wheel mounting angles [deg]",
    )
    lx: float | None = Field(None, gt=0, le=20.0, description="half wheelbase [m] (mecanum4)")
    ly: float | None = Field(None, gt=0, le=20.0, description="half track [m] (mecanum4)")
    wheels: list[WheelConfig] | None = Field(
        None, min_length=3, max_length=16, description="the general form: every wheel"
    )
    max_wheel_speed: float = Field(
        20.0, gt=0, le=1.0e4, description="wheel speed bound [rad/s]"
    )
    footprint_radius: float = Field(
        0.25, ge=0, le=50.0, description="radius of the robot's outline [m]"
    )
    max_wheel_accel: float | None = Field(
        None, gt=0, le=1.0e5,
        description="wheel acceleration bound [rad/s^2] of the controller and the motors "
        "(null: unbounded)",
    )

    @field_validator("wheel_angles_deg")
    @classmethod
    def _angles(cls, v: list[float]) -> list[float]:
        for i, a in enumerate(v):
            if abs(a) > 3600.0:
                raise ValueError(f"wheel_angles_deg[{i}] = {a} is not an angle in degrees")
        return v

    @model_validator(mode="after")
    def _geometry(self) -> RobotConfig:
        given = self.model_fields_set
        if self.preset is not None and self.wheels is not None:
            raise ValueError("give either preset or wheels, not both")
        if self.preset is not None and self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}; got {self.preset!r}")
        takes: tuple[str, ...] = ()
        if self.preset is not None:
            takes = PRESETS[self.preset]
            bad = [n for n in (*_RADIAL_ONLY, "lx", "ly") if n in given and n not in takes]
            what = f"the {self.preset} preset"
        elif self.wheels is not None:
            bad = [n for n in (*_RADIAL_ONLY, "lx", "ly") if n in given]
            what = "a wheel list (set them on the wheels)"
        else:
            bad = [n for n in ("lx", "ly") if n in given]
            what = "the radial form (they belong to the mecanum4 preset)"
        if bad:
            raise ValueError(f"{', '.join(bad)} cannot be set with {what}")
        self.to_params()
        return self

    @model_serializer(mode="wrap")
    def _form(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        out = handler(self)
        if self.preset is None and self.wheels is None:  # the radial form reads as it always did
            return {k: v for k, v in out.items() if k not in ("preset", "lx", "ly", "wheels")}
        drop = {*_RADIAL_ONLY, "lx", "ly"} if self.wheels is not None else {"wheels"}
        if self.preset is not None:
            drop |= {n for n in (*_RADIAL_ONLY, "lx", "ly") if n not in PRESETS[self.preset]}
        return {k: v for k, v in out.items() if k not in drop and (v is not None or k in (
            "max_wheel_accel",))}

    @property
    def n_wheels(self) -> int:
        if self.wheels is not None:
            return len(self.wheels)
        if self.preset is not None:
            return self.to_params().n_wheels
        return len(self.wheel_angles_deg)

    def to_params(self) -> RobotParams:
        if self.wheels is not None:
            return RobotParams.from_wheels(
                [w.to_wheel(self.wheel_radius, self.max_wheel_speed) for w in self.wheels],
                max_wheel_accel=self.max_wheel_accel,
            )
        if self.preset is not None:
            opts = {n: getattr(self, n) for n in PRESETS[self.preset] if n in self.model_fields_set}
            return RobotParams.preset(self.preset, **opts)
        return RobotParams.from_degrees(
            self.wheel_angles_deg,
            wheel_radius=self.wheel_radius,
            body_radius=self.body_radius,
            max_wheel_speed=self.max_wheel_speed,
            max_wheel_accel=self.max_wheel_accel,
        )


Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M)]


Speed = Annotated[float, Field(ge=-MAX_OBSTACLE_SPEED, le=MAX_OBSTACLE_SPEED)]


class ObstacleConfig(Strict):
    """A circle, in one of three forms:

    * static: ``{x, y, radius}`` (on the robot's map);
    * constant velocity: ``{x, y, radius, vx, vy}`` [m/s] from t = 0, with ``(x, y)`` its
      position at t = 0, or at ``at_time`` [s] when given (where it passes at that time);
    * a path: ``{radius, path: [[t, x, y], ...]}``, piecewise linear in time [s, m, m], held
      at the first knot before it and at the last one after it.

    A moving obstacle (either of the last two, also at zero speed) is sensed with noise and
    tracked by the robot. Fields that are not given are left out of the dumped mapping, so a
    static obstacle reads back as ``{x, y, radius}``.
    """

    x: Coordinate | None = None
    y: Coordinate | None = None
    radius: float = Field(gt=0, le=1.0e4)
    vx: Speed | None = Field(None, description="velocity x [m/s] (moving)")
    vy: Speed | None = Field(None, description="velocity y [m/s] (moving)")
    at_time: float | None = Field(
        None, ge=-MAX_TIME_S, le=MAX_TIME_S,
        description="time [s] at which a constant-velocity obstacle is at (x, y) (default 0)",
    )
    path: list[list[float]] | None = Field(
        None, min_length=2, max_length=MAX_PATH_KNOTS, description="knots [t, x, y] [s, m, m]"
    )

    @field_validator("path")
    @classmethod
    def _path(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is None:
            return v
        for i, k in enumerate(v):
            if len(k) != 3:
                raise ValueError(f"knot {i} must be [t, x, y], got {k}")
            if abs(k[0]) > MAX_TIME_S or max(abs(k[1]), abs(k[2])) > MAX_COORDINATE_M:
                raise ValueError(
                    f"knot {i} = {k} is out of range (|t| <= {MAX_TIME_S:g} s, "
                    f"|x|, |y| <= {MAX_COORDINATE_M:g} m)"
                )
            if i and k[0] <= v[i - 1][0]:
                raise ValueError(
                    f"knot times must increase strictly: knot {i} at t = {k[0]} s after "
                    f"t = {v[i - 1][0]} s"
                )
        return v

    @model_validator(mode="after")
    def _form(self) -> ObstacleConfig:
        if self.path is not None:
            extra = [n for n in ("x", "y", "vx", "vy", "at_time") if getattr(self, n) is not None]
            if extra:
                raise ValueError(
                    f"an obstacle with a path takes only radius and path, not {', '.join(extra)}"
                )
            return self
        missing = [n for n in ("x", "y") if getattr(self, n) is None]
        if missing:
            raise ValueError(
                f"obstacle needs {' and '.join(missing)} (or a path: {{radius, path: "
                "[[t, x, y], ...]})"
            )
        if self.at_time is not None and self.vx is None and self.vy is None:
            raise ValueError("at_time goes with a velocity (vx, vy): a static obstacle has none")
        return self

    @model_serializer(mode="wrap")
    def _without_unset(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        return {k: v for k, v in handler(self).items() if v is not None}

    @property
    def moving(self) -> bool:
        return self.path is not None or self.vx is not None or self.vy is not None

    def to_obstacle(self) -> Obstacle:
        if self.path is not None:
            return Obstacle.along_path(self.radius, self.path)
        assert self.x is not None and self.y is not None
        if not self.moving:
            return Obstacle(self.x, self.y, self.radius)
        return Obstacle(self.x, self.y, self.radius, vx=self.vx or 0.0, vy=self.vy or 0.0,
                        at_time=self.at_time or 0.0)  # fmt: skip


class FaultConfig(Strict):
    wheel: int = Field(ge=1, description="failed wheel, 1-based")
    time: float = Field(ge=0, description="onset [s]")
    kind: FaultKind = Field(FaultKind.LOCKED, strict=False)
    value: float | None = Field(None, description="stuck speed [rad/s] (kind: stuck)")
    gamma: float | None = Field(None, description="remaining effectiveness (kind: partial)")
    until: float | None = Field(
        None, description="end of a transient fault [s] (> time); null: permanent"
    )

    @model_validator(mode="after")
    def _consistent(self) -> FaultConfig:
        if self.until is not None and self.until <= self.time:
            raise ValueError(
                f"until = {self.until} s must be after the onset time = {self.time} s"
            )
        self.to_fault()
        return self

    def to_fault(self) -> Fault:
        return Fault(self.wheel, self.time, self.kind, self.value, self.gamma, self.until)


class NoiseConfig(Strict):
    """The pose sensor and the wheel-speed noise.

    ``latency_steps`` delays every pose by that many control periods (the controller knows
    the latency and predicts the pose forward over it); an outlier (probability
    ``outlier_prob`` per sample) adds ``outlier_position`` [m] in a random direction and
    ``outlier_heading`` [rad] with a random sign.
    """

    pose_std: list[float] = Field(default_factory=lambda: [0.01, 0.01, 0.01])
    wheel_std: float = Field(0.05, ge=0, le=100.0, description="wheel-speed noise [rad/s]")
    seed: int = Field(0, ge=0, lt=2**63)
    dropout: float = Field(0.0, ge=0, lt=1, description="probability a pose sample is lost")
    latency_steps: int = Field(0, ge=0, le=20, description="pose delay [control periods]")
    outlier_prob: float = Field(0.0, ge=0, le=0.5, description="probability of a pose glitch")
    outlier_position: float = Field(0.10, ge=0, le=100.0, description="glitch size [m]")
    outlier_heading: float = Field(0.0, ge=0, le=math.pi, description="glitch size [rad]")
    obstacle_std: float = Field(
        0.05, ge=0, le=100.0,
        description="noise of each sensed position of a moving obstacle [m] (per axis)",
    )

    @field_validator("pose_std")
    @classmethod
    def _pose_std(cls, v: list[float]) -> list[float]:
        if len(v) != 3 or any(s < 0 or s > 100.0 for s in v):
            raise ValueError("must be 3 values in [0, 100] [m, m, rad]")
        return v


class Scenario(Strict):
    name: str = Field(min_length=1, max_length=200)
    description: str = Field("", max_length=10_000)
    robot: RobotConfig = Field(default_factory=lambda: RobotConfig())
    dt: float = Field(0.1, gt=0, le=1.0, description="control and sensing period [s]")
    duration: float = Field(60.0, gt=0, description="[s]; ends early at the last waypoint")
    start: list[Coordinate] = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    waypoints: list[list[Coordinate]] = Field(min_length=1, max_length=MAX_WAYPOINTS)
    waypoint_tolerance: float = Field(0.10, gt=0, le=100.0)
    obstacles: list[ObstacleConfig] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    faults: list[FaultConfig] = Field(default_factory=list, max_length=MAX_FAULTS)
    noise: NoiseConfig = Field(default_factory=lambda: NoiseConfig())
    controller: NMPCSettings = Field(default_factory=lambda: NMPCSettings())
    estimator: DetectorSettings = Field(default_factory=lambda: DetectorSettings())
    navigator: NavigatorSettings = Field(default_factory=lambda: NavigatorSettings())
    plant: PlantConfig = Field(default_factory=lambda: PlantConfig())

    @field_validator("plant", mode="before")
    @classmethod
    def _plant_shorthand(cls, v: Any) -> Any:
        return {"type": v} if isinstance(v, str) else v

    @field_validator("start")
    @classmethod
    def _start(cls, v: list[float]) -> list[float]:
        if len(v) != 3:
            raise ValueError(f"start must be [x, y, phi], got {v}")
        return v

    @field_validator("waypoints")
    @classmethod
    def _waypoints(cls, v: list[list[float]]) -> list[list[float]]:
        for i, w in enumerate(v):
            if len(w) not in (2, 3):
                raise ValueError(f"waypoint {i} must be [x, y] or [x, y, phi], got {w}")
        if len({len(w) for w in v}) > 1:
            raise ValueError("waypoints must all be [x, y] or all be [x, y, phi], not a mix")
        return v

    @model_validator(mode="after")
    def _mission(self) -> Scenario:
        steps = self.duration / self.dt
        if steps < 1.0 - 1e-9:
            raise ValueError(
                f"duration ({self.duration} s) is shorter than one control period dt "
                f"({self.dt} s)"
            )
        if steps > MAX_STEPS:
            raise ValueError(
                f"duration / dt = {steps:.0f} steps exceeds the limit of {MAX_STEPS} steps "
                f"(duration {self.duration} s, dt {self.dt} s); split the mission"
            )
        self._check_faults()
        self._check_clear_of_obstacles()
        pct = self.plant.mismatch.wheel_radius_pct
        n = self.robot.n_wheels
        if isinstance(pct, list) and len(pct) != n:
            raise ValueError(
                f"plant.mismatch.wheel_radius_pct lists {len(pct)} values but the robot has "
                f"{n} wheels"
            )
        if self.plant.type == "mujoco" and self.plant.mujoco_settings().wheel_model == "rollers":
            for i, w in enumerate(self.robot_params().as_wheels()):
                if abs(math.sin(w.roller_angle)) != 1.0:
                    raise ValueError(
                        "plant.mujoco.wheel_model = rollers builds omni wheels only (roller "
                        f"angle 90 deg); wheel {i + 1} has {math.degrees(w.roller_angle):g} deg: "
                        "use wheel_model capsule"
                    )
        if self.controller.dt != self.dt:
            # the controller's sample time is the scenario's
            self.controller = self.controller.model_copy(update={"dt": self.dt})
        return self

    def _check_faults(self) -> None:
        n = self.robot.n_wheels
        wheels = [f.wheel for f in self.faults]
        for i, f in enumerate(self.faults):
            if f.wheel > n:
                raise ValueError(f"faults[{i}].wheel = {f.wheel} is out of range 1..{n}")
            if f.time >= self.duration:
                raise ValueError(
                    f"faults[{i}].time = {f.time} s is not before the end of the mission "
                    f"(duration {self.duration} s)"
                )
            if f.until is not None and f.until > self.duration:
                raise ValueError(
                    f"faults[{i}].until = {f.until} s is after the end of the mission "
                    f"(duration {self.duration} s)"
                )
            if f.value is not None and abs(f.value) > self.robot.max_wheel_speed:
                raise ValueError(
                    f"faults[{i}].value = {f.value} rad/s is beyond robot.max_wheel_speed "
                    f"({self.robot.max_wheel_speed} rad/s)"
                )
        if len(set(wheels)) != len(wheels):
            raise ValueError(f"faults name a wheel twice ({wheels}); give one fault per wheel")

    def _check_clear_of_obstacles(self) -> None:
        """Start and waypoints outside every static obstacle, the start outside every moving
        one where it is at t = 0 (footprint included), vectorised."""
        if not self.obstacles:
            return
        fp = self.robot.footprint_radius
        index = [i for i, o in enumerate(self.obstacles) if not o.moving]
        pts = np.array([self.start[:2]] + [w[:2] for w in self.waypoints])
        if index:
            obs = np.array([[self.obstacles[i].x, self.obstacles[i].y, self.obstacles[i].radius]
                            for i in index])  # fmt: skip
            d = np.hypot(pts[:, None, 0] - obs[None, :, 0], pts[:, None, 1] - obs[None, :, 1])
            inside = d < obs[None, :, 2] + fp
            if inside.any():
                k, j = (int(v) for v in np.argwhere(inside)[0])
                label = "start" if k == 0 else f"waypoints[{k - 1}]"
                o = self.obstacles[index[j]]
                raise ValueError(
                    f"{label} {pts[k].tolist()} is inside obstacles[{index[j]}] (centre ({o.x}, "
                    f"{o.y}), radius {o.radius} m + footprint {fp} m; distance {d[k, j]:.3f} m)"
                )
        for i, oc in enumerate(self.obstacles):
            if not oc.moving:
                continue
            c = oc.to_obstacle().position(0.0)
            d0 = float(np.hypot(pts[0, 0] - c[0], pts[0, 1] - c[1]))
            if d0 < oc.radius + fp:
                raise ValueError(
                    f"start {pts[0].tolist()} is inside the moving obstacles[{i}] at t = 0 (centre "
                    f"({c[0]:.3f}, {c[1]:.3f}), radius {oc.radius} m + footprint {fp} m; "
                    f"distance {d0:.3f} m)"
                )

    # --- conversions -----------------------------------------------------------------------
    def robot_params(self) -> RobotParams:
        return self.robot.to_params()

    def obstacle_list(self) -> list[Obstacle]:
        return [o.to_obstacle() for o in self.obstacles]

    def fault_list(self) -> list[Fault]:
        return [f.to_fault() for f in self.faults]

    def fault_schedule(self) -> FaultSchedule:
        return FaultSchedule(self.fault_list(), n_wheels=self.robot.n_wheels)

    def waypoint_array(self) -> np.ndarray:
        return np.array([w[:2] for w in self.waypoints], dtype=float)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)
