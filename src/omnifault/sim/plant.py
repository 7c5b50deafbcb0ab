"""Plants (the simulated robot) and the pose sensor.

Every plant has the same interface, so the simulator, the detector, the controller, campaigns and
figures work unchanged whichever plant is used:

* ``reset(q0)`` places the robot at pose ``q0``;
* ``step(omega_cmd, t)`` holds the commanded wheel speeds for one period ``dt`` starting at time
  ``t`` and returns the true pose after it; a fault acts from its onset (a period containing an
  onset is integrated in two parts);
* ``last_omega_actual`` holds the wheel speeds the wheels really turned at over that step.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.model import FaultSchedule, RobotParams, step_exact

FloatArray = NDArray[np.float64]


class Plant(Protocol):
    n_wheels: int
    last_omega_actual: FloatArray

    def reset(self, q0: ArrayLike) -> None: ...

    def step(self, omega_cmd: ArrayLike, t: float) -> FloatArray: ...


class KinematicPlant:
    """Exact kinematics with the true faults, wheel-speed noise, motor lag and model mismatch.

    Parameters
    ----------
    params : RobotParams
        The true geometry (already scaled for model-mismatch studies).
    faults : FaultSchedule
        True faults with onset times.
    dt : float
        Step [s].
    rng : numpy.random.Generator
        Source of the wheel-speed noise.
    wheel_std : float
        Standard deviation [rad/s] of zero-mean noise added to each wheel's actual speed per step.
    motor_tau : float
        First-order motor time constant [s]; 0 means the wheels reach the command at once. The
        lag is integrated exactly (the wheel speed within a step follows the exponential); the
        pose update uses the step-average wheel speed, exact to first order in the lag.
    """

    def __init__(
        self,
        params: RobotParams,
        faults: FaultSchedule,
        dt: float,
        rng: np.random.Generator,
        wheel_std: float = 0.0,
        motor_tau: float = 0.0,
    ) -> None:
        if dt <= 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        if wheel_std < 0 or motor_tau < 0:
            raise ValueError(
                f"wheel_std and motor_tau must be >= 0, got {wheel_std} and {motor_tau}"
            )
        self.params = params
        self.faults = faults
        self.dt = dt
        self.rng = rng
        self.wheel_std = wheel_std
        self.motor_tau = motor_tau
        self.n_wheels = params.n_wheels
        self.q = np.zeros(3)
        self._motor = np.zeros(self.n_wheels)
        self.last_omega_actual = np.zeros(self.n_wheels)

    def reset(self, q0: ArrayLike) -> None:
        self.q = np.asarray(q0, dtype=float).copy()
        self._motor = np.zeros(self.n_wheels)
        self.last_omega_actual = np.zeros(self.n_wheels)

    def step(self, omega_cmd: ArrayLike, t: float) -> FloatArray:
        cmd = np.clip(np.asarray(omega_cmd, dtype=float), -self.params.max_wheel_speed,
                      self.params.max_wheel_speed)
        noise = (
            self.rng.normal(0.0, self.wheel_std, self.n_wheels) if self.wheel_std > 0 else None
        )
        q = self.q
        actual_sum = np.zeros(self.n_wheels)
        for t0, h in self._segments(t):
            driven = self._drive(cmd, h)
            gamma, offset = self.faults.vectors(t0)
            actual = gamma * driven + offset
            if noise is not None:
                # a locked or stuck wheel does not jitter: its speed is set by the fault
                actual = actual + noise * (gamma > 0)
            q = np.asarray(step_exact(self.params, q, actual, h), dtype=float)
            actual_sum += actual * h
        self.last_omega_actual = actual if h == self.dt else actual_sum / self.dt
        self.q = q
        return self.q.copy()

    def _segments(self, t: float) -> list[tuple[float, float]]:
        """``(start, length)`` of the parts of ``[t, t + dt)`` between fault onsets: a fault
        acts from its onset, also in the middle of a control period."""
        inside = [
            f.time for f in self.faults.faults if t + 1e-12 < f.time < t + self.dt - 1e-12
        ]
        if not inside:
            return [(t, self.dt)]
        cuts = [t, *sorted(set(inside)), t + self.dt]
        return [(a, b - a) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]

    def _drive(self, cmd: FloatArray, h: float) -> FloatArray:
        """Mean wheel speed over ``h`` seconds under the command (exact first-order lag)."""
        if self.motor_tau <= 0:
            return cmd
        a = np.exp(-h / self.motor_tau)
        mean = cmd + (self._motor - cmd) * (1 - a) * self.motor_tau / h
        self._motor = cmd + (self._motor - cmd) * a
        return mean


class PoseSensor:
    """Noisy pose measurement ``z = q + v``, ``v ~ N(0, diag(pose_std^2))``, optional dropouts.

    A dropped sample is returned as ``None`` (the estimators skip their update on it).
    """

    def __init__(
        self,
        pose_std: ArrayLike,
        rng: np.random.Generator,
        dropout_prob: float = 0.0,
    ) -> None:
        self.pose_std = np.asarray(pose_std, dtype=float)
        if self.pose_std.shape != (3,) or np.any(self.pose_std < 0):
            raise ValueError(f"pose_std must be 3 values >= 0, got {self.pose_std.tolist()}")
        if not 0 <= dropout_prob < 1:
            raise ValueError(f"dropout_prob must be in [0, 1), got {dropout_prob}")
        self.rng = rng
        self.dropout_prob = dropout_prob

    def measure(self, q: ArrayLike) -> FloatArray | None:
        noise = self.rng.normal(0.0, 1.0, 3) * self.pose_std
        drop = self.rng.random() < self.dropout_prob if self.dropout_prob > 0 else False
        if drop:
            return None
        return np.asarray(q, dtype=float) + noise
