"""Per-step record of a closed-loop run: arrays allocated once, filled in place."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from omnifault.sim.controllers import ControlStep

FloatArray = NDArray[np.float64]

#: Largest number of float64 values a run may log before the memory is refused [-]
#: (about 2 GiB; a 600 s mission at 10 Hz with N = 30 logs about 0.6 M).
MAX_LOG_VALUES = 256 * 1024 * 1024


@dataclass
class Trace:
    """Arrays with one row per control step ``k = 0..K-1``.

    Attributes
    ----------
    t : (K,) time [s]
    q_true, q_est : (K, 3) true pose at the start of the step and the pose the controller used
    omega_cmd, omega_actual : (K, n) commanded and actual wheel speeds [rad/s]
    probs : (K, H) mode probabilities of the detector
    decided_mode : (K,) int, 0 healthy, j = wheel j failed, -1 uncontrollable
    model_gamma : (K, n) fault matrix diagonal the controller used
    solve_ms : (K,) solve time [ms]; ``solver_status`` (K,) its status strings
    predicted : (K, N+1, 3) the controller's predicted horizon at each step (NaN where none)
    reference : (K, 3) the reference pose one step ahead (NaN where none)
    waypoint_index : (K,) index of the waypoint being tracked
    obstacles_considered, obstacles_dropped : (K,) obstacles the planner kept as constraints, and
        those within its reach it had no room for
    decided_kind : (K,) fault model the detector holds for the decided wheel ("" while healthy;
        locked, stuck, partial or free)
    covariance : (K, 3, 3) covariance of ``q_est`` (zeros where the controller had no detector)
    obstacle_forecast : (K, M, N+1, 2) where the controller predicted the ``M`` moving obstacles
        over its horizon at each step (NaN where it did not; ``(K, 0, 0, 2)`` without moving
        obstacles)
    probing : (K,) bool or None
        A mission probe was added to the step's command (:mod:`omnifault.runtime.mission_probe`;
        None: not recorded)
    """

    t: FloatArray
    q_true: FloatArray
    q_est: FloatArray
    omega_cmd: FloatArray
    omega_actual: FloatArray
    probs: FloatArray
    decided_mode: NDArray[np.int64]
    model_gamma: FloatArray
    solve_ms: FloatArray
    predicted: FloatArray
    reference: FloatArray
    waypoint_index: NDArray[np.int64]
    obstacles_considered: NDArray[np.int64]
    obstacles_dropped: NDArray[np.int64]
    solver_status: list[str]
    decided_kind: list[str]
    covariance: FloatArray
    obstacle_forecast: FloatArray
    probing: NDArray[np.bool_] | None = field(default=None, kw_only=True)

    @classmethod
    def allocate(
        cls, steps: int, n_wheels: int, n_hypotheses: int, horizon: int = 0, movers: int = 0
    ) -> Trace:
        """Room for ``steps`` rows. The predicted plans (``horizon`` poses per step) and the
        forecasts of ``movers`` moving obstacles get their room when the first one is recorded
        (counted against the limit here)."""
        per_step = 21 + 3 * n_wheels + n_hypotheses + 3 * horizon + 2 * movers * horizon
        if steps * per_step > MAX_LOG_VALUES:
            raise MemoryError(
                f"a run of {steps} steps would log {steps * per_step * 8 / 2**30:.1f} GiB; "
                "shorten the mission (duration / dt) or the horizon"
            )
        K, n = steps, n_wheels
        return cls(
            t=np.zeros(K), q_true=np.zeros((K, 3)), q_est=np.zeros((K, 3)),
            omega_cmd=np.zeros((K, n)), omega_actual=np.zeros((K, n)),
            probs=np.zeros((K, n_hypotheses)), decided_mode=np.zeros(K, dtype=np.int64),
            model_gamma=np.ones((K, n)), solve_ms=np.zeros(K),
            predicted=np.full((K, 0, 3), np.nan), reference=np.full((K, 3), np.nan),
            waypoint_index=np.zeros(K, dtype=np.int64),
            obstacles_considered=np.zeros(K, dtype=np.int64),
            obstacles_dropped=np.zeros(K, dtype=np.int64), solver_status=[], decided_kind=[],
            covariance=np.zeros((K, 3, 3)),
            obstacle_forecast=np.full((K, 0, 0, 2), np.nan), probing=np.zeros(K, dtype=bool),
        )  # fmt: skip

    def record(self, k: int, t: float, q: FloatArray, s: ControlStep) -> None:
        """Row ``k``: time, true pose at the start of the period and what the controller did."""
        self.t[k] = t
        self.q_true[k] = q
        self.q_est[k] = s.x_hat
        self.omega_cmd[k] = s.u
        self.probs[k] = s.probabilities
        self.decided_mode[k] = s.decided_mode
        self.model_gamma[k] = s.gamma
        self.solve_ms[k] = s.solve_ms
        if s.predicted is not None:
            if self.predicted.shape[1] != s.predicted.shape[0]:
                self._grow_predicted(s.predicted.shape[0])
            self.predicted[k] = s.predicted
        if s.reference is not None:
            self.reference[k] = s.reference
        self.waypoint_index[k] = s.waypoint_index
        self.obstacles_considered[k] = s.obstacles_considered
        self.obstacles_dropped[k] = s.obstacles_dropped
        self.solver_status.append(s.status)
        self.decided_kind.append(s.kind)
        if s.covariance is not None:
            self.covariance[k] = s.covariance
        if self.probing is not None:
            self.probing[k] = s.probing
        if s.obstacle_forecast is not None:
            c = s.obstacle_forecast.centres
            if self.obstacle_forecast.shape[1:3] != c.shape[:2]:
                self._grow_forecast(c.shape[0], c.shape[1])
            self.obstacle_forecast[k] = c

    def _grow_forecast(self, count: int, length: int) -> None:
        """Room for forecasts of ``count`` obstacles over ``length`` stages."""
        K = self.obstacle_forecast.shape[0]
        values = K * count * length * 2
        if values > MAX_LOG_VALUES:
            raise MemoryError(
                f"logging {K} forecasts of {count} obstacles over {length} stages would need "
                f"{values * 8 / 2**30:.1f} GiB; shorten the mission or the horizon"
            )
        old = self.obstacle_forecast
        grown = np.full((K, count, length, 2), np.nan)
        m, n = min(old.shape[1], count), min(old.shape[2], length)
        grown[:, :m, :n] = old[:, :m, :n]
        self.obstacle_forecast = grown

    def _grow_predicted(self, length: int) -> None:
        """Room for plans of ``length`` poses (the first plan, or a longer one)."""
        K, old = self.predicted.shape[0], self.predicted.shape[1]
        per_value = K * length * 3
        if per_value > MAX_LOG_VALUES:
            raise MemoryError(
                f"logging {K} plans of {length} poses would need {per_value * 8 / 2**30:.1f} "
                "GiB; shorten the mission or the horizon"
            )
        grown = np.full((K, length, 3), np.nan)
        keep = min(old, length)
        grown[:, :keep] = self.predicted[:, :keep]
        self.predicted = grown

    def columns(self) -> dict[str, Any]:
        """The fields by name (the per-step part of :class:`omnifault.sim.SimResult`)."""
        return {f.name: getattr(self, f.name) for f in fields(Trace)}

    def truncated(self, k_end: int) -> Trace:
        """The first ``k_end`` rows (views, no copy)."""
        sl = slice(0, k_end)
        return Trace(
            t=self.t[sl], q_true=self.q_true[sl], q_est=self.q_est[sl],
            omega_cmd=self.omega_cmd[sl], omega_actual=self.omega_actual[sl],
            probs=self.probs[sl], decided_mode=self.decided_mode[sl],
            model_gamma=self.model_gamma[sl], solve_ms=self.solve_ms[sl],
            predicted=self.predicted[sl], reference=self.reference[sl],
            waypoint_index=self.waypoint_index[sl],
            obstacles_considered=self.obstacles_considered[sl],
            obstacles_dropped=self.obstacles_dropped[sl], solver_status=self.solver_status[:k_end],
            decided_kind=self.decided_kind[:k_end], covariance=self.covariance[sl],
            obstacle_forecast=self.obstacle_forecast[sl],
            probing=None if self.probing is None else self.probing[sl],
        )  # fmt: skip
