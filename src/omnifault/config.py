"""Validated scenario files (pydantic; unknown fields are refused).

A scenario is a YAML mapping whose field names are the public format::

    name: paper
    robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
            max_wheel_speed: 20.0, footprint_radius: 0.25}
    dt: 0.1
    duration: 60.0
    start: [0.0, 0.0, 0.0]
    waypoints: [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2]]
    waypoint_tolerance: 0.10
    obstacles: [{x: 2.0, y: 2.0, radius: 0.4}]
    faults: [{wheel: 3, time: 10.0, kind: locked}]
    noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
    controller: {...}   # omnifault.control.NMPCSettings
    estimator: {...}    # omnifault.estimation.DetectorSettings
    plant: kinematic    # or {type: mujoco, ...}

Use :func:`load_scenario` (a built-in name or a path) and :func:`list_scenarios`.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from omnifault.control import NMPCSettings
from omnifault.estimation import DetectorSettings
from omnifault.model import Fault, FaultKind, FaultSchedule, Obstacle, RobotParams


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)


class RobotConfig(_Strict):
    wheel_radius: float = Field(0.05, gt=0, description="wheel radius r [m]")
    body_radius: float = Field(0.20, gt=0, description="centre to wheel contact L [m]")
    wheel_angles_deg: list[float] = Field(
        default_factory=lambda: [0.0, 120.0, 240.0], min_length=3,
        description="wheel mounting angles [deg]",
    )
    max_wheel_speed: float = Field(20.0, gt=0, description="wheel speed bound [rad/s]")
    footprint_radius: float = Field(0.25, ge=0, description="radius of the robot's outline [m]")

    @model_validator(mode="after")
    def _geometry(self) -> RobotConfig:
        self.to_params()
        return self

    def to_params(self) -> RobotParams:
        return RobotParams.from_degrees(
            self.wheel_angles_deg,
            wheel_radius=self.wheel_radius,
            body_radius=self.body_radius,
            max_wheel_speed=self.max_wheel_speed,
        )


class ObstacleConfig(_Strict):
    x: float
    y: float
    radius: float = Field(gt=0)

    def to_obstacle(self) -> Obstacle:
        return Obstacle(self.x, self.y, self.radius)


class FaultConfig(_Strict):
    wheel: int = Field(ge=1, description="failed wheel, 1-based")
    time: float = Field(ge=0, description="onset [s]")
    kind: FaultKind = FaultKind.LOCKED
    value: float | None = Field(None, description="stuck speed [rad/s] (kind: stuck)")
    gamma: float | None = Field(None, description="remaining effectiveness (kind: partial)")

    @model_validator(mode="after")
    def _consistent(self) -> FaultConfig:
        self.to_fault()
        return self

    def to_fault(self) -> Fault:
        return Fault(self.wheel, self.time, self.kind, self.value, self.gamma)


class NoiseConfig(_Strict):
    pose_std: list[float] = Field(default_factory=lambda: [0.01, 0.01, 0.01])
    wheel_std: float = Field(0.05, ge=0, description="wheel-speed noise [rad/s]")
    seed: int = Field(0, ge=0)
    dropout: float = Field(0.0, ge=0, lt=1, description="probability a pose sample is lost")

    @field_validator("pose_std")
    @classmethod
    def _pose_std(cls, v: list[float]) -> list[float]:
        if len(v) != 3 or any(s < 0 for s in v):
            raise ValueError(f"pose_std must be 3 values >= 0 [m, m, rad], got {v}")
        return v


class MismatchConfig(_Strict):
    """Plant geometry off from the controller's, in percent (robustness studies)."""

    wheel_radius_pct: float = Field(0.0, gt=-50, lt=50)
    body_radius_pct: float = Field(0.0, gt=-50, lt=50)


class PlantConfig(_Strict):
    type: Literal["kinematic", "mujoco"] = "kinematic"
    motor_tau: float = Field(0.0, ge=0, description="first-order motor lag [s]")
    mismatch: MismatchConfig = Field(default_factory=lambda: MismatchConfig())
    mujoco: dict[str, Any] = Field(
        default_factory=dict, description="omnifault.sim.mujoco_plant.MujocoSettings"
    )


class Scenario(_Strict):
    name: str = Field(min_length=1)
    description: str = ""
    robot: RobotConfig = Field(default_factory=lambda: RobotConfig())
    dt: float = Field(0.1, gt=0, le=1.0, description="control and sensing period [s]")
    duration: float = Field(60.0, gt=0, description="[s]; ends early at the last waypoint")
    start: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    waypoints: list[list[float]] = Field(min_length=1)
    waypoint_tolerance: float = Field(0.10, gt=0)
    obstacles: list[ObstacleConfig] = Field(default_factory=list)
    faults: list[FaultConfig] = Field(default_factory=list)
    noise: NoiseConfig = Field(default_factory=lambda: NoiseConfig())
    controller: NMPCSettings = Field(default_factory=lambda: NMPCSettings())
    estimator: DetectorSettings = Field(default_factory=lambda: DetectorSettings())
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
        n = len(self.robot.wheel_angles_deg)
        wheels = [f.wheel for f in self.faults]
        for i, f in enumerate(self.faults):
            if f.wheel > n:
                raise ValueError(f"faults[{i}].wheel = {f.wheel} is out of range 1..{n}")
        if len(set(wheels)) != len(wheels):
            raise ValueError(f"faults name a wheel twice ({wheels}); give one fault per wheel")
        fp = self.robot.footprint_radius
        for i, o in enumerate(self.obstacles):
            for label, p in [("start", self.start)] + [
                (f"waypoints[{j}]", w) for j, w in enumerate(self.waypoints)
            ]:
                d = math.hypot(p[0] - o.x, p[1] - o.y)
                if d < o.radius + fp:
                    raise ValueError(
                        f"{label} {p[:2]} is inside obstacles[{i}] (centre ({o.x}, {o.y}), "
                        f"radius {o.radius} m + footprint {fp} m; distance {d:.3f} m)"
                    )
        if self.controller.dt != self.dt:
            # the controller's sample time is the scenario's
            self.controller = self.controller.model_copy(update={"dt": self.dt})
        return self

    # --- conversions -----------------------------------------------------------------------
    def robot_params(self) -> RobotParams:
        return self.robot.to_params()

    def obstacle_list(self) -> list[Obstacle]:
        return [o.to_obstacle() for o in self.obstacles]

    def fault_list(self) -> list[Fault]:
        return [f.to_fault() for f in self.faults]

    def fault_schedule(self) -> FaultSchedule:
        return FaultSchedule(self.fault_list(), n_wheels=len(self.robot.wheel_angles_deg))

    def waypoint_array(self) -> np.ndarray:
        return np.array([w[:2] for w in self.waypoints], dtype=float)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)


class ScenarioError(ValueError):
    """A scenario file or dict that does not validate; the message names the fields."""


def format_validation_error(err: ValidationError, source: str = "scenario") -> str:
    lines = [f"{source} is invalid:"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"].removeprefix("Value error, ")
        inp = e.get("input")
        shown = "" if isinstance(inp, dict) else f" (got {inp!r})"
        lines.append(f"  {loc}: {msg}{shown}")
    return "\n".join(lines)


def scenario_from_dict(data: dict[str, Any], source: str = "scenario") -> Scenario:
    """Validate a mapping into a :class:`Scenario`; raise :class:`ScenarioError` naming fields."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source} must be a YAML mapping, got {type(data).__name__}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(format_validation_error(err, source)) from None


def _builtin_dir() -> Any:
    return resources.files("omnifault") / "scenarios"


def list_scenarios() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(
        p.name.removesuffix(".yaml") for p in _builtin_dir().iterdir() if p.name.endswith(".yaml")
    )


def scenario_text(name_or_path: str | Path) -> tuple[str, str]:
    """``(source label, YAML text)`` of a built-in name or a file path."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ScenarioError(f"scenario file {str(path)!r} does not exist")
        return str(path), path.read_text()
    res = _builtin_dir() / f"{name_or_path}.yaml"
    if not res.is_file():
        raise ScenarioError(
            f"no built-in scenario {str(name_or_path)!r}; built-ins: {', '.join(list_scenarios())}"
        )
    return f"built-in scenario {name_or_path!r}", res.read_text()


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a built-in scenario (by name) or a YAML file (by path)."""
    source, text = scenario_text(name_or_path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ScenarioError(f"{source} is not valid YAML: {err}") from None
    return scenario_from_dict(data, source)


def parse_fault_spec(spec: str) -> dict[str, Any]:
    """``WHEEL@TIME[:KIND[=VALUE]]`` -> a fault mapping, e.g. ``3@10``, ``1@5:partial=0.5``,
    ``2@8:stuck=3.0``."""
    try:
        head, _, kind_part = spec.partition(":")
        wheel_s, time_s = head.split("@")
        fault: dict[str, Any] = {"wheel": int(wheel_s), "time": float(time_s)}
        if kind_part:
            kind, _, val = kind_part.partition("=")
            fault["kind"] = kind
            if kind == "partial":
                fault["gamma"] = float(val)
            elif kind == "stuck":
                fault["value"] = float(val)
            elif val:
                raise ValueError
    except ValueError:
        raise ScenarioError(
            f"fault {spec!r} is not WHEEL@TIME[:KIND[=VALUE]] (e.g. 3@10, 3@10:locked, "
            "1@5:partial=0.5, 2@8:stuck=3.0)"
        ) from None
    return fault


def with_overrides(
    scenario: Scenario,
    faults: list[str] | None = None,
    no_fault: bool = False,
    seed: int | None = None,
) -> Scenario:
    """A copy of ``scenario`` with its faults replaced (``faults``), removed (``no_fault``) or
    its noise seed changed; the result is validated again."""
    data = scenario.model_dump(mode="json")
    if no_fault and faults:
        raise ScenarioError("give either --fault or --no-fault, not both")
    if no_fault:
        data["faults"] = []
    elif faults:
        data["faults"] = [parse_fault_spec(f) for f in faults]
    if seed is not None:
        data["noise"]["seed"] = seed
    return scenario_from_dict(data, f"scenario {scenario.name!r} with overrides")
