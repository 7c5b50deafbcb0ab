"""Validated scenario files (pydantic; unknown fields are refused).

A scenario is a YAML mapping whose field names are the public format::

    name: paper
    robot: {wheel_radius: 0.05, body_radius: 0.20, wheel_angles_deg: [0, 120, 240],
            max_wheel_speed: 20.0, footprint_radius: 0.25}
    # or robot: {preset: mecanum4, lx: 0.25}    (omni3, omni4-plus, omni4-x, mecanum4)
    # or robot: {wheels: [{x, y, drive_angle_deg, roller_angle_deg, radius, max_speed}, ...]}
    dt: 0.1
    duration: 60.0
    start: [0.0, 0.0, 0.0]
    waypoints: [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2]]
    waypoint_tolerance: 0.10
    obstacles: [{x: 2.0, y: 2.0, radius: 0.4},            # static
                {x: 3.5, y: 0.0, radius: 0.3, vx: 0.0, vy: 0.5, at_time: 11.5},
                {radius: 0.3, path: [[0, 6, -3], [12, 6, -1]]}]   # moving: [t, x, y]
    faults: [{wheel: 3, time: 10.0, kind: locked}]
    noise: {pose_std: [0.01, 0.01, 0.01], wheel_std: 0.05, seed: 0}
    controller: {...}   # omnifault.control.NMPCSettings
    estimator: {...}    # omnifault.estimation.DetectorSettings
    plant: kinematic    # or {type: mujoco, mujoco: {...}} (omnifault.config.MujocoSettings)

Use :func:`load_scenario` (a built-in name or a path) and :func:`list_scenarios`.

Modules: :mod:`~omnifault.config.scenario` (the scenario model and its limits),
:mod:`~omnifault.config.plant` (plant settings), :mod:`~omnifault.config.files` (reading
files, error messages, overrides), :mod:`~omnifault.config.types` (the strict base model).
"""

from omnifault.config.files import (
    MAX_FILE_BYTES,
    ScenarioError,
    check_output_dir,
    format_validation_error,
    list_scenarios,
    load_scenario,
    parse_fault_spec,
    scenario_from_dict,
    scenario_text,
    with_overrides,
)
from omnifault.config.plant import MismatchConfig, MujocoSettings, PlantConfig
from omnifault.config.runtime import MissionProbeSettings, NavigatorSettings, ProbeSettings
from omnifault.config.scenario import (
    FaultConfig,
    NoiseConfig,
    ObstacleConfig,
    RobotConfig,
    Scenario,
)

__all__ = [
    "MAX_FILE_BYTES",
    "FaultConfig",
    "MismatchConfig",
    "MissionProbeSettings",
    "MujocoSettings",
    "NavigatorSettings",
    "NoiseConfig",
    "ObstacleConfig",
    "PlantConfig",
    "ProbeSettings",
    "RobotConfig",
    "Scenario",
    "ScenarioError",
    "check_output_dir",
    "format_validation_error",
    "list_scenarios",
    "load_scenario",
    "parse_fault_spec",
    "scenario_from_dict",
    "scenario_text",
    "with_overrides",
]
