"""Result of one closed-loop run: arrays per step, metrics, and writers."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from omnifault.model import Fault, Obstacle, RobotParams

FloatArray = NDArray[np.float64]

#: Fields of ``metrics.json`` that are measurements of the computer, not of the mission: they
#: differ between two runs of the same scenario and seed. Everything else is reproducible.
TIMING_FIELDS: tuple[str, ...] = (
    "wall_time_s", "solver.median_ms", "solver.p95_ms", "solver.max_ms",
)
#: Columns of ``trajectory.csv`` that are timings.
TIMING_COLUMNS: tuple[str, ...] = ("solve_ms",)


def without_timings(metrics: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``metrics`` without :data:`TIMING_FIELDS`, for reproducibility checks."""
    out = json.loads(json.dumps(metrics))
    for path in TIMING_FIELDS:
        *head, last = path.split(".")
        cur = out
        for key in head:
            cur = cur.get(key, {})
        cur.pop(last, None)
    return out


@dataclass
class SimResult:
    """Everything one run produced.

    Arrays have one row per control step ``k = 0..K-1``; row ``k`` holds the state at the start
    of the step (``t[k]``), the command applied over it and what the estimator and solver did.

    Attributes
    ----------
    scenario_name, controller, seed, status
        Identification and outcome (``completed | timeout | uncontrollable | collision``).
    params, footprint_radius, start, waypoints, obstacles, faults, dt
        The mission (true geometry of the controller's model).
    t : (K,) time [s]
    q_true, q_est : (K, 3) true and estimated pose
    omega_cmd, omega_actual : (K, n) commanded and actual wheel speeds [rad/s]
    probs : (K, H) mode probabilities of the detector (``hypotheses`` labels them: slot j is
        "wheel j failed"; after a decision, failed in addition to the decided wheel)
    decided_mode : (K,) int, 0 healthy, j = wheel j failed, -1 uncontrollable
    model_gamma : (K, n) fault matrix diagonal the controller used
    solve_ms : (K,) solve time [ms]; ``solver_status`` (K,) its status strings
    clearance : (K,) smallest clearance to any obstacle [m] (NaN without obstacles)
    tracking_error : (K,) distance to the reference polyline [m]
    predicted : (K, N+1, 3) the controller's predicted horizon at each step
    waypoint_index : (K,) index of the waypoint being tracked
    decided_kind : (K,) fault model the detector holds for the decided wheel ("" while healthy;
        locked, stuck, partial or free)
    metrics : the ``metrics.json`` dictionary
    """

    scenario_name: str
    controller: str
    seed: int
    status: str
    params: RobotParams
    footprint_radius: float
    start: FloatArray
    waypoints: FloatArray
    obstacles: list[Obstacle]
    faults: list[Fault]
    dt: float
    t: FloatArray
    q_true: FloatArray
    q_est: FloatArray
    omega_cmd: FloatArray
    omega_actual: FloatArray
    probs: FloatArray
    hypotheses: list[str]
    decided_mode: NDArray[np.int64]
    model_gamma: FloatArray
    solve_ms: FloatArray
    solver_status: list[str]
    clearance: FloatArray
    tracking_error: FloatArray
    predicted: FloatArray
    waypoint_index: NDArray[np.int64]
    metrics: dict[str, Any] = field(default_factory=dict)
    scenario: dict[str, Any] = field(default_factory=dict)
    decided_kind: list[str] = field(default_factory=list)

    @property
    def detection_time_s(self) -> float | None:
        det = self.metrics.get("detection") or {}
        return det.get("time_s") if det.get("detected") else None

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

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
            cols[f"p_{_slug(label)}"] = self.probs[:, h]
        cols["decided_mode"] = self.decided_mode
        if len(self.decided_kind) == self.n_steps:
            cols["decided_kind"] = self.decided_kind
        for j in range(n):
            cols[f"gamma_model_{j + 1}"] = self.model_gamma[:, j]
        cols["waypoint_index"] = self.waypoint_index
        cols["solve_ms"] = self.solve_ms
        cols["solver_status"] = self.solver_status
        cols["clearance_m"] = self.clearance
        cols["tracking_error_m"] = self.tracking_error
        return pd.DataFrame(cols)

    def save(
        self,
        out_dir: str | Path,
        figures: bool = True,
        fmt: str = "png",
        animate: bool = False,
    ) -> list[Path]:
        """Write ``metrics.json``, ``trajectory.csv`` and (optionally) figures; return the paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        written = [out / "metrics.json", out / "trajectory.csv"]
        written[0].write_text(json.dumps(self.metrics, indent=2, sort_keys=False) + "\n")
        self.to_pandas().to_csv(written[1], index=False, float_format="%.9g")
        if figures:
            from omnifault.viz import save_figures

            written += save_figures(self, out, fmt=fmt)
        if animate:
            from omnifault.viz import animate as make_animation

            written += make_animation(self, out)
        return written


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label.lower()).strip("_")
