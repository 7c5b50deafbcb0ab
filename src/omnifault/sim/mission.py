"""A mission as the closed loop and the controllers see it, built once from a scenario."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from omnifault.config import NavigatorSettings, Scenario
from omnifault.control import NMPCSettings
from omnifault.estimation import DetectorSettings
from omnifault.model import FaultSchedule, Obstacle, RobotParams

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Mission:
    """Everything about one mission that does not change while it runs.

    Attributes
    ----------
    name : str
        Scenario name.
    params : RobotParams
        The controller's and the estimator's model of the robot (the plant may differ).
    dt : float
        Control and sensing period [s].
    steps : int
        Number of control steps ``K = ceil(duration / dt)``.
    start : (3,) array
        Start pose ``[x, y, phi]`` [m, m, rad].
    waypoints : (W, 2) or (W, 3) array
        Waypoints as given (``[x, y]`` or ``[x, y, phi]``).
    tolerance : float
        Waypoint radius [m].
    obstacles : tuple of Obstacle
        Circular obstacles, static (on the robot's map) and moving (their true motion: the
        robot senses them, see ``static_obstacles`` and ``moving_obstacles``).
    footprint_radius : float
        Radius of the robot's outline [m].
    faults : FaultSchedule
        The true faults; only the plant, the metrics and the oracle controller look at them.
    nmpc : NMPCSettings
        Controller settings (its ``dt`` is the mission's).
    estimator : DetectorSettings
        Detector settings.
    pose_std, wheel_std
        Noise model handed to the detector: the estimator's own when set, else the scenario's
        sensor noise [m, m, rad] and [rad/s].
    navigator : NavigatorSettings
        Watchdog, stop deceleration and compute deadline of the controller's navigator.
    latency_steps : int
        Pose measurements arrive this many control periods late; the controller knows it and
        predicts the pose forward over the commands sent since.
    obstacle_std : float
        Noise of each sensed position of a moving obstacle [m] (per axis).
    stop_at_goal : bool
        End the mission when the last waypoint is reached (``False``: hold there until
        ``steps`` have run, as a fixed-length benchmark needs).
    """

    name: str
    params: RobotParams
    dt: float
    steps: int
    start: FloatArray
    waypoints: FloatArray
    tolerance: float = 0.10
    obstacles: tuple[Obstacle, ...] = ()
    footprint_radius: float = 0.25
    faults: FaultSchedule = field(default_factory=FaultSchedule)
    nmpc: NMPCSettings = field(default_factory=NMPCSettings)
    estimator: DetectorSettings = field(default_factory=DetectorSettings)
    pose_std: tuple[float, float, float] = (0.01, 0.01, 0.01)
    wheel_std: float = 0.05
    navigator: NavigatorSettings = field(default_factory=NavigatorSettings)
    latency_steps: int = 0
    stop_at_goal: bool = True
    obstacle_std: float = 0.05

    @classmethod
    def from_scenario(cls, sc: Scenario, stop_at_goal: bool = True) -> Mission:
        """The mission of a validated scenario."""
        est = sc.estimator
        pose_std = est.pose_std if est.pose_std is not None else sc.noise.pose_std
        return cls(
            name=sc.name,
            params=sc.robot_params(),
            dt=sc.dt,
            steps=int(math.ceil(sc.duration / sc.dt - 1e-9)),
            start=np.asarray(sc.start, dtype=float),
            waypoints=np.asarray(sc.waypoints, dtype=float),
            tolerance=sc.waypoint_tolerance,
            obstacles=tuple(sc.obstacle_list()),
            footprint_radius=sc.robot.footprint_radius,
            faults=sc.fault_schedule(),
            nmpc=sc.controller,
            estimator=est,
            pose_std=(float(pose_std[0]), float(pose_std[1]), float(pose_std[2])),
            wheel_std=est.wheel_std if est.wheel_std is not None else sc.noise.wheel_std,
            navigator=sc.navigator,
            latency_steps=sc.noise.latency_steps,
            stop_at_goal=stop_at_goal,
            obstacle_std=sc.noise.obstacle_std,
        )

    @property
    def static_obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles that do not move (the robot's map)."""
        return tuple(o for o in self.obstacles if not o.moving)

    @property
    def moving_obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles that move (sensed and tracked by the robot), in scenario order."""
        return tuple(o for o in self.obstacles if o.moving)

    @property
    def n_wheels(self) -> int:
        return self.params.n_wheels

    @property
    def waypoint_xy(self) -> FloatArray:
        """Waypoint positions ``(W, 2)`` [m]."""
        return np.asarray(self.waypoints, dtype=float)[:, :2]

    @property
    def path(self) -> FloatArray:
        """The reference polyline start -> waypoints ``(W + 1, 2)`` [m]."""
        return np.vstack([self.start[:2], self.waypoint_xy])
