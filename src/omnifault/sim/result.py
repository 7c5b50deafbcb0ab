"""Result of one closed-loop run: arrays per step, metrics, and writers."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from omnifault.logs.records import slug
from omnifault.model import Fault, Obstacle, RobotParams, obstacle_positions
from omnifault.sim.encounters import Contact
from omnifault.sim.metrics import MissionMetrics
from omnifault.sim.mission import Mission
from omnifault.sim.trace import Trace

FloatArray = NDArray[np.float64]

#: Fields of ``metrics.json`` that are measurements of the computer, not of the mission: they
#: differ between two runs of the same scenario and seed. Everything else is reproducible.
TIMING_FIELDS: tuple[str, ...] = (
    "wall_time_s", "solver.median_ms", "solver.p95_ms", "solver.max_ms",
)
#: Columns of ``trajectory.csv`` that are timings.
TIMING_COLUMNS: tuple[str, ...] = ("solve_ms",)


def without_timings(metrics: dict[str, Any] | MissionMetrics) -> dict[str, Any]:
    """A copy of ``metrics`` without :data:`TIMING_FIELDS`, for reproducibility checks."""
    if isinstance(metrics, MissionMetrics):
        metrics = metrics.to_dict()
    out = json.loads(json.dumps(metrics))
    for path in TIMING_FIELDS:
        *head, last = path.split(".")
        cur = out
        for key in head:
            cur = cur.get(key, {})
        cur.pop(last, None)
    return out


@dataclass
class SimResult(Trace):
    """Everything one run produced: its :class:`~omnifault.sim.trace.Trace` (the arrays with
    one row per control step ``k = 0..K-1``; row ``k`` holds the state at the start of the step,
    ``t[k]``, the command applied over it and what the estimator and solver did) and:

    Attributes
    ----------
    mission : Mission
        What was run (the controller's model of the robot, waypoints, obstacles, true faults).
    controller, seed, status
        Identification and outcome (``completed | timeout | uncontrollable | collision``).
    hypotheses : list of str
        Labels of the columns of ``probs`` (slot j is "wheel j failed"; after a decision,
        failed in addition to the decided wheel).
    clearance : (K,) smallest clearance to any obstacle [m] (NaN without obstacles)
    tracking_error : (K,) distance to the reference polyline [m]
    q_end : (3,) true pose when the run ended (after the last command)
    metrics : MissionMetrics
        What ``metrics.json`` holds.
    scenario : dict
        The validated scenario (as in its file).
    contacts : list of Contact
        With moving obstacles: every contact episode, when it began and whether it was
        unavoidable (:mod:`omnifault.sim.encounters`); empty otherwise.
    """

    mission: Mission
    controller: str
    seed: int
    status: str
    hypotheses: list[str]
    clearance: FloatArray
    tracking_error: FloatArray
    q_end: FloatArray
    metrics: MissionMetrics
    scenario: dict[str, Any] = field(default_factory=dict)
    contacts: list[Contact] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.check()

    # ---------------------------------------------------------------- the mission
    @property
    def scenario_name(self) -> str:
        return self.mission.name

    @property
    def params(self) -> RobotParams:
        return self.mission.params

    @property
    def footprint_radius(self) -> float:
        return self.mission.footprint_radius

    @property
    def start(self) -> FloatArray:
        return self.mission.start

    @property
    def waypoints(self) -> FloatArray:
        return self.mission.waypoints

    @property
    def obstacles(self) -> list[Obstacle]:
        return list(self.mission.obstacles)

    @property
    def moving_obstacles(self) -> list[Obstacle]:
        """The obstacles that move (in ``obstacle_forecast`` order)."""
        return list(self.mission.moving_obstacles)

    def obstacle_positions(self, t: ArrayLike) -> FloatArray:
        """True centres ``(K, M, 2)`` [m] of every obstacle at the times ``(K,)`` [s]."""
        return obstacle_positions(self.obstacles, t)

    @property
    def faults(self) -> list[Fault]:
        return list(self.mission.faults.faults)

    @property
    def dt(self) -> float:
        return self.mission.dt

    @property
    def detection_time_s(self) -> float | None:
        det = self.metrics.detection
        return det.time_s if det.detected else None

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

    # ---------------------------------------------------------------- invariants
    def check(self) -> None:
        """Refuse arrays that do not fit together, naming the field (``ValueError``)."""
        t = np.asarray(self.t)
        if t.ndim != 1:
            raise ValueError(f"SimResult.t must be a 1-D array, got shape {t.shape}")
        K = t.shape[0]
        if not np.all(np.isfinite(t)):
            raise ValueError("SimResult.t must be finite")
        if K > 1 and np.any(np.diff(t) <= 0):
            raise ValueError("SimResult.t must be strictly increasing")
        n = self.params.n_wheels
        for name, cols in (("q_true", 3), ("q_est", 3), ("omega_cmd", n), ("omega_actual", n),
                           ("model_gamma", n), ("reference", 3)):  # fmt: skip
            v = np.asarray(getattr(self, name))
            if v.shape != (K, cols):
                raise _shape_error(name, v, f"({K}, {cols})")
        for name in ("decided_mode", "clearance", "tracking_error", "solve_ms",
                     "waypoint_index", "obstacles_considered", "obstacles_dropped"):  # fmt: skip
            v = np.asarray(getattr(self, name))
            if v.shape != (K,):
                raise _shape_error(name, v, f"({K},)")
        for name in ("solver_status", "decided_kind"):
            if len(getattr(self, name)) != K:
                raise ValueError(f"SimResult.{name} must have {K} entries, got "
                                 f"{len(getattr(self, name))}")  # fmt: skip
        probs = np.asarray(self.probs)
        if probs.ndim != 2 or probs.shape[0] != K:
            raise _shape_error("probs", probs, f"({K}, H)")
        if probs.shape[1] != len(self.hypotheses):
            raise ValueError(
                f"SimResult.hypotheses has {len(self.hypotheses)} labels but probs has "
                f"{probs.shape[1]} columns"
            )
        if self.probing is not None and np.shape(self.probing) != (K,):
            raise _shape_error("probing", self.probing, f"({K},)")
        if np.shape(self.covariance) != (K, 3, 3):
            raise _shape_error("covariance", self.covariance, f"({K}, 3, 3)")
        pred = np.asarray(self.predicted)
        if pred.ndim != 3 or pred.shape[0] != K or pred.shape[2] != 3:
            raise _shape_error("predicted", pred, f"({K}, N+1, 3)")
        fc = np.asarray(self.obstacle_forecast)
        if fc.ndim != 4 or fc.shape[0] != K or fc.shape[3] != 2:
            raise _shape_error("obstacle_forecast", fc, f"({K}, M, N+1, 2)")
        q = np.asarray(self.q_true)
        if not np.all(np.isfinite(q)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(q), axis=1))[0])
            raise ValueError(f"SimResult.q_true has non-finite values (first at step {bad})")

    # ---------------------------------------------------------------- output
    def to_pandas(self) -> pd.DataFrame:
        """One row per step (the columns of ``trajectory.csv``)."""
        cols: dict[str, Any] = {"t": self.t}
        for i, name in enumerate(("x", "y", "phi")):
            cols[name] = self.q_true[:, i]
        for i, name in enumerate(("x_est", "y_est", "phi_est")):
            cols[name] = self.q_est[:, i]
        n = self.omega_cmd.shape[1]
        for j in range(n):
            cols[f"omega_cmd_{j + 1}"] = self.omega_cmd[:, j]
        for j in range(n):
            cols[f"omega_actual_{j + 1}"] = self.omega_actual[:, j]
        for h, label in enumerate(self.hypotheses):
            # the keys of the mode probabilities in /diagnostics too
            cols[f"p_{slug(label)}"] = self.probs[:, h]
        cols["decided_mode"] = self.decided_mode
        cols["decided_kind"] = self.decided_kind
        for j in range(n):
            cols[f"gamma_model_{j + 1}"] = self.model_gamma[:, j]
        cols["waypoint_index"] = self.waypoint_index
        for i, name in enumerate(("ref_x", "ref_y", "ref_phi")):
            cols[name] = self.reference[:, i]
        cols["obstacles_considered"] = self.obstacles_considered
        cols["obstacles_dropped"] = self.obstacles_dropped
        cols["solve_ms"] = self.solve_ms
        cols["solver_status"] = self.solver_status
        if self.probing is not None:
            cols["probing"] = self.probing.astype(int)
        cols["clearance_m"] = self.clearance
        cols["tracking_error_m"] = self.tracking_error
        moving = [i for i, o in enumerate(self.obstacles) if o.moving]
        if moving:
            true = self.obstacle_positions(self.t)
            est = self.obstacle_forecast
            for m, i in enumerate(moving):
                cols[f"obstacle{i}_x"], cols[f"obstacle{i}_y"] = true[:, i, 0], true[:, i, 1]
                have = est.shape[1] > m and est.shape[2] > 0
                for a, name in enumerate(("x", "y")):
                    cols[f"obstacle{i}_{name}_est"] = est[:, m, 0, a] if have else np.nan
        return pd.DataFrame(cols)

    def save(self, out_dir: str | Path) -> list[Path]:
        """Write ``metrics.json`` and ``trajectory.csv`` into ``out_dir``; return the paths.

        Figures are drawn by :func:`omnifault.viz.save_figures`.
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        written = [out / "metrics.json", out / "trajectory.csv"]
        written[0].write_text(json.dumps(self.metrics.to_dict(), indent=2) + "\n")
        self.to_pandas().to_csv(written[1], index=False, float_format="%.9g")
        return written


def _shape_error(name: str, value: Any, expected: str) -> ValueError:
    return ValueError(f"SimResult.{name} must have shape {expected}, got {np.shape(value)}")
