"""The robot-side stack as one object: pose in, wheel speeds out.

A :class:`Navigator` runs, every time it is called, what a robot's control node runs: the fault
detector (bank of EKFs) on the newest pose, the fault model it implies, the waypoint reference
and the planner (the fault-aware NMPC), and hands back the wheel speeds to send. The simulator's
controllers are Navigators (:class:`omnifault.sim.NMPCController` wraps one), so what runs in a
campaign is what runs on the robot.

What a robot has and a simulation hides:

* **Irregular sample times.** ``step(t, pose)`` takes the robot's clock: the detector predicts
  over the real elapsed time since the previous call (the planner's horizon keeps its compiled
  step).
* **Missing or late measurements.** ``pose=None`` (or non-finite) predicts without an update;
  a jump in ``t`` is predicted over. A sensor latency of ``latency_steps`` periods is predicted
  forward with the commands sent since.
* **A compute deadline.** ``step(..., deadline_s=...)``: a solve that takes longer is not
  used; the shifted previous plan is sent instead and the miss is counted.
* **A watchdog.** No measurement for longer than ``settings.watchdog_s``: the wheels ramp down
  to a stop (at the robot's acceleration limit, or ``settings.stop_decel``) and the status is
  ``stopped`` until measurements come back.
* **Changes between steps.** ``set_obstacles`` and ``set_goal``.

With ``settings.probing == "auto"`` (the default) a wheel the plan leaves the detector blind to
is probed: a small zero-mean square wave on it is added to the planned command
(:mod:`omnifault.runtime.mission_probe`, bounds in ``settings.mission_probe``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from time import perf_counter
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.config.runtime import NavigatorSettings
from omnifault.control import NMPC, NMPCSettings, StepInfo, WaypointReference
from omnifault.estimation import (
    DetectorOutput,
    DetectorSettings,
    FaultDecision,
    FaultDetector,
    ObstacleTracker,
)
from omnifault.estimation.blindness import detector_alternatives, detector_forecast
from omnifault.model import (
    FaultSchedule,
    Obstacle,
    ObstacleForecast,
    RobotParams,
    controllable,
    failed_wheel_mix,
    fault_sets,
    fault_vectors,
    step_exact,
)
from omnifault.model.validation import check_pose, measurement_or_none
from omnifault.runtime.mission_probe import MissionProber, ProbingRecord
from omnifault.runtime.self_test import RobotIO, SelfTestReport, run_self_test

FloatArray = NDArray[np.float64]

FaultModel = Literal["estimated", "true", "healthy"]

#: ``Command.status`` values.
STATUSES = ("ok", "degraded", "stopped", "uncontrollable", "done")


class Planner(Protocol):
    """Computes a wheel command from a pose estimate: :class:`omnifault.control.NMPC`, or
    another solver of the same problem (benchmarks). For moving obstacles it also needs
    ``set_obstacle_forecast(forecast)`` (called before each ``make_step``)."""

    settings: NMPCSettings

    def reset(self) -> None: ...

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None: ...

    def make_step(
        self, x: ArrayLike, ref: ArrayLike, gamma: ArrayLike, offset: ArrayLike | None = None,
        *, free: Sequence[int] = (),
    ) -> tuple[FloatArray, StepInfo]: ...


@dataclass(frozen=True)
class Command:
    """What to send to the motors now.

    Attributes
    ----------
    wheel_speeds : (n,) array
        Wheel speeds [rad/s], held until the next step.
    done : bool
        Every waypoint was reached.
    status : str
        ``ok`` (healthy model), ``degraded`` (driving on a decided fault's model), ``stopped``
        (watchdog: no measurement for too long), ``uncontrollable`` (stopped for good: too many
        failed wheels), ``done``.
    decision : FaultDecision or None
        The decided fault in force (``.wheel`` 1-based, ``.kind``, ``.time_s``, ``.gamma``).
    solver_status : str
        The planner's status this step (``converged``, ``fallback``, ...; ``none`` without a
        solve).
    solve_ms : float
        Wall time of the planner [ms].
    deadline_missed : bool
        The solve took longer than the deadline: the shifted previous plan was sent.
    """

    wheel_speeds: FloatArray
    done: bool
    status: str
    decision: FaultDecision | None
    solver_status: str = "none"
    solve_ms: float = 0.0
    deadline_missed: bool = False


@dataclass(frozen=True)
class NavigatorState:
    """Everything a navigator knows after a step (for logs, plots and a live view).

    ``estimate`` is the pose the command was computed from (predicted forward over a sensor
    latency); ``covariance`` that of the detector's decided filter (None without a detector);
    ``probabilities`` follow ``hypotheses``; ``plan`` is the predicted horizon (N+1, 3),
    ``planned`` the planned commands (N, n), ``reference`` the tracked reference (N+1, 3) - each
    None before the first solve. ``blind`` names the wheels whose failure the plan would not
    show within ``settings.blind_window_s`` (:mod:`omnifault.estimation.blindness`);
    ``probing`` says a mission probe was added to this step's command
    (:mod:`omnifault.runtime.mission_probe`).
    """

    t: float
    estimate: FloatArray
    covariance: FloatArray | None
    gamma: FloatArray
    offset: FloatArray
    probabilities: FloatArray
    hypotheses: tuple[str, ...]
    decided_mode: int
    kind: str
    detector_status: str
    decision: FaultDecision | None
    waypoint_index: int
    waypoints_reached: int
    plan: FloatArray | None = None
    planned: FloatArray | None = None
    reference: FloatArray | None = None
    info: StepInfo | None = None
    obstacle_forecast: ObstacleForecast | None = None
    deadline_misses: int = 0
    watchdog_stops: int = 0
    blind: tuple[str, ...] = ()
    probing: bool = False


@dataclass
class _Clock:
    """When the navigator last ran and last saw a pose."""

    last_t: float | None = None
    last_pose_t: float | None = None
    started: bool = False
    stopped: bool = False


@dataclass
class _Plan:
    """The last applied plan, for a deadline miss (the shifted plan) and the state."""

    commands: FloatArray | None = None
    position: int = 0
    info: StepInfo | None = None
    counts: dict[str, int] = field(default_factory=lambda: {"deadline": 0, "watchdog": 0})


class Navigator:
    """Fault detector -> fault model -> waypoint reference -> planner, step by step.

    Parameters
    ----------
    params : RobotParams
        The robot's model (geometry, wheel speed and acceleration limits).
    waypoints : array_like, shape (W, 2) or (W, 3)
        Waypoints [m] (and headings [rad]).
    obstacles : sequence of Obstacle
        Known obstacles (``set_obstacles`` changes them).
    start : array_like, shape (3,), optional
        Start pose (default: the first measured pose).
    nmpc, estimator : NMPCSettings, DetectorSettings, optional
        Controller and detector settings (defaults).
    settings : NavigatorSettings, optional
        Watchdog, stop deceleration, compute deadline.
    dt : float, optional
        Nominal period [s] (default ``nmpc.dt``); the detector's model and the NMPC's horizon.
    pose_std, wheel_std
        Sensor noise model of the detector [m, m, rad] and [rad/s].
    footprint_radius, tolerance : float
        Robot outline [m] and waypoint radius [m].
    latency_steps : int
        Poses arrive this many periods late (predicted forward).
    planner : Planner, optional
        The NMPC by default (compiled for ``params`` and ``nmpc``).
    fault_model : {"estimated", "true", "healthy"}
        The planner's fault model: the detector's estimate (the robot's only choice), or, in a
        simulation, the true faults (``true_faults``) or the healthy model.
    use_estimator : bool
        Run the detector (default). ``False`` plans from the raw measurement.
    hold_at_goal : bool
        After the last waypoint keep controlling the pose there (default: zero wheel speeds).
    obstacle_std : float
        Noise of the sensed centres of moving obstacles [m] (their tracker's measurement model;
        :meth:`observe_obstacles` hands them in).

    Examples
    --------
    >>> nav = Navigator(RobotParams(), [[1.0, 0.0]])               # doctest: +SKIP
    >>> cmd = nav.step(0.0, [0.0, 0.0, 0.0])                        # doctest: +SKIP
    >>> cmd.wheel_speeds.shape, cmd.status                          # doctest: +SKIP
    ((3,), 'ok')
    """

    def __init__(
        self,
        params: RobotParams,
        waypoints: ArrayLike,
        obstacles: Sequence[Obstacle] = (),
        *,
        start: ArrayLike | None = None,
        nmpc: NMPCSettings | None = None,
        estimator: DetectorSettings | None = None,
        settings: NavigatorSettings | None = None,
        dt: float | None = None,
        pose_std: Sequence[float] = (0.01, 0.01, 0.01),
        wheel_std: float = 0.05,
        footprint_radius: float = 0.25,
        tolerance: float = 0.10,
        latency_steps: int = 0,
        planner: Planner | None = None,
        fault_model: FaultModel = "estimated",
        true_faults: FaultSchedule | None = None,
        use_estimator: bool = True,
        hold_at_goal: bool = False,
        obstacle_std: float = 0.05,
    ) -> None:
        if fault_model not in ("estimated", "true", "healthy"):
            raise ValueError(
                f"fault_model must be 'estimated', 'true' or 'healthy', got {fault_model!r}"
            )
        if fault_model == "estimated" and not use_estimator:
            raise ValueError("fault_model 'estimated' needs the estimator")
        if fault_model == "true" and true_faults is None:
            raise ValueError("fault_model 'true' needs true_faults (a FaultSchedule)")
        if isinstance(latency_steps, bool) or not isinstance(latency_steps, int) or not (
            0 <= latency_steps <= 100
        ):
            raise ValueError(f"latency_steps must be an integer in 0..100, got {latency_steps!r}")
        self.params = params
        self.settings = settings if settings is not None else NavigatorSettings()
        self.planner: Planner = (
            planner if planner is not None
            else NMPC(params, nmpc or NMPCSettings(), footprint_radius=footprint_radius)
        )  # fmt: skip
        self.dt = float(dt) if dt is not None else self.planner.settings.dt
        self.fault_model: FaultModel = fault_model
        self.true_faults = true_faults if true_faults is not None else FaultSchedule(
            n_wheels=params.n_wheels)
        self.latency_steps = latency_steps
        self.hold_at_goal = hold_at_goal
        self.tolerance = tolerance
        self.footprint_radius = footprint_radius
        self.obstacle_std = obstacle_std
        self._obstacle_z: FloatArray | None = None
        self._tracker: ObstacleTracker | None = None
        self._waypoints = np.asarray(waypoints, dtype=float)
        self._obstacles = list(obstacles)
        self._start = None if start is None else check_pose("start", start)
        self._detector = (
            FaultDetector(params, self.dt, estimator, pose_std=pose_std, wheel_std=wheel_std)
            if use_estimator else None
        )  # fmt: skip
        self._prober = MissionProber(params, self.dt, self.settings.mission_probe)
        n = params.n_wheels
        self._ones, self._zeros, self._no_probs = np.ones(n), np.zeros(n), np.zeros(0)
        self._ref: WaypointReference | None = None
        self.reset(self._start)

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_scenario(cls, scenario: object, **kwargs: object) -> Navigator:
        """A navigator for a validated :class:`omnifault.config.Scenario` (its robot, mission,
        controller and estimator settings and sensor noise model); keyword arguments override
        the constructor's."""
        from omnifault.config import Scenario

        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        sc = scenario
        est = sc.estimator
        args: dict[str, object] = dict(
            start=sc.start, nmpc=sc.controller, estimator=est, dt=sc.dt,
            pose_std=est.pose_std if est.pose_std is not None else sc.noise.pose_std,
            wheel_std=est.wheel_std if est.wheel_std is not None else sc.noise.wheel_std,
            footprint_radius=sc.robot.footprint_radius, tolerance=sc.waypoint_tolerance,
            latency_steps=sc.noise.latency_steps, true_faults=sc.fault_schedule(),
            obstacle_std=sc.noise.obstacle_std,
        )  # fmt: skip
        args.update(kwargs)
        return cls(sc.robot_params(), sc.waypoints, sc.obstacle_list(), **args)  # type: ignore[arg-type]

    # ---------------------------------------------------------------- configuration
    @property
    def detector(self) -> FaultDetector | None:
        return self._detector

    @property
    def hypotheses(self) -> tuple[str, ...]:
        """Labels of ``state().probabilities`` as of the last reset (fixed for a mission)."""
        return self._hypotheses

    @property
    def reference(self) -> WaypointReference:
        assert self._ref is not None
        return self._ref

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Replace the obstacles (taken by the planner at once, no rebuild). Moving ones are
        tracked from the centres :meth:`observe_obstacles` hands in, in this order."""
        obs = list(obstacles)
        for i, o in enumerate(obs):
            if not isinstance(o, Obstacle):
                raise ValueError(f"obstacles[{i}] must be an Obstacle, got {type(o).__name__}")
        self._obstacles = obs
        self._use_obstacles()

    def observe_obstacles(self, t: float, centres: ArrayLike) -> None:
        """Sensed centres ``(M, 2)`` [m] of the moving obstacles at time ``t`` (in the order
        they were given); the tracker takes them at the next :meth:`step`."""
        self._obstacle_z = np.asarray(centres, dtype=float)

    def _use_obstacles(self) -> None:
        static = [o for o in self._obstacles if not o.moving]
        moving = [o for o in self._obstacles if o.moving]
        self.planner.set_obstacles(static)
        self._obstacle_z = None
        self._tracker = None
        if moving:
            if not hasattr(self.planner, "set_obstacle_forecast"):
                raise ValueError(
                    f"there are moving obstacles but the planner {type(self.planner).__name__} "
                    "takes no obstacle forecast (set_obstacle_forecast)"
                )
            s = self.planner.settings
            self._tracker = ObstacleTracker(
                [o.radius for o in moving], self.dt, self.obstacle_std, s.obstacle_accel_noise
            )

    def _track_obstacles(self) -> ObstacleForecast | None:
        """Once per solve: the tracker takes the latest sample and the planner gets the
        forecast over its horizon."""
        trk = self._tracker
        if trk is None:
            return None
        if self._obstacle_z is not None:
            trk.step(self._obstacle_z)
            self._obstacle_z = None
        s = self.planner.settings
        forecast = trk.forecast(s.horizon, s.obstacle_prediction)
        self.planner.set_obstacle_forecast(forecast)  # type: ignore[attr-defined]
        return forecast

    def set_goal(self, waypoints: ArrayLike, tolerance: float | None = None) -> None:
        """New waypoints, followed from the current estimate."""
        self._waypoints = np.asarray(waypoints, dtype=float)
        if tolerance is not None:
            self.tolerance = tolerance
        self._ref = WaypointReference(
            self._waypoints, self._x, self.planner.settings, tolerance=self.tolerance
        )

    def reset(self, pose: ArrayLike | None = None, t: float | None = None) -> None:
        """Start a new mission at ``pose`` (default: the start pose, else the first pose a step
        brings) and optionally time ``t``."""
        z = measurement_or_none(pose)
        x0 = z if z is not None else (self._start if self._start is not None else None)
        self._x = np.zeros(3) if x0 is None else np.array(x0, dtype=float)
        self._x_meas = self._x.copy()
        self._have_pose = x0 is not None
        self._free: tuple[int, ...] = ()
        self._case: str = "none"
        self._case_since: float | None = None
        if self._detector is not None:
            self._detector.reset(self._x)
            self._hypotheses = self._detector.hypotheses
        else:
            self._hypotheses = ()
        self.planner.reset()
        self._use_obstacles()
        start = self._start if self._start is not None else self._x
        self._ref = WaypointReference(
            self._waypoints, start, self.planner.settings, tolerance=self.tolerance
        )
        d = self.latency_steps
        # commands sent over the last latency + 1 periods, oldest first: the oldest took the
        # robot to the pose measured now, the others are predicted forward
        self._sent: deque[FloatArray] = deque([self._zeros] * (d + 1), maxlen=d + 1)
        # whether each of them carried a probe (the detector's allowance for it, :mod:`.lag`)
        self._sent_probing: deque[bool] = deque([False] * (d + 1), maxlen=d + 1)
        self._clock = _Clock(last_t=t, last_pose_t=t if self._have_pose else None)
        self._plan = _Plan()
        self._blind: tuple[str, ...] = ()
        self._blind_k = 0
        self._blind_s = {f"wheel {j}": 0.0 for j in range(1, self.params.n_wheels + 1)}
        self._prober.reset()
        self._probing = False
        self._forecast: ObstacleForecast | None = None
        self._out: DetectorOutput | None = None
        self._state: NavigatorState | None = None

    # ---------------------------------------------------------------- stepping
    def step(
        self, t: float, pose: ArrayLike | None, deadline_s: float | None = None, *,
        plan: bool = True,
    ) -> Command:
        """Estimate from ``pose`` (measured at ``t``, or None) and return the wheel command.

        Parameters
        ----------
        t : float
            Time [s] on the robot's monotonic clock.
        pose : array_like (3,) or None
            Measured pose ``[x, y, phi]``; None or non-finite when no measurement arrived.
        deadline_s : float, optional
            Compute budget of this step [s] (default ``settings.deadline_s``).
        plan : bool
            ``False`` only estimates (no solve; the command is zero).
        """
        elapsed = self._advance_clock(t)
        z = measurement_or_none(pose)
        x_est, out = self._estimate(z, elapsed)
        gamma, offset, uncontrollable = self._fault(t, out)
        self._note_case(t, gamma, offset, uncontrollable)
        x_hat = self._ahead(x_est, gamma, offset, failed_wheel_mix(self.params, gamma, offset,
                                                                   self._free))  # fmt: skip
        self._x = x_hat
        ref = self.reference
        r = ref.update(x_hat)
        done = ref.done
        u, solver_status, solve_ms, missed, info = self._zeros, "none", 0.0, False, None
        self._probing = False
        if z is not None:
            self._clock.last_pose_t = t
        watchdog = (
            self._clock.last_pose_t is None
            or t - self._clock.last_pose_t > self.settings.watchdog_s
        )
        if not plan or (done and not self.hold_at_goal):
            status = "done" if done else self._status(gamma, offset)
        elif uncontrollable:
            status, solver_status = "uncontrollable", "uncontrollable"
        elif watchdog and self._clock.started:
            u, status = self._ramp_down(elapsed), "stopped"
            if not self._clock.stopped:
                self._plan.counts["watchdog"] += 1
            self._clock.stopped = True
        else:
            self._clock.stopped = False
            u, solver_status, solve_ms, missed, info = self._solve(x_hat, r, gamma, offset,
                                                                   deadline_s)  # fmt: skip
            if out is not None and self.fault_model == "estimated" and out.probe.size:
                # the detector's probe on a wheel the model says does not drive: it shows whether
                # the wheel turns again (a locked, stuck or free wheel ignores it); else the
                # mission probe on a wheel the plan leaves unseen; the motors' limits hold for
                # both
                planned = u
                u = self._limited(u + out.probe + self._mission_probe(t, x_hat, out, missed,
                                                                      done))  # fmt: skip
                if self._probing:
                    self._prober.sent(planned, u)
                    self._prober.end_if_shown(t, self._detector)  # type: ignore[arg-type]
            status = "done" if done else self._status(gamma, offset)
        self._clock.started = True
        if plan and not (done and not self.hold_at_goal):
            self._watch_blindness(info)
        self._sent.append(u)
        self._sent_probing.append(self._probing)
        decision = out.decision if out is not None else None
        self._state = self._make_state(t, x_hat, gamma, offset, out, info)
        return Command(wheel_speeds=u, done=done, status=status, decision=decision,
                       solver_status=solver_status, solve_ms=solve_ms,
                       deadline_missed=missed)  # fmt: skip

    def state(self) -> NavigatorState:
        """What the navigator knows after the last step."""
        if self._state is None:
            return self._make_state(
                self._clock.last_t or 0.0, self._x, self._ones, self._zeros,
                self._detector.output() if self._detector is not None else None, None,
            )
        return self._state

    # ---------------------------------------------------------------- parts of a step
    def _advance_clock(self, t: float) -> float:
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
            raise ValueError(f"t must be a finite time [s], got {t!r}")
        last = self._clock.last_t
        if last is not None and t < last:
            raise ValueError(f"t must not go back: got {t} s after {last} s")
        self._clock.last_t = float(t)
        return 0.0 if last is None else float(t) - last

    def _estimate(
        self, z: FloatArray | None, elapsed: float
    ) -> tuple[FloatArray, DetectorOutput | None]:
        det = self._detector
        if not self._have_pose and z is not None:
            # the first pose the robot reports is where the mission starts
            self.reset(z, self._clock.last_t)
        if det is None:
            if z is not None:
                self._x_meas = z
            return self._x_meas, None
        if not self._clock.started:
            self._out = det.output()
        else:
            # the robot's real elapsed time; an interval within 1e-9 s of the nominal one keeps
            # the nominal (a simulated loop's k * dt clock)
            h = elapsed if elapsed > 0 and abs(elapsed - self.dt) > 1e-9 else None
            self._out = det.step(self._sent[0], z, dt=h, probing=self._sent_probing[0])
        return np.asarray(self._out.x_hat, dtype=float), self._out

    def _fault(self, t: float, out: DetectorOutput | None) -> tuple[FloatArray, FloatArray, bool]:
        """``(gamma, offset, uncontrollable)`` of the planner's model at time ``t``; the
        free-spinning wheels of that model in ``self._free``."""
        if self.fault_model == "estimated":
            assert out is not None
            self._free = out.free_wheels
            return out.gamma_hat, out.offset_hat, out.status == "uncontrollable"
        if self.fault_model == "true":
            faults = self.true_faults
            active = faults.active(t)
            gamma, offset = fault_vectors(active, self.params.n_wheels)
            locked, free = fault_sets(active)
            self._free = free if self.params.n_wheels > 3 else ()
            # as the NMPC and the detector: the failed wheels (locked unless free) must leave
            # a controllable base (any two of three cannot be steered)
            failed = set(faults.failed_wheels(t)) - set(self._free)
            return gamma, offset, not _controllable(self.params, tuple(sorted(failed)), self._free)
        self._free = ()
        return self._ones, self._zeros, False

    def _ahead(
        self, x: FloatArray, gamma: FloatArray, offset: FloatArray, mix: FloatArray | None
    ) -> FloatArray:
        """The pose now, from the (late) estimate and the commands sent since."""
        for u in list(self._sent)[1:]:
            x = step_exact(self.params, x, u, self.dt, gamma, offset, mix)
        return x

    def _solve(
        self, x: FloatArray, r: FloatArray, gamma: FloatArray, offset: FloatArray,
        deadline_s: float | None,
    ) -> tuple[FloatArray, str, float, bool, StepInfo]:
        deadline = deadline_s if deadline_s is not None else self.settings.deadline_s
        self._forecast = self._track_obstacles()
        t0 = perf_counter()
        if self._free:  # a planner that knows no free-spinning wheel is still called as before
            u, info = self.planner.make_step(x, r, gamma, offset, free=self._free)
        else:
            u, info = self.planner.make_step(x, r, gamma, offset)
        solve_ms = (perf_counter() - t0) * 1e3
        u = np.asarray(u, dtype=float)
        p = self._plan
        if deadline is not None and solve_ms > deadline * 1e3:
            # too late to use: the command due now is the next one of the previous plan
            p.counts["deadline"] += 1
            p.position += 1
            if p.commands is not None and p.position < len(p.commands):
                u = p.commands[p.position].copy()
            else:
                u = self._ramp_down(self.dt)
            return u, info.status, solve_ms, True, info
        p.commands, p.position, p.info = info.planned, 0, info
        return u, info.status, solve_ms, False, info

    def _mission_probe(
        self, t: float, x: FloatArray, out: DetectorOutput, missed: bool, done: bool
    ) -> FloatArray:
        """The mission probe's extra command now (zeros when none): on the wheels the plan
        leaves the detector blind to, with ``settings.probing == "auto"``, no decision in force,
        the detector's own probe idle, a plan sent this step, the goal not reached and the
        obstacles far enough (:mod:`omnifault.runtime.mission_probe`)."""
        s = self.settings
        self._probing = False
        if s.probing == "off":
            return self._zeros
        blind = [int(lab.split()[1]) for lab in self._blind]
        allowed = (
            out.decision is None and not missed and not done and not np.any(out.probe != 0.0)
            and self._obstacle_gap(x) > s.mission_probe.clearance_excursions
            * s.mission_probe.max_displacement_m
        )  # fmt: skip
        extra = self._prober.extra(t, blind, allowed, x)
        if extra is None:
            return self._zeros
        self._probing = True
        return extra

    def _obstacle_gap(self, x: FloatArray) -> float:
        """Distance [m] from the robot at ``x`` to the nearest obstacle's boundary inflated by
        the footprint and the planner's obstacle margin (inf without obstacles); for a moving
        one the nearest the tracker's forecast brings it to ``x`` over its horizon (a mover
        closing in from behind stops probing before it is near: the wave widens the detector's
        allowance on every wheel, and an escape may need a fault decided at once)."""
        inflate = self.footprint_radius + self.planner.settings.obstacle_margin
        gaps = [math.hypot(x[0] - o.x, x[1] - o.y) - o.radius - inflate
                for o in self._obstacles if not o.moving]  # fmt: skip
        fc = self._forecast
        if fc is not None:
            c = fc.centres
            d = np.hypot(c[..., 0] - x[0], c[..., 1] - x[1]).min(axis=1)
            gaps.extend((d - fc.radii - inflate).tolist())
        elif any(o.moving for o in self._obstacles):
            return -math.inf  # moving obstacles not yet tracked: do not probe
        return min(gaps, default=math.inf)

    def _limited(self, u: FloatArray) -> FloatArray:
        """``u`` within the wheel-speed bound and, with an acceleration limit, within
        ``max_wheel_accel * dt`` of the last command sent."""
        umax = self.params.max_wheel_speed
        u = np.clip(u, -umax, umax)
        a = self.params.max_wheel_accel
        if a is not None:
            last = self._sent[-1]
            u = np.clip(u, last - a * self.dt, last + a * self.dt)
        return u

    def _ramp_down(self, elapsed: float) -> FloatArray:
        """The last command moved towards zero at the stop deceleration."""
        a = self.settings.stop_decel or self.params.max_wheel_accel or 50.0
        last = self._sent[-1]
        step = a * max(elapsed, 0.0)
        return np.sign(last) * np.maximum(np.abs(last) - step, 0.0)

    @staticmethod
    def _status(gamma: FloatArray, offset: FloatArray) -> str:
        degraded = bool((np.asarray(gamma) < 1.0).any() or (np.asarray(offset) != 0.0).any())
        return "degraded" if degraded else "ok"

    def _make_state(
        self, t: float, x: FloatArray, gamma: FloatArray, offset: FloatArray,
        out: DetectorOutput | None, info: StepInfo | None,
    ) -> NavigatorState:
        det = self._detector
        if out is None or det is None:
            probs, mode, kind, dstatus, cov = self._no_probs, 0, "", "none", None
        else:
            probs = out.probabilities
            mode = -1 if out.status == "uncontrollable" else out.decided_mode
            kind, dstatus = out.kind or "", str(out.status)
            cov = det.filter_state(out.decided_mode)[1][:3, :3]
        ref = self.reference
        return NavigatorState(
            t=t, estimate=x, covariance=cov, gamma=gamma, offset=offset, probabilities=probs,
            hypotheses=self._hypotheses, decided_mode=mode, kind=kind, detector_status=dstatus,
            decision=out.decision if out is not None else None, waypoint_index=ref.index,
            waypoints_reached=int(ref.reached),
            plan=None if info is None else info.predicted,
            planned=None if info is None else info.planned,
            reference=None if info is None else info.reference, info=info,
            obstacle_forecast=self._forecast if info is not None else None,
            deadline_misses=self._plan.counts["deadline"],
            watchdog_stops=self._plan.counts["watchdog"], blind=self._blind,
            probing=self._probing,
        )  # fmt: skip

    # ---------------------------------------------------------------- fault case
    @property
    def fault_case(self) -> str:
        """What the planner's model says now: ``none``, ``single`` (one failed wheel),
        ``double-controllable`` (two failed wheels that leave the base controllable: it drives
        on) or ``double-uncontrollable`` (it is stopped)."""
        return self._case

    @property
    def fault_case_since_s(self) -> float | None:
        """Time [s] from which :attr:`fault_case` holds (None before the first step)."""
        return self._case_since

    def _note_case(
        self, t: float, gamma: FloatArray, offset: FloatArray, uncontrollable: bool
    ) -> None:
        n = int(np.count_nonzero((gamma != 1.0) | (offset != 0.0)))
        if uncontrollable:
            case = "double-uncontrollable"
        else:
            case = ("none", "single")[n] if n < 2 else "double-controllable"
        if case != self._case or self._case_since is None:
            self._case, self._case_since = case, t

    # ---------------------------------------------------------------- blindness, self-test
    @property
    def blind_s(self) -> dict[str, float]:
        """Seconds of the mission so far during which each wheel's failure was out of sight:
        the plan would not have shown it within ``settings.blind_window_s``."""
        return {k: round(v, 6) for k, v in self._blind_s.items()}

    @property
    def probing(self) -> ProbingRecord:
        """What mission probing did so far: time spent probing, spells, and the largest
        open-loop excursion of the extra commands as sent (:mod:`.mission_probe`)."""
        r = self._prober.record
        return ProbingRecord(round(r.probing_s, 6), r.spells, r.excursion_m, r.heading_rad)

    def _watch_blindness(self, info: StepInfo | None) -> None:
        """Which wheels the plan leaves the detector blind to (:mod:`.blindness`), forecast
        every ``settings.blind_every`` periods from the plan's commands and poses over the
        window (no plan: the robot stops, blind to every wheel), and their blind time."""
        det = self._detector
        if det is None:
            return
        s = self.settings
        if info is None:
            self._blind = tuple(f"wheel {j}" for j in detector_alternatives(det)[2])
        elif self._blind_k % s.blind_every == 0:
            m = max(1, math.ceil(s.blind_window_s / self.dt - 1e-9))
            fc = detector_forecast(det, info.planned[:m], info.predicted[:m], self._sent[-1])
            self._blind = tuple(lab for lab, b in zip(fc.labels, fc.blind(s.blind_window_s),
                                                      strict=True) if b)  # fmt: skip
        self._blind_k += 1
        for lab in self._blind:
            self._blind_s[lab] += self.dt

    def self_test(self, robot: RobotIO, pose: ArrayLike) -> SelfTestReport:
        """Run the probing self-test in place (:mod:`omnifault.runtime.self_test`) through
        ``robot`` (sends a command for one period, returns the pose measured then) from the
        measured ``pose``, with this navigator's detector and ``settings.probe``; the
        navigator is then reset at the last pose for the mission (the detector starts afresh)."""
        det = self._detector
        if det is None:
            raise ValueError("the self-test needs the estimator (use_estimator=True)")
        last: list[ArrayLike | None] = [pose]

        def io(u: FloatArray) -> ArrayLike | None:
            last[0] = robot(u)
            return last[0]

        report = run_self_test(det, io, pose, self.settings.probe)
        z = measurement_or_none(last[0])
        self.reset(z if z is not None else pose)
        return report


@lru_cache(maxsize=256)
def _controllable(params: RobotParams, locked: tuple[int, ...], free: tuple[int, ...]) -> bool:
    return controllable(params, locked, free)
