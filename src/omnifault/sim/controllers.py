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

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from time import perf_counter
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.control import NMPCSettings, StepInfo, WaypointReference
from omnifault.estimation import DetectorOutput, FaultDetector, ObstacleTracker
from omnifault.model import Obstacle, ObstacleForecast, fault_vectors, step_exact
from omnifault.sim.mission import Mission

FloatArray = NDArray[np.float64]

FaultModel = Literal["estimated", "true", "healthy"]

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
    obstacle_forecast : ObstacleForecast or None
        Where the controller predicted the moving obstacles over its horizon (None without
        moving obstacles).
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
    obstacle_forecast: ObstacleForecast | None = None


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


class Planner(Protocol):
    """Computes a wheel command from a pose estimate: :class:`omnifault.control.NMPC`, or
    another solver of the same problem (benchmarks). For missions with moving obstacles it
    also needs ``set_obstacle_forecast(forecast)`` (called before each ``make_step``)."""

    settings: NMPCSettings

    def reset(self) -> None: ...

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None: ...

    def make_step(
        self, x: ArrayLike, ref: ArrayLike, gamma: ArrayLike, offset: ArrayLike | None = None
    ) -> tuple[FloatArray, StepInfo]: ...


def make_obstacle_tracker(mission: Mission, settings: NMPCSettings) -> ObstacleTracker | None:
    """The tracker of the mission's moving obstacles (None without any): the sensor noise of
    the mission, the motion model of the controller settings."""
    moving = mission.moving_obstacles
    if not moving:
        return None
    return ObstacleTracker(
        [o.radius for o in moving], mission.dt, mission.obstacle_std,
        settings.obstacle_accel_noise,
    )


def make_detector(mission: Mission) -> FaultDetector:
    """The mission's fault detector (the estimator settings and noise model of the mission)."""
    return FaultDetector(
        mission.params, mission.dt, mission.estimator,
        pose_std=mission.pose_std, wheel_std=mission.wheel_std,
    )


class NMPCController:
    """Detector -> fault model -> waypoint reference -> planner (the paper's system).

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
        self._detector: FaultDetector | None = None
        self._mission: Mission | None = None
        self._ref: WaypointReference | None = None

    # ---------------------------------------------------------------- protocol properties
    @property
    def hypotheses(self) -> tuple[str, ...]:
        return () if self._detector is None else self._hypotheses

    @property
    def detector(self) -> FaultDetector | None:
        return self._detector

    @property
    def scores_detection(self) -> bool:
        return self.fault_model != "true" and self._detector is not None

    @property
    def waypoints_reached(self) -> int:
        return 0 if self._ref is None else int(self._ref.reached)

    @property
    def reference(self) -> WaypointReference:
        if self._ref is None:
            raise RuntimeError("reset() the controller with a mission first")
        return self._ref

    # ---------------------------------------------------------------- loop
    def reset(self, mission: Mission, z0: FloatArray | None) -> None:
        self._mission = mission
        n = mission.n_wheels
        if self.use_estimator:
            self._detector = make_detector(mission)
            self._detector.reset(z0 if z0 is not None else mission.start)
            # slot j keeps the meaning "wheel j failed" all mission long (after a decision:
            # failed in addition to the decided wheel), so the initial labels name the columns
            self._hypotheses = self._detector.hypotheses
        else:
            self._detector = None
            self._hypotheses = ()
        self._x_meas = np.array(z0 if z0 is not None else mission.start, dtype=float)
        self.planner.reset()
        self.planner.set_obstacles(list(mission.static_obstacles))
        self._obstacle_tracker = make_obstacle_tracker(mission, self.planner.settings)
        self._obstacle_z: FloatArray | None = None
        if self._obstacle_tracker is not None and not hasattr(
            self.planner, "set_obstacle_forecast"
        ):
            raise ValueError(
                f"the mission has moving obstacles but the planner {type(self.planner).__name__} "
                "takes no obstacle forecast (set_obstacle_forecast)"
            )
        self._ref = WaypointReference(
            mission.waypoints, mission.start, self.planner.settings, tolerance=mission.tolerance
        )
        # commands sent over the last latency + 1 periods, oldest first: the oldest is the one
        # that took the robot to the pose measured now, the others are predicted forward
        self._sent: deque[FloatArray] = deque(
            [np.zeros(n)] * (mission.latency_steps + 1), maxlen=mission.latency_steps + 1
        )
        self._started = False
        self._ones = np.ones(n)
        self._zeros = np.zeros(n)
        self._no_probs = np.zeros(0)

    def _estimate(self, z: FloatArray | None) -> tuple[FloatArray, DetectorOutput | None]:
        det = self._detector
        if det is None:
            if z is not None and np.all(np.isfinite(z)):
                self._x_meas = np.asarray(z, dtype=float)
            return self._x_meas, None
        out = det.step(self._sent[0], z) if self._started else det.output()
        return np.asarray(out.x_hat, dtype=float), out

    def _ahead(self, x: FloatArray, gamma: FloatArray, offset: FloatArray) -> FloatArray:
        """The pose now, from the (late) estimate and the commands sent since."""
        for u in list(self._sent)[1:]:
            x = step_exact(self.mission.params, x, u, self.mission.dt, gamma, offset)
        return x

    def _fault(self, t: float, out: DetectorOutput | None) -> tuple[FloatArray, FloatArray, bool]:
        """``(gamma, offset, uncontrollable)`` of the planner's model at time ``t``."""
        if self.fault_model == "estimated":
            assert out is not None
            return out.gamma_hat, out.offset_hat, out.status == UNCONTROLLABLE
        if self.fault_model == "true":
            faults = self.mission.faults
            gamma, offset = fault_vectors(faults.active(t), self.mission.n_wheels)
            # as the NMPC and the detector: two or more failed wheels cannot be steered
            return gamma, offset, len(faults.failed_wheels(t)) >= 2
        return self._ones, self._zeros, False

    @property
    def mission(self) -> Mission:
        if self._mission is None:
            raise RuntimeError("reset() the controller with a mission first")
        return self._mission

    def observe_obstacles(self, t: float, z: FloatArray) -> None:
        """The sensed centres ``(M, 2)`` of the moving obstacles at time ``t`` (the loop's
        obstacle sensor); filtered at the next :meth:`step`."""
        self._obstacle_z = np.asarray(z, dtype=float)

    def _track_obstacles(self) -> ObstacleForecast | None:
        """Once per step: the tracker takes the latest sample and the planner gets the
        forecast over its horizon."""
        trk = self._obstacle_tracker
        if trk is None:
            return None
        if self._obstacle_z is not None:
            trk.step(self._obstacle_z)
            self._obstacle_z = None
        settings = self.planner.settings
        forecast = trk.forecast(settings.horizon, settings.obstacle_prediction)
        self.planner.set_obstacle_forecast(forecast)  # type: ignore[attr-defined]
        return forecast

    def step(self, t: float, z: FloatArray | None, plan: bool = True) -> ControlStep:
        ref = self.reference
        x_hat, out = self._estimate(z)
        self._started = True
        gamma, offset, uncontrollable = self._fault(t, out)
        if self.mission.latency_steps:
            x_hat = self._ahead(x_hat, gamma, offset)
        r = ref.update(x_hat)
        if out is None:
            probs, mode, kind = self._no_probs, 0, ""
        else:
            probs = out.probabilities
            mode = -1 if out.status == UNCONTROLLABLE else out.decided_mode
            kind = out.kind or ""
        common: dict[str, Any] = dict(
            x_hat=x_hat, gamma=gamma, probabilities=probs, decided_mode=mode, kind=kind,
            waypoint_index=ref.index,
        )
        done = ref.done
        if not plan or (done and self.mission.stop_at_goal):
            return ControlStep(u=self._zeros, status=DONE, solve_ms=0.0, done=done, **common)
        if uncontrollable:
            # the robot is stopped and stays stopped: the mission cannot go on
            self._sent.append(self._zeros)
            pred = np.repeat(x_hat[None], self.planner.settings.horizon + 1, 0)
            return ControlStep(u=self._zeros, status=UNCONTROLLABLE, solve_ms=0.0,
                               predicted=pred, stop=True, done=done, **common)  # fmt: skip
        forecast = self._track_obstacles()
        t0 = perf_counter()
        u, info = self.planner.make_step(x_hat, r, gamma, offset)
        solve_ms = (perf_counter() - t0) * 1e3
        u = np.asarray(u, dtype=float)
        self._sent.append(u)
        ref_next = info.reference[1] if info.reference.shape[0] > 1 else None
        return ControlStep(u=u, status=info.status, solve_ms=solve_ms, predicted=info.predicted,
                           reference=ref_next, done=done,
                           obstacles_considered=info.obstacles_considered,
                           obstacles_dropped=info.obstacles_dropped,
                           obstacle_forecast=forecast, **common)  # fmt: skip
