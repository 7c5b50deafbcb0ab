"""The closed loop: measure -> controller (estimate, decide, plan) -> plant -> log.

:class:`Simulator` is the package's only closed loop. It builds the NMPC (the expensive part)
once per robot geometry and controller settings and reuses it for every mission it runs, so a
campaign worker compiles one solver. What drives the robot is a
:class:`~omnifault.sim.controllers.Controller`: one of the built-in names of
:data:`~omnifault.sim.controllers.CONTROLLERS`, or any object with that protocol (a benchmark's
scripted commands, another solver).

Moving obstacles: the loop senses them once per period (:func:`make_obstacle_sensor`, a
random stream of its own) and hands the samples to a controller that takes them
(:func:`sense_obstacles`); the plant records its poses within each period and an
:class:`~omnifault.sim.encounters.EncounterMonitor` checks them against the obstacles' true
positions (clearance, contacts, which of them were unavoidable).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from omnifault.config import Scenario, ScenarioError, load_scenario, scenario_from_dict
from omnifault.control import NMPC, NMPCSettings
from omnifault.model import FaultKind, RobotParams, clearance, fault_vectors, min_clearance
from omnifault.runtime import SelfTestReport, run_self_test
from omnifault.sim.controllers import (
    CONTROLLERS,
    BlindnessWatch,
    Controller,
    MissionProbing,
    NMPCController,
    ObstacleObserver,
    StepObserver,
    make_detector,
)
from omnifault.sim.encounters import EncounterMonitor
from omnifault.sim.metrics import (
    DetectionMetrics,
    EncounterMetrics,
    FaultRecord,
    MissionMetrics,
    clearance_and_tracking,
    contact_episodes,
    detection_metrics,
    distance_to_polyline,
    rms,
    solver_metrics,
)
from omnifault.sim.mission import Mission
from omnifault.sim.obstacle_sensor import ObstacleSensor
from omnifault.sim.plant import KinematicPlant, PathSampling, Plant, PoseSensor
from omnifault.sim.result import SimResult
from omnifault.sim.trace import Trace


def as_scenario(scenario: Scenario | dict[str, Any] | str) -> Scenario:
    """A validated scenario from a :class:`Scenario`, a mapping, or a built-in name / path."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, dict):
        return scenario_from_dict(scenario)
    return load_scenario(scenario)


def make_plant(sc: Scenario, rng: np.random.Generator) -> Plant:
    """The plant a scenario asks for (kinematic by default, MuJoCo with ``plant: mujoco``)."""
    pc = sc.plant
    n = sc.robot.n_wheels
    factors = pc.mismatch.wheel_factors(n)
    uniform = len(set(factors)) == 1
    true_params = sc.robot_params().scaled(
        factors[0] if uniform else 1.0, 1.0 + pc.mismatch.body_radius_pct / 100.0
    )
    accel = pc.max_wheel_accel if pc.max_wheel_accel is not None else sc.robot.max_wheel_accel
    if pc.type == "mujoco":
        try:
            from omnifault.sim.mujoco_plant import MujocoPlant
        except ImportError as err:  # pragma: no cover - depends on the optional extra
            raise ScenarioError(
                f"plant: mujoco needs the 'mujoco' extra (pip install omnifault[mujoco]): {err}"
            ) from None
        if pc.slip.active or pc.motor_tau > 0:
            raise ScenarioError(
                "plant: mujoco models its own slip and motor dynamics: plant.slip and "
                "plant.motor_tau apply to the kinematic plant only"
            )
        radii = None if uniform else [
            w.radius * f for w, f in zip(true_params.as_wheels(), factors, strict=True)
        ]
        return MujocoPlant(
            true_params, sc.fault_schedule(), sc.dt, settings=pc.mujoco_settings(), rng=rng,
            wheel_std=sc.noise.wheel_std, wheel_radii=radii, max_wheel_accel=accel,
        )
    return KinematicPlant(
        true_params, sc.fault_schedule(), sc.dt, rng, wheel_std=sc.noise.wheel_std,
        motor_tau=pc.motor_tau, max_wheel_accel=accel,
        wheel_factors=None if uniform else factors,
        slip_random=pc.slip.random_pct / 100.0, slip_directional=pc.slip.directional_pct / 100.0,
    )


def make_sensor(sc: Scenario, rng: np.random.Generator) -> PoseSensor:
    """The pose sensor of a scenario's ``noise`` block."""
    nz = sc.noise
    return PoseSensor(
        nz.pose_std, rng, nz.dropout, latency_steps=nz.latency_steps,
        outlier_prob=nz.outlier_prob, outlier_position=nz.outlier_position,
        outlier_heading=nz.outlier_heading,
    )


#: Poses the plant records within each control period when obstacles move (for the clearance
#: between control steps: 1 cm apart at 1 m/s with dt = 0.1 s).
PATH_SAMPLES = 10


def make_obstacle_sensor(sc: Scenario, rng: np.random.Generator) -> ObstacleSensor | None:
    """The sensor of a scenario's moving obstacles (``noise.obstacle_std``); None without."""
    moving = [o for o in sc.obstacle_list() if o.moving]
    return ObstacleSensor(moving, sc.noise.obstacle_std, rng) if moving else None


def sense_obstacles(ctrl: Controller, sensor: ObstacleSensor | None, t: float) -> None:
    """The loop's obstacle hook: this period's sensed obstacles to a controller that takes
    them (the sensor draws its noise whether or not it does, so every controller of a run
    sees the same obstacle noise)."""
    if sensor is None:
        return
    z = sensor.measure(t)
    if isinstance(ctrl, ObstacleObserver):
        ctrl.observe_obstacles(t, z)


def _params_key(p: RobotParams) -> tuple[Any, ...]:
    """What the compiled NMPC depends on (the acceleration bound is its rate limit)."""
    return (p.wheel_radius, p.body_radius, p.wheel_angles, p.max_wheel_speed, p.max_wheel_accel,
            p.wheels)


class Simulator:
    """Runs missions; caches the compiled NMPC per geometry and settings.

    Examples
    --------
    >>> sim = Simulator()                                  # doctest: +SKIP
    >>> res = sim.run("paper", controller="fault-aware")  # doctest: +SKIP
    >>> res.metrics.status                                 # doctest: +SKIP
    'completed'
    """

    def __init__(self) -> None:
        self._nmpc: dict[str, NMPC] = {}

    def nmpc_for(
        self, params: RobotParams, settings: NMPCSettings, footprint_radius: float
    ) -> NMPC:
        """The compiled NMPC for this geometry and settings (built on first use)."""
        key = json.dumps(
            [_params_key(params), settings.model_dump(mode="json"), footprint_radius],
            sort_keys=True, default=str,
        )
        mpc = self._nmpc.get(key)
        if mpc is None:
            mpc = NMPC(params, settings, footprint_radius=footprint_radius)
            self._nmpc[key] = mpc
        return mpc

    def make_controller(self, name: str, mission: Mission) -> NMPCController:
        """A built-in controller (``fault-aware``, ``oracle``, ``unaware``) for ``mission``."""
        if name not in CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}; got {name!r}")
        mpc = self.nmpc_for(mission.params, mission.nmpc, mission.footprint_radius)
        return NMPCController(name, mpc, CONTROLLERS[name])

    def run(
        self,
        scenario: Scenario | dict[str, Any] | str,
        controller: str | Controller = "fault-aware",
        seed: int | None = None,
        progress: Callable[[int, int], None] | None = None,
        *,
        bound: bool = False,
        stop_at_goal: bool = True,
        observers: Sequence[StepObserver] = (),
    ) -> SimResult:
        """Run one mission.

        Parameters
        ----------
        scenario : Scenario, dict or str
            A validated scenario, a scenario mapping, or a built-in name / YAML path.
        controller : {"fault-aware", "oracle", "unaware"} or Controller
            ``fault-aware``: detector -> estimated fault matrix -> NMPC (the paper's system);
            ``oracle``: the NMPC knows the true fault from its onset; ``unaware``: the NMPC keeps
            the healthy model. Any :class:`~omnifault.sim.controllers.Controller` may be given.
        seed : int, optional
            Noise seed; defaults to the scenario's ``noise.seed``.
        progress : callable, optional
            Called as ``progress(step, total_steps)`` after each step.
        bound : bool
            Also compute the information bound on the detection delay (``detection.bound_s``;
            ``None`` otherwise): the earliest delay any test with the detector's threshold
            could reach on this run's commands.
        stop_at_goal : bool
            End at the last waypoint (default); ``False`` holds there for the whole duration.
        observers : sequence of StepObserver
            Told of every control period as it happens (a live view, a log writer).
        """
        sc = as_scenario(scenario)
        seed = sc.noise.seed if seed is None else int(seed)
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        wall0 = time.perf_counter()
        mission = Mission.from_scenario(sc, stop_at_goal=stop_at_goal)
        ctrl = (
            self.make_controller(controller, mission) if isinstance(controller, str)
            else controller
        )  # fmt: skip
        # the third stream is the obstacle sensor's: the first two are what they always were
        plant_ss, sensor_ss, obstacle_ss = np.random.SeedSequence(seed).spawn(3)
        plant = make_plant(sc, np.random.default_rng(plant_ss))
        sensor = make_sensor(sc, np.random.default_rng(sensor_ss))
        obstacle_sensor = make_obstacle_sensor(sc, np.random.default_rng(obstacle_ss))
        monitor = EncounterMonitor(mission) if obstacle_sensor is not None else None
        if monitor is not None and isinstance(plant, PathSampling):
            plant.path_samples = PATH_SAMPLES
        report = _self_test(sc, mission, seed) if sc.navigator.self_test else None
        plant.reset(mission.start)
        z = sensor.measure(mission.start)
        ctrl.reset(mission, z)
        trace = Trace.allocate(
            mission.steps, mission.n_wheels, len(ctrl.hypotheses), mission.nmpc.horizon + 1,
            movers=len(mission.moving_obstacles),
        )  # the room of the plans and forecasts is counted against the limit before the run
        for obs in observers:
            obs.on_start(mission, tuple(ctrl.hypotheses))
        status, k_end, time_to_goal, q_end = self._loop(
            mission, ctrl, plant, sensor, trace, z, progress, observers,
            obstacle_sensor, monitor,
        )  # fmt: skip
        for obs in observers:
            obs.on_end(status)
        return self._result(
            sc, mission, ctrl, seed, status, trace.truncated(k_end), q_end, time_to_goal, bound,
            wall0, monitor, report,
        )

    @staticmethod
    def _loop(
        mission: Mission, ctrl: Controller, plant: Plant, sensor: PoseSensor, trace: Trace,
        z: Any, progress: Callable[[int, int], None] | None,
        observers: Sequence[StepObserver] = (),
        obstacle_sensor: ObstacleSensor | None = None,
        monitor: EncounterMonitor | None = None,
    ) -> tuple[str, int, float | None, np.ndarray]:
        """Step the mission; return ``(status, steps logged, time to goal, final true pose)``."""
        K, dt = mission.steps, mission.dt
        q = np.array(mission.start, dtype=float)
        t_goal: float | None = None
        for k in range(K):
            t = k * dt
            sense_obstacles(ctrl, obstacle_sensor, t)
            s = ctrl.step(t, z)
            if s.done and t_goal is None:
                t_goal = t
                if mission.stop_at_goal:
                    return "completed", k, t, q
            trace.record(k, t, q, s)
            if s.stop:
                trace.omega_actual[k] = 0.0
                for obs in observers:
                    obs.on_step(k, t, q, s, trace.omega_actual[k])
                if monitor is not None:
                    monitor.period(t, q)
                return "uncontrollable", k + 1, None, q
            q_k = q
            q = plant.step(s.u, t)
            if monitor is not None:
                monitor.period(t, q_k, getattr(plant, "last_path", None))
            trace.omega_actual[k] = plant.last_omega_actual
            for obs in observers:
                obs.on_step(k, t, q_k, s, plant.last_omega_actual)
            z = sensor.measure(q)
            if progress is not None:
                progress(k + 1, K)
        # the controller sees where the last command took the robot
        if ctrl.step(K * dt, z, plan=False).done and t_goal is None:
            t_goal = K * dt
        return ("completed" if t_goal is not None else "timeout"), K, t_goal, q

    @staticmethod
    def _result(
        sc: Scenario, mission: Mission, ctrl: Controller, seed: int, status: str, tr: Trace,
        q_end: np.ndarray, time_to_goal: float | None, bound: bool, wall0: float,
        monitor: EncounterMonitor | None = None, self_test: SelfTestReport | None = None,
    ) -> SimResult:
        if monitor is None:
            clear, track = clearance_and_tracking(tr.q_true, mission)
            collisions = int(np.sum(clear < 0)) if mission.obstacles else 0
            min_clear = (
                min_clearance(tr.q_true, list(mission.obstacles), mission.footprint_radius)
                if len(tr.q_true) else None
            )  # fmt: skip
            unavoidable = 0
            encounters = _static_encounters(tr.q_true, mission) if collisions else None
        else:
            clear, track, collisions, min_clear, unavoidable, encounters = _moving_outcome(
                tr.q_true, mission, monitor
            )
        if collisions and status != "uncontrollable":
            status = "collision"
        metrics = MissionMetrics(
            scenario=sc.name, seed=seed, controller=ctrl.name, status=status,
            completed=status == "completed", waypoints_reached=ctrl.waypoints_reached,
            waypoints_total=len(mission.waypoints), time_to_goal_s=time_to_goal,
            tracking_rmse_m=rms(track), min_clearance_m=min_clear, collisions=collisions,
            collisions_unavoidable=unavoidable,
            faults=[FaultRecord(f.wheel, f.time, f.kind.value, f.until)
                    for f in mission.faults.faults],
            detection=_detection(mission, ctrl, bound, self_test),
            solver=solver_metrics(tr.solve_ms, tr.solver_status, tr.obstacles_considered,
                                  tr.obstacles_dropped),
            encounters=encounters or EncounterMetrics(),
            fault_case=getattr(ctrl, "fault_case", None),
            stop_after_decision_s=_stop_after_decision(ctrl, status, tr, mission),
        )  # fmt: skip
        metrics = metrics.replace(wall_time_s=time.perf_counter() - wall0)
        return SimResult(
            mission=mission, controller=ctrl.name, seed=seed, status=status,
            hypotheses=list(ctrl.hypotheses), clearance=clear, tracking_error=track,
            q_end=np.array(q_end, dtype=float), metrics=metrics,
            scenario=sc.model_dump(mode="json"), **tr.columns(),
            contacts=list(monitor.contacts) if monitor is not None else [],
        )


def _stop_after_decision(
    ctrl: Controller, status: str, tr: Trace, mission: Mission
) -> float | None:
    """Seconds from the decision that the base is uncontrollable to the zero command that ended
    the run, plus the braking of the last command before it at the wheel-rate limit."""
    since = getattr(ctrl, "fault_case_since_s", None)
    if status != "uncontrollable" or getattr(ctrl, "fault_case", None) != (
        "double-uncontrollable"
    ) or since is None or not len(tr.t):
        return None
    a = mission.params.max_wheel_accel
    last = tr.omega_cmd[-2] if len(tr.t) >= 2 else np.zeros(mission.n_wheels)
    brake = float(np.max(np.abs(last), initial=0.0)) / a if a else 0.0
    return round(max(0.0, float(tr.t[-1]) - since) + brake, 9)


def _static_encounters(q: np.ndarray, mission: Mission) -> EncounterMetrics:
    """Contact episodes with static obstacles, at the control steps (none is unavoidable)."""
    per_obstacle = clearance(q, list(mission.obstacles), mission.footprint_radius)
    first = np.flatnonzero((per_obstacle < 0).any(axis=1))
    return EncounterMetrics(
        contacts=contact_episodes(per_obstacle),
        first_contact_s=float(first[0] * mission.dt) if first.size else None,
    )


def _moving_outcome(
    q: np.ndarray, mission: Mission, monitor: EncounterMonitor
) -> tuple[np.ndarray, np.ndarray, int, float | None, int, EncounterMetrics]:
    """Per-step clearance and tracking, collisions, smallest clearance, unavoidable
    collisions and the encounter record of a run with moving obstacles (from the monitor:
    the plant's poses within each period against the obstacles' true positions)."""
    K = len(q)
    clear = monitor.clearance[:K]
    track = distance_to_polyline(q, mission.path) if K else np.zeros(0)
    neg = clear < 0
    unavoidable = int((neg & monitor.unavoidable_periods[:K]).sum())
    contacts = monitor.contacts
    encounters = EncounterMetrics(
        moving_obstacles=len(mission.moving_obstacles),
        contacts=len(contacts),
        contacts_unavoidable=sum(c.unavoidable for c in contacts),
        first_contact_s=contacts[0].time_s if contacts else None,
        min_clearance_moving_m=monitor.min_clearance_moving,
    )
    min_clear = float(clear.min()) if K else None
    return clear, track, int(neg.sum()), min_clear, unavoidable, encounters


def _detection(
    mission: Mission, ctrl: Controller, bound: bool, self_test: SelfTestReport | None = None
) -> DetectionMetrics:
    det = ctrl.detector
    faults = mission.faults.faults
    report = None if self_test is None else self_test.to_dict()
    if det is None:
        return DetectionMetrics(detected=None, self_test=report)
    bound_s = None
    if bound and faults and ctrl.scores_detection and faults[0].kind is not FaultKind.FREE:
        # a free-spinning wheel has no kinematic model to bound against
        f0 = faults[0]
        g0, o0 = fault_vectors([f0], mission.n_wheels)
        # with a late sensor the detector sees the onset that much later
        late = mission.latency_steps * mission.dt
        b = det.information_bound_s(f0.wheel, f0.time + late, gamma=g0, offset=o0)
        bound_s = None if b is None or not math.isfinite(b) else float(b) + late
    out = det.output()
    cal = det.calibration
    std = cal.std
    calibration = {
        "wheel_scale": [float(k) for k in cal.scale],
        "body_scale": float(cal.body_scale),
        "wheel_scale_std": [float(v) for v in std[:-1]],
        # first order: std of 1 / b is std(b) / b^2
        "body_scale_std": float(std[-1] / cal.yaw_scale**2),
        # the motors' lag in force (None: not identified, the allowance in force)
        "motor_lag_s": det.motor_lag.tau,
    }
    return detection_metrics(
        det.decisions, faults, applicable=ctrl.scores_detection, kind=out.kind,
        bound_s=bound_s, kind_confidence=out.kind_confidence,
        events=[e.to_dict() for e in det.events], rejected_samples=det.rejected_samples,
        calibration=calibration,
        blind_s=ctrl.blind_s if isinstance(ctrl, BlindnessWatch) else None, self_test=report,
        probing_s=ctrl.probing_s if isinstance(ctrl, MissionProbing) else None,
        probe_excursion_m=ctrl.probe_excursion_m if isinstance(ctrl, MissionProbing) else None,
        probe_heading_deg=ctrl.probe_heading_deg if isinstance(ctrl, MissionProbing) else None,
    )


def _self_test(sc: Scenario, mission: Mission, seed: int) -> SelfTestReport:
    """The probing self-test before departure (:mod:`omnifault.runtime.self_test`) on a plant
    and pose sensor of their own (random streams 3 and 4 of the seed: the mission's draws are
    those of a run without it), the scenario's faults that act at t = 0, the mission's
    detector and ``navigator.probe``; the report has the true excursion too."""
    plant_ss, sensor_ss = np.random.SeedSequence(seed).spawn(5)[3:]
    plant = make_plant(sc, np.random.default_rng(plant_ss))
    sensor = make_sensor(sc, np.random.default_rng(sensor_ss))
    plant.reset(mission.start)
    start = np.array(mission.start, dtype=float)
    poses = [start]

    def robot(u: np.ndarray) -> np.ndarray | None:
        poses.append(plant.step(u, 0.0))
        return sensor.measure(poses[-1])

    z0 = sensor.measure(start)
    report = run_self_test(make_detector(mission), robot, start if z0 is None else z0,
                           sc.navigator.probe)  # fmt: skip
    q = np.array(poses) - start
    return dataclasses.replace(
        report, true_max_displacement_m=float(np.max(np.hypot(q[:, 0], q[:, 1]))),
        true_max_heading_deg=float(np.rad2deg(np.max(np.abs(q[:, 2])))),
    )


def self_test(scenario: Scenario | dict[str, Any] | str, seed: int | None = None) -> SelfTestReport:
    """The self-test before departure of a scenario's robot, alone (what ``navigator:
    {self_test: true}`` adds to a run, and ``omnifault selftest``): seed defaults to the
    scenario's."""
    sc = as_scenario(scenario)
    seed = sc.noise.seed if seed is None else int(seed)
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return _self_test(sc, Mission.from_scenario(sc), seed)


_DEFAULT = Simulator()


def run_scenario(
    scenario: Scenario | dict[str, Any] | str,
    controller: str = "fault-aware",
    seed: int | None = None,
    bound: bool = False,
) -> SimResult:
    """Run one mission with a process-wide :class:`Simulator` (solver built once)."""
    return _DEFAULT.run(scenario, controller=controller, seed=seed, bound=bound)
