"""The closed loop: measure -> estimate/decide -> control -> plant -> log.

:class:`Simulator` builds the NMPC (the expensive part) once per robot geometry and controller
settings and reuses it for every mission it runs, so a campaign worker compiles one solver.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from omnifault.config import Scenario, ScenarioError, load_scenario, scenario_from_dict
from omnifault.control import NMPC, NMPCSettings, WaypointReference
from omnifault.estimation import DetectorSettings, FaultDetector
from omnifault.model import FaultKind, FaultSchedule, RobotParams, fault_vectors, min_clearance
from omnifault.model.obstacles import clearance as clearance_to
from omnifault.sim.metrics import distance_to_polyline, rms, solver_summary
from omnifault.sim.plant import KinematicPlant, Plant, PoseSensor
from omnifault.sim.result import SimResult

ControllerName = Literal["fault-aware", "oracle", "unaware"]
CONTROLLERS: tuple[str, ...] = ("fault-aware", "oracle", "unaware")
STATUSES: tuple[str, ...] = ("completed", "timeout", "uncontrollable", "collision")


def _as_scenario(scenario: Scenario | dict[str, Any] | str) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, dict):
        return scenario_from_dict(scenario)
    return load_scenario(scenario)


def _params_key(p: RobotParams) -> tuple[Any, ...]:
    return (p.wheel_radius, p.body_radius, p.wheel_angles, p.max_wheel_speed)


def make_plant(sc: Scenario, rng: np.random.Generator) -> Plant:
    """The plant a scenario asks for (kinematic by default, MuJoCo with ``plant: mujoco``)."""
    mm = sc.plant.mismatch
    true_params = sc.robot_params().scaled(
        1.0 + mm.wheel_radius_pct / 100.0, 1.0 + mm.body_radius_pct / 100.0
    )
    if sc.plant.type == "mujoco":
        try:
            from omnifault.sim.mujoco_plant import MujocoPlant, MujocoSettings
        except ImportError as err:  # pragma: no cover - depends on the optional extra
            raise ScenarioError(
                f"plant: mujoco needs the 'mujoco' extra (pip install omnifault[mujoco]): {err}"
            ) from None
        settings = MujocoSettings.model_validate(sc.plant.mujoco)
        return MujocoPlant(
            true_params, sc.fault_schedule(), sc.dt, settings=settings, rng=rng,
            wheel_std=sc.noise.wheel_std,
        )
    if sc.plant.mujoco:
        raise ScenarioError("plant.mujoco settings are given but plant.type is 'kinematic'")
    return KinematicPlant(
        true_params, sc.fault_schedule(), sc.dt, rng, wheel_std=sc.noise.wheel_std,
        motor_tau=sc.plant.motor_tau,
    )


class Simulator:
    """Runs missions; caches the compiled NMPC per geometry and settings.

    Examples
    --------
    >>> sim = Simulator()                                  # doctest: +SKIP
    >>> res = sim.run("paper", controller="fault-aware")  # doctest: +SKIP
    >>> res.metrics["status"]                              # doctest: +SKIP
    'completed'
    """

    def __init__(self) -> None:
        self._nmpc: dict[str, NMPC] = {}

    def controller_for(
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

    def run(
        self,
        scenario: Scenario | dict[str, Any] | str,
        controller: str = "fault-aware",
        seed: int | None = None,
        progress: Callable[[int, int], None] | None = None,
    ) -> SimResult:
        """Run one mission.

        Parameters
        ----------
        scenario : Scenario, dict or str
            A validated scenario, a scenario mapping, or a built-in name / YAML path.
        controller : {"fault-aware", "oracle", "unaware"}
            ``fault-aware``: detector -> estimated fault matrix -> NMPC (the paper's system);
            ``oracle``: the NMPC knows the true fault from its onset; ``unaware``: the NMPC keeps
            the healthy model.
        seed : int, optional
            Noise seed; defaults to the scenario's ``noise.seed``.
        progress : callable, optional
            Called as ``progress(step, total_steps)`` after each step.
        """
        if controller not in CONTROLLERS:
            allowed = ", ".join(CONTROLLERS)
            raise ValueError(f"controller must be one of {allowed}; got {controller!r}")
        sc = _as_scenario(scenario)
        seed = sc.noise.seed if seed is None else int(seed)
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        wall0 = time.perf_counter()
        plant_ss, sensor_ss = np.random.SeedSequence(seed).spawn(2)
        params = sc.robot_params()
        n = params.n_wheels
        dt = sc.dt
        schedule: FaultSchedule = sc.fault_schedule()
        obstacles = sc.obstacle_list()
        fp = sc.robot.footprint_radius
        start = np.asarray(sc.start, dtype=float)
        wp_xy = sc.waypoint_array()

        plant = make_plant(sc, np.random.default_rng(plant_ss))
        sensor = PoseSensor(sc.noise.pose_std, np.random.default_rng(sensor_ss), sc.noise.dropout)
        est: DetectorSettings = sc.estimator
        detector = FaultDetector(
            params, dt, est,
            pose_std=tuple(est.pose_std) if est.pose_std is not None else tuple(sc.noise.pose_std),
            wheel_std=est.wheel_std if est.wheel_std is not None else sc.noise.wheel_std,
        )
        mpc = self.controller_for(params, sc.controller, fp)
        mpc.reset()
        mpc.set_obstacles(obstacles)
        ref = WaypointReference(
            np.asarray(sc.waypoints, dtype=float), start, sc.controller,
            tolerance=sc.waypoint_tolerance,
        )

        K = int(math.ceil(sc.duration / dt - 1e-9))
        H = len(detector.hypotheses)
        Np1 = sc.controller.horizon + 1
        log_t = np.zeros(K)
        log_q = np.zeros((K, 3))
        log_qe = np.zeros((K, 3))
        log_u = np.zeros((K, n))
        log_ua = np.zeros((K, n))
        log_p = np.zeros((K, H))
        log_mode = np.zeros(K, dtype=np.int64)
        log_gamma = np.ones((K, n))
        log_ms = np.zeros(K)
        log_status: list[str] = []
        log_pred = np.zeros((K, Np1, 3))
        log_wp = np.zeros(K, dtype=np.int64)
        log_kind: list[str] = []

        plant.reset(start)
        q = start.copy()
        z = sensor.measure(q)
        detector.reset(z if z is not None else start)
        # slot j keeps the meaning "wheel j failed" all run long (after a decision: failed in
        # addition to the decided wheel), so the initial labels name the columns
        labels = list(detector.hypotheses)
        u_prev = np.zeros(n)
        status = "timeout"
        time_to_goal: float | None = None
        k_end = K
        out = None
        for k in range(K):
            t = k * dt
            out = detector.step(u_prev, z) if k > 0 else detector.output()
            x_hat = np.asarray(out.x_hat, dtype=float)
            if controller == "fault-aware":
                gamma, offset = np.asarray(out.gamma_hat), np.asarray(out.offset_hat)
                uncontrollable = out.status == "uncontrollable"
            elif controller == "oracle":
                active = schedule.active(t)
                gamma, offset = fault_vectors(active, n)
                # as the NMPC and the detector: two or more failed wheels cannot be steered
                uncontrollable = len(schedule.failed_wheels(t)) >= 2
            else:
                gamma, offset = np.ones(n), np.zeros(n)
                uncontrollable = False
            r = ref.update(x_hat)
            if ref.done:
                status = "completed"
                time_to_goal = t
                k_end = k
                break
            if uncontrollable:
                u = np.zeros(n)
                info_status, solve_ms, pred = "uncontrollable", 0.0, np.repeat(x_hat[None], Np1, 0)
            else:
                u, info = mpc.make_step(x_hat, r, gamma, offset)
                info_status, solve_ms, pred = info.status, info.solve_time_s * 1e3, info.predicted
            log_t[k], log_q[k], log_qe[k] = t, q, x_hat
            log_u[k], log_p[k], log_gamma[k] = u, out.probabilities, gamma
            log_mode[k] = -1 if out.status == "uncontrollable" else out.decided_mode
            log_ms[k], log_pred[k], log_wp[k] = solve_ms, pred, ref.index
            log_status.append(info_status)
            log_kind.append(out.kind or "" if out.decision is not None else "")
            if uncontrollable:
                # the robot is stopped and stays stopped: the mission cannot go on
                status = "uncontrollable"
                log_ua[k] = 0.0
                k_end = k + 1
                break
            q = plant.step(u, t)
            log_ua[k] = plant.last_omega_actual
            z = sensor.measure(q)
            u_prev = np.asarray(u, dtype=float)
            if progress is not None:
                progress(k + 1, K)
        else:
            k_end = K

        sl = slice(0, k_end)
        t_arr, q_arr = log_t[sl], log_q[sl]
        if obstacles and k_end:
            clear = np.min(clearance_to(q_arr, obstacles, fp), axis=1)
        else:
            clear = np.full(k_end, np.nan)
        polyline = np.vstack([start[:2], wp_xy])
        track = distance_to_polyline(q_arr, polyline) if k_end else np.zeros(0)
        collisions = int(np.sum(clear < 0)) if obstacles else 0
        if collisions and status != "uncontrollable":
            status = "collision"
        metrics = self._metrics(
            sc, controller, seed, status, ref, time_to_goal, track, q_arr, obstacles, fp,
            collisions, schedule, detector, log_ms[sl], log_status, wall0,
            None if out is None else out.kind,
        )
        return SimResult(
            scenario_name=sc.name, controller=controller, seed=seed, status=status,
            params=params, footprint_radius=fp, start=start, waypoints=wp_xy,
            obstacles=obstacles, faults=list(schedule.faults), dt=dt,
            t=t_arr, q_true=q_arr, q_est=log_qe[sl], omega_cmd=log_u[sl],
            omega_actual=log_ua[sl], probs=log_p[sl], hypotheses=labels,
            decided_mode=log_mode[sl], model_gamma=log_gamma[sl], solve_ms=log_ms[sl],
            solver_status=log_status, clearance=clear, tracking_error=track,
            predicted=log_pred[sl], waypoint_index=log_wp[sl], metrics=metrics,
            scenario=sc.model_dump(mode="json"), decided_kind=log_kind,
        )

    @staticmethod
    def _metrics(
        sc: Scenario, controller: str, seed: int, status: str, ref: WaypointReference,
        time_to_goal: float | None, track: np.ndarray, q: np.ndarray, obstacles: list[Any],
        fp: float, collisions: int, schedule: FaultSchedule, detector: FaultDetector,
        solve_ms: np.ndarray, statuses: list[str], wall0: float, final_kind: str | None,
    ) -> dict[str, Any]:
        faults = [
            {"wheel": f.wheel, "time_s": f.time, "kind": f.kind.value} for f in schedule.faults
        ]
        onset = schedule.faults[0].time if schedule.faults else None
        decisions = list(detector.decisions)
        first = decisions[0] if decisions else None
        false_alarms = sum(1 for d in decisions if onset is None or d.time_s < onset - 1e-9)
        true_first = [d for d in decisions if onset is not None and d.time_s >= onset - 1e-9]
        detected = bool(true_first)
        det_time = true_first[0].time_s if detected else None
        bound = None
        if onset is not None:
            f0 = schedule.faults[0]
            if f0.kind is not FaultKind.FREE:
                # a free-spinning wheel has no kinematic model to bound against
                g0, o0 = fault_vectors([f0], len(sc.robot.wheel_angles_deg))
                b = detector.information_bound_s(f0.wheel, onset, gamma=g0, offset=o0)
                bound = None if b is None or not math.isfinite(b) else float(b)
        if controller == "oracle" and onset is not None:
            # the oracle fixes the failed wheel's command to 0 from the onset, so the detector
            # never sees it turn: detection is not applicable (null), false alarms still count
            detection: dict[str, Any] = {
                "detected": None, "wheel": None, "time_s": None, "delay_s": None,
                "bound_s": None, "false_alarms": int(false_alarms), "kind": None,
            }
        else:
            detection = {
                "detected": detected,
                "wheel": true_first[0].wheel if detected else (first.wheel if first else None),
                "time_s": det_time,
                "delay_s": (det_time - onset) if det_time is not None and onset is not None
                else None,
                "bound_s": bound,
                "false_alarms": int(false_alarms),
                # the fault model the detector ended with (locked, stuck, partial, free)
                "kind": final_kind if detected else None,
            }
        return {
            "scenario": sc.name,
            "seed": seed,
            "controller": controller,
            "status": status,
            "completed": status == "completed",
            "waypoints_reached": int(ref.reached),
            "waypoints_total": len(sc.waypoints),
            "time_to_goal_s": time_to_goal,
            "tracking_rmse_m": rms(track),
            "min_clearance_m": min_clearance(q, obstacles, fp) if len(q) else None,
            "collisions": collisions,
            "faults": faults,
            "detection": detection,
            "solver": solver_summary(solve_ms, statuses),
            "wall_time_s": time.perf_counter() - wall0,
        }


_DEFAULT = Simulator()


def run_scenario(
    scenario: Scenario | dict[str, Any] | str,
    controller: str = "fault-aware",
    seed: int | None = None,
) -> SimResult:
    """Run one mission with a process-wide :class:`Simulator` (solver built once)."""
    return _DEFAULT.run(scenario, controller=controller, seed=seed)
