"""The closed loop as ROS 2 logs: feeds :mod:`omnifault.logs` from the simulator.

:class:`RunRecorder` is a :class:`~omnifault.sim.controllers.StepObserver`: it writes
``run.mcap`` (and/or publishes to a live Foxglove view) while the mission runs.
:func:`write_result` writes the same file from a finished :class:`SimResult`. Both give one
message per topic and control period, stamped with the simulation time (``trajectory.csv``'s
``t``); the estimate's twist is the one its command gives under the controller's fault model,
the true twist the one the wheel speeds actually turned give under the nominal geometry.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from omnifault.logs import LiveServer, RobotScene, RunLogger, StepBatch, StepRecord
from omnifault.logs.records import stack_plans
from omnifault.model import body_twist
from omnifault.sim.controllers import ControlStep
from omnifault.sim.mission import Mission
from omnifault.sim.result import SimResult

FloatArray = np.ndarray

#: Name of the metadata record that says how the run ended (and its metrics, after the run).
END_METADATA = "omnifault.end"
#: File name of the log in a run's output directory.
MCAP_NAME = "run.mcap"


def robot_scene(mission: Mission, hypotheses: tuple[str, ...] | list[str]) -> RobotScene:
    """The :class:`~omnifault.logs.RobotScene` of a mission."""
    p = mission.params
    return RobotScene.build(
        wheel_angles=p.wheel_angles, body_radius=p.body_radius, wheel_radius=p.wheel_radius,
        footprint_radius=mission.footprint_radius, dt=mission.dt,
        obstacles=[(o.x, o.y, o.radius) for o in mission.obstacles],
        waypoints=mission.waypoint_xy, start=mission.start, hypotheses=tuple(hypotheses),
        name=mission.name,
    )  # fmt: skip


def step_record(
    mission: Mission, t: float, q_true: Any, step: ControlStep, omega_actual: Any
) -> StepRecord:
    """One control period of the loop as a :class:`~omnifault.logs.StepRecord`."""
    p = mission.params
    return StepRecord(
        t=t, x_hat=step.x_hat, omega_cmd=step.u, covariance=step.covariance,
        twist_hat=body_twist(p, step.u, step.gamma), q_true=q_true,
        twist_true=body_twist(p, omega_actual), omega_actual=omega_actual,
        probabilities=step.probabilities, decided_mode=step.decided_mode, kind=step.kind,
        status=step.status, plan=step.predicted, waypoint_index=step.waypoint_index,
    )  # fmt: skip


class _Pending:
    """Control periods not yet logged, kept as copies (the loop may reuse its buffers) and
    turned into one :class:`~omnifault.logs.StepBatch`: the twists are computed for all rows
    at once."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.rows: list[tuple[Any, ...]] = []

    def __len__(self) -> int:
        return len(self.rows)

    def add(self, t: float, q_true: Any, s: ControlStep, omega_actual: Any) -> None:
        cov = None if s.covariance is None else np.array(s.covariance, dtype=float)
        plan = None if s.predicted is None else np.array(s.predicted, dtype=float)
        self.rows.append((
            t, np.array(s.x_hat, dtype=float), np.array(s.u, dtype=float),
            np.array(s.gamma, dtype=float), cov, np.array(q_true, dtype=float),
            np.array(omega_actual, dtype=float), np.array(s.probabilities, dtype=float),
            int(s.decided_mode), s.kind, s.status, plan, int(s.waypoint_index),
        ))  # fmt: skip

    def take(self) -> StepBatch:
        t, x, u, g, cov, q, w, probs, mode, kind, status, plan, wp = zip(*self.rows, strict=True)
        self.rows = []
        p = self.mission.params
        U, W = np.array(u), np.array(w)
        return StepBatch(
            t=np.array(t), x_hat=np.array(x), omega_cmd=U,
            probabilities=np.array(probs).reshape(len(t), -1),
            decided_mode=np.array(mode, dtype=np.int64),
            waypoint_index=np.array(wp, dtype=np.int64), kind=list(kind), status=list(status),
            covariance=None if any(c is None for c in cov) else np.array(cov),
            twist_hat=np.atleast_2d(body_twist(p, U.T, np.array(g).T).T),
            q_true=np.array(q), twist_true=np.atleast_2d(body_twist(p, W.T).T), omega_actual=W,
            plan=stack_plans(plan),
        )  # fmt: skip


class RunRecorder:
    """Logs a run as it happens: ``Simulator.run(..., observers=[RunRecorder("run.mcap")])``.

    Parameters
    ----------
    mcap : path, optional
        MCAP file to write (replaced if it exists).
    live : LiveServer, optional
        Also publish to this Foxglove server, each period when it is due.
    metadata : mapping, optional
        Added to the file's ``omnifault`` metadata record (controller, seed, ...).
    batch : int
        Without a live server, periods are encoded this many at a time: the encoding is
        vectorised, and interleaving it with the loop more often costs the loop more (the file
        is written in chunks of about 1 MiB, some 150 periods, anyway).

    The file is finished when the run ends (:meth:`on_end`, with the loop's status in the
    ``omnifault.end`` record) or by :meth:`close`.
    """

    def __init__(
        self,
        mcap: str | Path | None = None,
        live: LiveServer | None = None,
        metadata: Mapping[str, str] | None = None,
        batch: int = 500,
    ) -> None:
        if mcap is None and live is None:
            raise ValueError("RunRecorder needs an MCAP path, a live server or both")
        if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
            raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
        self.mcap = None if mcap is None else Path(mcap)
        self.live = live
        self.metadata = dict(metadata or {})
        self.batch = 1 if live is not None else batch
        self._logger: RunLogger | None = None
        self._pending: _Pending | None = None

    def on_start(self, mission: Mission, hypotheses: tuple[str, ...]) -> None:
        self.close()
        self._pending = _Pending(mission)
        self._logger = RunLogger(
            robot_scene(mission, hypotheses), mcap=self.mcap, live=self.live,
            metadata={"scenario": mission.name, **self.metadata},
        )

    def on_step(
        self, k: int, t: float, q_true: FloatArray, step: ControlStep, omega_actual: FloatArray
    ) -> None:
        if self._pending is None:
            raise RuntimeError("RunRecorder.on_step before on_start")
        self._pending.add(t, q_true, step, omega_actual)
        if len(self._pending) >= self.batch:
            self._flush()

    def _flush(self) -> None:
        if self._pending is not None and len(self._pending) and self._logger is not None:
            self._logger.log_batch(self._pending.take())

    def on_end(self, status: str) -> None:
        self._flush()
        if self._logger is not None:
            self._logger.write_metadata(
                END_METADATA, {"loop_status": status, "steps": str(self._logger.periods)}
            )
        self.close()

    def close(self) -> None:
        """Finish the file with what was logged (idempotent)."""
        self._flush()
        if self._logger is not None:
            self._logger.close()
            self._logger = None
        self._pending = None


def result_batch(result: SimResult, rows: slice = slice(None)) -> StepBatch:
    """Rows of a finished run as a :class:`~omnifault.logs.StepBatch` (views where possible)."""
    r, p = result, result.mission.params
    w_cmd, w_act = r.omega_cmd[rows], r.omega_actual[rows]
    return StepBatch(
        t=r.t[rows], x_hat=r.q_est[rows], omega_cmd=w_cmd, probabilities=r.probs[rows],
        decided_mode=r.decided_mode[rows], waypoint_index=r.waypoint_index[rows],
        kind=r.decided_kind[rows], status=r.solver_status[rows],
        covariance=r.covariance[rows],
        twist_hat=np.atleast_2d(body_twist(p, w_cmd.T, r.model_gamma[rows].T).T),
        q_true=r.q_true[rows], twist_true=np.atleast_2d(body_twist(p, w_act.T).T),
        omega_actual=w_act, plan=r.predicted[rows] if r.predicted.shape[1] else None,
    )  # fmt: skip


#: Rows encoded at once by :func:`write_result`.
WRITE_ROWS = 1000


def write_result(
    result: SimResult,
    path: str | Path,
    *,
    live: LiveServer | None = None,
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """Write a finished run as ``path`` (an MCAP file, replaced if it exists); return it.

    The ``omnifault`` metadata record names the scenario, controller and seed; the
    ``omnifault.end`` record holds the status and ``metrics.json`` (key ``metrics``). With
    ``live``, the run is also replayed to that server at its speed.
    """
    r, m = result, result.mission
    out = Path(path)
    base = {"scenario": m.name, "controller": r.controller, "seed": str(r.seed),
            **dict(metadata or {})}  # fmt: skip
    with RunLogger(robot_scene(m, r.hypotheses), mcap=out, live=live, metadata=base) as log:
        for start in range(0, r.n_steps, WRITE_ROWS):
            log.log_batch(result_batch(r, slice(start, start + WRITE_ROWS)))
        log.write_metadata(END_METADATA, {
            "status": r.status, "steps": str(r.n_steps),
            "metrics": json.dumps(r.metrics.to_dict(), sort_keys=True),
        })  # fmt: skip
    return out
