"""What drives the robot in the closed loop: the controller protocol and its NMPC implementation.

A :class:`Controller` is everything on the robot's side of the loop: it receives the pose
measurement of each control period and returns the wheel-speed command, with what it estimated
and planned on the way (:class:`ControlStep`). The simulator never looks inside: the three
variants of the paper's system, a benchmark's scripted commands or another solver are all
controllers.

The paper's system is :class:`NMPCController`: fault detector (bank of EKFs) -> fault model
-> waypoint reference -> planner (the NMPC, or anything with its ``make_step``). Its
``fault_model`` names the variant:

* ``"estimated"`` (``fault-aware``): the detector's estimated fault matrix and stuck offsets;
* ``"true"`` (``oracle``): the true fault from its onset;
* ``"healthy"`` (``unaware``): the healthy model whatever happens.

Every variant runs the detector, so false alarms are counted for all of them.

Moving obstacles: the loop hands each period's sensed obstacle positions to a controller that
has :meth:`~NMPCController.observe_obstacles` (:class:`ObstacleObserver`) before its
:meth:`~Controller.step`; :class:`NMPCController` filters them with its obstacle tracker
(:class:`omnifault.estimation.ObstacleTracker`) once per step and gives the planner the
forecast over its horizon (``set_obstacle_forecast``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from omnifault.control import WaypointReference
from omnifault.estimation import FaultDetector
from omnifault.model import ObstacleForecast
from omnifault.runtime import Navigator, Planner
from omnifault.runtime.navigator import FaultModel
from omnifault.sim.mission import Mission

FloatArray = NDArray[np.float64]

#: The built-in controllers of the paper's system: name -> fault model.
CONTROLLERS: dict[str, FaultModel] = {
    "fault-aware": "estimated",
    "oracle": "true",
    "unaware": "healthy",
}

#: ``ControlStep.status`` when the mission ended at this step (no command computed).
DONE = "done"
#: ``ControlStep.status`` when the robot was stopped because it cannot be steered.
UNCONTROLLABLE = "uncontrollable"


@dataclass(frozen=True)
class ControlStep:
    """What a controller did in one control period.

    Attributes
    ----------
    u : (n,) array
        Wheel-speed command [rad/s] held over the period.
    status : str
        The planner's status (``converged``, ``fallback``, ...), :data:`UNCONTROLLABLE` or
        :data:`DONE`; a scripted controller says ``scripted``.
    solve_ms : float
        Wall time of the planner's solve [ms] (0 when none ran).
    x_hat : (3,) array
        The pose the command was computed from [m, m, rad].
    gamma : (n,) array
        Fault matrix diagonal of the controller's model.
    probabilities : (H,) array
        Mode probabilities of the detector (empty without one).
    decided_mode : int
        0 healthy, ``j`` wheel ``j`` failed, -1 uncontrollable.
    kind : str
        Fault kind the detector holds for the decided wheel ("" while healthy).
    waypoint_index : int
        0-based index of the waypoint being tracked.
    predicted : (N+1, 3) array or None
        The planned horizon.
    reference : (3,) array or None
        The reference pose one step ahead (what the plan tracks next).
    done : bool
        Every waypoint was reached.
    stop : bool
        The mission cannot go on (the robot was stopped as uncontrollable).
    obstacles_considered, obstacles_dropped : int
        Obstacles the planner kept as constraints of this step, and those within its reach it
        had no room for.
    covariance : (3, 3) array or None
        Covariance of the detector's pose estimate (its decided filter) [m^2, m rad, rad^2];
        None without a detector. With a late sensor it is that of the late estimate.
    obstacle_forecast : ObstacleForecast or None
        Where the controller predicted the moving obstacles over its horizon (None without
        moving obstacles).
    probing : bool
        A mission probe was added to the command (:mod:`omnifault.runtime.mission_probe`).
    """

    u: FloatArray
    status: str
    solve_ms: float
    x_hat: FloatArray
    gamma: FloatArray
    probabilities: FloatArray
    decided_mode: int = 0
    kind: str = ""
    waypoint_index: int = 0
    predicted: FloatArray | None = None
    reference: FloatArray | None = None
    done: bool = False
    stop: bool = False
    obstacles_considered: int = 0
    obstacles_dropped: int = 0
    covariance: FloatArray | None = None
    obstacle_forecast: ObstacleForecast | None = None
    probing: bool = False


@runtime_checkable
class Controller(Protocol):
    """The robot's side of the closed loop.

    The loop calls :meth:`reset` once with the first measurement, then :meth:`step` at every
    control period ``t_k = k dt`` with the measurement taken at ``t_k`` (``None`` when it was
    lost); the command is held until ``t_{k+1}``. After the last period :meth:`step` is called
    once more with ``plan=False`` so the controller sees where the last command took the robot.
    """

    name: str

    def reset(self, mission: Mission, z0: FloatArray | None) -> None: ...

    def step(self, t: float, z: FloatArray | None, plan: bool = True) -> ControlStep: ...

    @property
    def hypotheses(self) -> tuple[str, ...]:
        """Labels of ``ControlStep.probabilities`` (fixed for the mission)."""
        ...

    @property
    def detector(self) -> FaultDetector | None:
        """The fault detector whose decisions the metrics score (None: nothing to score)."""
        ...

    @property
    def scores_detection(self) -> bool:
        """Whether detection delays mean anything for this controller (the oracle's do not:
        it stops driving the failed wheel at the onset, so the detector cannot see it)."""
        ...

    @property
    def waypoints_reached(self) -> int: ...


@runtime_checkable
class BlindnessWatch(Protocol):
    """A controller that counts how long its plan left each wheel's failure out of sight
    (``{"wheel 1": seconds, ...}``; :mod:`omnifault.estimation.blindness`)."""

    @property
    def blind_s(self) -> dict[str, float]: ...


@runtime_checkable
class MissionProbing(Protocol):
    """A controller that probes inside a mission (:mod:`omnifault.runtime.mission_probe`):
    time spent probing [s] and the largest excursion of its extra commands [m] and [deg]."""

    @property
    def probing_s(self) -> float: ...

    @property
    def probe_excursion_m(self) -> float: ...

    @property
    def probe_heading_deg(self) -> float: ...


@runtime_checkable
class ObstacleObserver(Protocol):
    """A controller that senses moving obstacles: the loop calls :meth:`observe_obstacles`
    in every control period before :meth:`Controller.step`, with the sensed centres of the
    mission's moving obstacles (``Mission.moving_obstacles`` order)."""

    def observe_obstacles(self, t: float, z: FloatArray) -> None: ...


class StepObserver(Protocol):
    """Watches a run as it happens (a live view, a log writer): called by the loop after each
    control period, with the true pose at its start, what the controller did and the wheel
    speeds the plant really turned at over it."""

    def on_start(self, mission: Mission, hypotheses: tuple[str, ...]) -> None: ...

    def on_step(
        self, k: int, t: float, q_true: FloatArray, step: ControlStep, omega_actual: FloatArray
    ) -> None: ...

    def on_end(self, status: str) -> None: ...


def make_detector(mission: Mission) -> FaultDetector:
    """The mission's fault detector (the estimator settings and noise model of the mission)."""
    return FaultDetector(
        mission.params, mission.dt, mission.estimator,
        pose_std=mission.pose_std, wheel_std=mission.wheel_std,
    )


class NMPCController:
    """The paper's system as a simulator controller: a :class:`omnifault.runtime.Navigator`
    (detector -> fault model -> waypoint reference -> planner) built for each mission.

    Parameters
    ----------
    name : str
        Name in the results (``fault-aware``, ``oracle``, ``unaware`` for the built-ins).
    planner : Planner
        The NMPC (compiled once; reused across missions) or a stand-in with its interface.
    fault_model : {"estimated", "true", "healthy"}
        Where the planner's fault matrix comes from (see the module docstring).
    estimator : bool
        Run the fault detector and plan from its pose estimate (default). ``False`` plans from
        the raw measurement (the last one when a sample is lost) and scores no detection:
        a solver benchmark with perfect state uses it with ``fault_model="true"``.
    """

    def __init__(
        self,
        name: str,
        planner: Planner,
        fault_model: FaultModel = "estimated",
        estimator: bool = True,
    ) -> None:
        if fault_model not in ("estimated", "true", "healthy"):
            raise ValueError(
                f"fault_model must be 'estimated', 'true' or 'healthy', got {fault_model!r}"
            )
        if fault_model == "estimated" and not estimator:
            raise ValueError("fault_model 'estimated' needs the estimator")
        self.name = name
        self.planner = planner
        self.fault_model: FaultModel = fault_model
        self.use_estimator = estimator
        self._nav: Navigator | None = None

    # ---------------------------------------------------------------- protocol properties
    @property
    def navigator(self) -> Navigator:
        if self._nav is None:
            raise RuntimeError("reset() the controller with a mission first")
        return self._nav

    @property
    def hypotheses(self) -> tuple[str, ...]:
        return self.navigator.hypotheses

    @property
    def detector(self) -> FaultDetector | None:
        return None if self._nav is None else self._nav.detector

    @property
    def scores_detection(self) -> bool:
        return self.fault_model != "true" and self.detector is not None

    @property
    def waypoints_reached(self) -> int:
        return 0 if self._nav is None else int(self._nav.reference.reached)

    @property
    def reference(self) -> WaypointReference:
        return self.navigator.reference

    @property
    def blind_s(self) -> dict[str, float]:
        """Seconds during which each wheel's failure was out of sight of the plan
        (:attr:`omnifault.runtime.Navigator.blind_s`)."""
        return {} if self._nav is None else self._nav.blind_s

    @property
    def probing_s(self) -> float:
        """Time spent probing inside the mission [s]
        (:attr:`omnifault.runtime.Navigator.probing`)."""
        return 0.0 if self._nav is None else self._nav.probing.probing_s

    @property
    def probe_excursion_m(self) -> float:
        """Largest open-loop displacement of the probe's extra commands over a spell [m]."""
        return 0.0 if self._nav is None else self._nav.probing.excursion_m

    @property
    def probe_heading_deg(self) -> float:
        """Largest open-loop heading change of the probe's extra commands over a spell [deg]."""
        return 0.0 if self._nav is None else math.degrees(self._nav.probing.heading_rad)

    @property
    def fault_case(self) -> str | None:
        """:attr:`omnifault.runtime.Navigator.fault_case` (None before a mission)."""
        return None if self._nav is None else self._nav.fault_case

    @property
    def fault_case_since_s(self) -> float | None:
        return None if self._nav is None else self._nav.fault_case_since_s

    # ---------------------------------------------------------------- loop
    def reset(self, mission: Mission, z0: FloatArray | None) -> None:
        self._nav = Navigator(
            mission.params, mission.waypoints, mission.obstacles, start=mission.start,
            estimator=mission.estimator, settings=mission.navigator, dt=mission.dt,
            pose_std=mission.pose_std, wheel_std=mission.wheel_std,
            footprint_radius=mission.footprint_radius, tolerance=mission.tolerance,
            latency_steps=mission.latency_steps, planner=self.planner,
            fault_model=self.fault_model, true_faults=mission.faults,
            use_estimator=self.use_estimator, hold_at_goal=not mission.stop_at_goal,
            obstacle_std=mission.obstacle_std,
        )  # fmt: skip
        self._nav.reset(z0 if z0 is not None else mission.start, t=0.0)
        self._horizon = self.planner.settings.horizon

    def observe_obstacles(self, t: float, z: FloatArray) -> None:
        """The sensed centres ``(M, 2)`` of the moving obstacles at time ``t`` (the loop's
        obstacle sensor); handed to the navigator's tracker."""
        self.navigator.observe_obstacles(t, z)

    def step(self, t: float, z: FloatArray | None, plan: bool = True) -> ControlStep:
        nav = self.navigator
        cmd = nav.step(t, z, plan=plan)
        st = nav.state()
        done = cmd.done
        common: dict[str, Any] = dict(
            x_hat=st.estimate, gamma=st.gamma, probabilities=st.probabilities,
            decided_mode=st.decided_mode, kind=st.kind, waypoint_index=st.waypoint_index,
            covariance=st.covariance, done=done,
        )
        if cmd.status == "done" and not nav.hold_at_goal or not plan:
            return ControlStep(u=cmd.wheel_speeds, status=DONE, solve_ms=0.0, **common)
        if cmd.status == UNCONTROLLABLE:
            # the robot is stopped and stays stopped: the mission cannot go on
            pred = np.repeat(st.estimate[None], self._horizon + 1, 0)
            return ControlStep(u=cmd.wheel_speeds, status=UNCONTROLLABLE, solve_ms=0.0,
                               predicted=pred, stop=True, **common)  # fmt: skip
        info = st.info
        if info is None:  # the watchdog stopped the robot: no solve
            return ControlStep(u=cmd.wheel_speeds, status=cmd.status, solve_ms=0.0, **common)
        ref_next = info.reference[1] if info.reference.shape[0] > 1 else None
        return ControlStep(
            u=cmd.wheel_speeds, status=cmd.solver_status, solve_ms=cmd.solve_ms,
            predicted=info.predicted, reference=ref_next,
            obstacles_considered=info.obstacles_considered,
            obstacles_dropped=info.obstacles_dropped, obstacle_forecast=st.obstacle_forecast,
            probing=st.probing,
            **common,
        )
