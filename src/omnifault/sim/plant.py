"""Plants (the simulated robot) and the pose sensor.

Every plant has the same interface, so the simulator, the detector, the controller, campaigns and
figures work unchanged whichever plant is used:

* ``reset(q0)`` places the robot at pose ``q0``;
* ``step(omega_cmd, t)`` holds the commanded wheel speeds for one period ``dt`` starting at time
  ``t`` and returns the true pose after it; a fault acts from its onset (a period containing an
  onset is integrated in two parts);
* ``last_omega_actual`` holds the wheel speeds the wheels really turned at over that step.

A plant may also record the pose *within* each period (:class:`PathSampling`): with
``path_samples = S > 0`` its ``last_path`` holds ``S`` poses ``[t, x, y, phi]`` spread over the
period, its end included. The simulator asks for them when obstacles move, to check the
clearance between control steps.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.model import FaultSchedule, RobotParams, body_twist, se2_exp, step_exact
from omnifault.sim.motors import Motors

FloatArray = NDArray[np.float64]


class Plant(Protocol):
    n_wheels: int
    last_omega_actual: FloatArray

    def reset(self, q0: ArrayLike) -> None: ...

    def step(self, omega_cmd: ArrayLike, t: float) -> FloatArray: ...


@runtime_checkable
class PathSampling(Protocol):
    """A plant that can record its pose within each control period."""

    #: poses recorded per :meth:`Plant.step` (0: none)
    path_samples: int
    #: ``(path_samples, 4)``: ``[t, x, y, phi]`` within the last step, its end included
    last_path: FloatArray


class KinematicPlant:
    """Exact kinematics with the true faults, wheel-speed noise, motors, calibration errors and
    slip.

    Parameters
    ----------
    params : RobotParams
        The true geometry (wheel and body radius already off from the controller's model when
        a calibration error is studied).
    faults : FaultSchedule
        True faults with onset times.
    dt : float
        Step [s].
    rng : numpy.random.Generator
        Source of the wheel-speed noise and the random slip.
    wheel_std : float
        Standard deviation [rad/s] of zero-mean noise added to each wheel's actual speed per step.
    motor_tau : float
        First-order motor time constant [s]; 0 means the wheels reach the command at once.
    max_wheel_accel : float, optional
        Motor acceleration limit [rad/s^2]. Lag and limit are integrated exactly
        (:mod:`omnifault.sim.motors`); the pose update uses the step-average wheel speed.
    wheel_factors : (n,) array, optional
        True over nominal radius of each wheel (per-wheel calibration errors).
    slip_random, slip_directional : float
        Slip fractions (:class:`omnifault.config.plant.SlipConfig`, as fractions, not percent).
    """

    def __init__(
        self,
        params: RobotParams,
        faults: FaultSchedule,
        dt: float,
        rng: np.random.Generator,
        wheel_std: float = 0.0,
        motor_tau: float = 0.0,
        *,
        max_wheel_accel: float | None = None,
        wheel_factors: ArrayLike | None = None,
        slip_random: float = 0.0,
        slip_directional: float = 0.0,
    ) -> None:
        if dt <= 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        if wheel_std < 0 or motor_tau < 0 or slip_random < 0 or slip_directional < 0:
            raise ValueError(
                "wheel_std, motor_tau and the slip fractions must be >= 0, got "
                f"{wheel_std}, {motor_tau}, {slip_random}, {slip_directional}"
            )
        self.params = params
        self.faults = faults
        self.dt = dt
        self.rng = rng
        self.wheel_std = wheel_std
        self.n_wheels = params.n_wheels
        self.motors = Motors(self.n_wheels, motor_tau, max_wheel_accel)
        self.wheel_factors = (
            None if wheel_factors is None else np.asarray(wheel_factors, dtype=float)
        )
        if self.wheel_factors is not None and self.wheel_factors.shape != (self.n_wheels,):
            raise ValueError(f"wheel_factors must have {self.n_wheels} entries")
        self.slip_random = float(slip_random)
        self.slip_directional = float(slip_directional)
        th = np.asarray(params.wheel_angles)
        self._axle = np.column_stack([np.cos(th), np.sin(th)])  # contact's axle directions
        self.q = np.zeros(3)
        self.last_omega_actual = np.zeros(self.n_wheels)
        self.last_slip = np.zeros(self.n_wheels)
        self.path_samples = 0
        self.last_path = np.zeros((0, 4))

    def reset(self, q0: ArrayLike) -> None:
        self.q = np.asarray(q0, dtype=float).copy()
        self.motors.reset()
        self.last_omega_actual = np.zeros(self.n_wheels)
        self.last_slip = np.zeros(self.n_wheels)

    def step(self, omega_cmd: ArrayLike, t: float) -> FloatArray:
        cmd = np.clip(np.asarray(omega_cmd, dtype=float), -self.params.max_wheel_speed,
                      self.params.max_wheel_speed)
        noise = (
            self.rng.normal(0.0, self.wheel_std, self.n_wheels) if self.wheel_std > 0 else None
        )
        rolling = self._rolling_share(cmd)
        q = self.q
        actual_sum = np.zeros(self.n_wheels)
        samples = t + self.dt * np.arange(1, self.path_samples + 1) / max(self.path_samples, 1)
        path = []
        for t0, h in self._segments(t):
            driven = self.motors.advance(cmd, h)
            gamma, offset = self.faults.vectors(t0)
            actual = gamma * driven + offset
            if noise is not None:
                # a locked or stuck wheel does not jitter: its speed is set by the fault
                actual = actual + noise * (gamma > 0)
            if self.path_samples:
                path.append(self._sample_segment(q, actual * rolling, t0, h, samples))
            q = np.asarray(step_exact(self.params, q, actual * rolling, h), dtype=float)
            actual_sum += actual * h
        if self.path_samples:
            self.last_path = np.vstack(path)
            self.last_path[-1, 1:] = q
        self.last_omega_actual = actual if h == self.dt else actual_sum / self.dt
        self.q = q
        return self.q.copy()

    def _sample_segment(
        self, q: FloatArray, omega: FloatArray, t0: float, h: float, samples: FloatArray
    ) -> FloatArray:
        """Poses ``[t, x, y, phi]`` at the sample times in ``(t0, t0 + h]``, on the exact
        motion of the segment (the twist of ``omega`` held from pose ``q``)."""
        ts = samples[(samples > t0 + 1e-9) & (samples <= t0 + h + 1e-9)]
        if not ts.size:
            return np.zeros((0, 4))
        poses = np.asarray(se2_exp(q, body_twist(self.params, omega), ts - t0)).reshape(3, -1)
        return np.column_stack([ts, poses.T])

    def _rolling_share(self, cmd: FloatArray) -> FloatArray | float:
        """Part of each wheel's speed that rolls the base: its radius error and, with slip,
        one minus the slip of this period (1.0 when neither is modelled)."""
        share: FloatArray | float = 1.0 if self.wheel_factors is None else self.wheel_factors
        if self.slip_random <= 0 and self.slip_directional <= 0:
            self.last_slip = np.zeros(self.n_wheels)
            return share
        slip = np.zeros(self.n_wheels)
        if self.slip_random > 0:
            slip += np.abs(self.rng.normal(0.0, self.slip_random, self.n_wheels))
        if self.slip_directional > 0:
            # contact velocities of the commanded motion: along the axle vs rolling
            vx, vy, w = (float(v) for v in body_twist(self.params, cmd))
            th = np.asarray(self.params.wheel_angles)
            L = self.params.body_radius
            along = np.abs(self._axle[:, 0] * (vx - w * L * np.sin(th))
                           + self._axle[:, 1] * (vy + w * L * np.cos(th)))  # fmt: skip
            roll = np.abs(self.params.wheel_radius * cmd)
            slip += self.slip_directional * along / np.maximum(along + roll, 1e-12)
        self.last_slip = np.minimum(slip, 1.0)
        return share * (1.0 - self.last_slip)

    def _segments(self, t: float) -> list[tuple[float, float]]:
        """``(start, length)`` of the parts of ``[t, t + dt)`` between fault onsets: a fault
        acts from its onset (and ends at its end), also in the middle of a control period."""
        inside = [
            c for c in self.faults.change_times() if t + 1e-12 < c < t + self.dt - 1e-12
        ]
        if not inside:
            return [(t, self.dt)]
        cuts = [t, *sorted(set(inside)), t + self.dt]
        return [(a, b - a) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]


class PoseSensor:
    """Noisy pose measurement ``z = q + v``, ``v ~ N(0, diag(pose_std^2))``, with dropouts,
    glitches and latency.

    A dropped sample is returned as ``None`` (the estimators skip their update on it). With
    ``outlier_prob`` a sample is also displaced by ``outlier_position`` [m] in a uniformly random
    direction and ``outlier_heading`` [rad] with a random sign (a motion-capture or
    localisation glitch). With ``latency_steps = d`` the measurement returned at step ``k`` is
    the one taken at step ``k - d`` (``None`` for the first ``d`` steps).
    """

    def __init__(
        self,
        pose_std: ArrayLike,
        rng: np.random.Generator,
        dropout_prob: float = 0.0,
        *,
        latency_steps: int = 0,
        outlier_prob: float = 0.0,
        outlier_position: float = 0.0,
        outlier_heading: float = 0.0,
    ) -> None:
        self.pose_std = np.asarray(pose_std, dtype=float)
        if self.pose_std.shape != (3,) or np.any(self.pose_std < 0):
            raise ValueError(f"pose_std must be 3 values >= 0, got {self.pose_std.tolist()}")
        if not 0 <= dropout_prob < 1:
            raise ValueError(f"dropout_prob must be in [0, 1), got {dropout_prob}")
        if not 0 <= outlier_prob <= 1 or outlier_position < 0 or outlier_heading < 0:
            raise ValueError("outlier_prob must be in [0, 1] and the outlier sizes >= 0")
        if latency_steps < 0:
            raise ValueError(f"latency_steps must be >= 0, got {latency_steps}")
        self.rng = rng
        self.dropout_prob = dropout_prob
        self.outlier_prob = outlier_prob
        self.outlier_size = (float(outlier_position), float(outlier_heading))
        self.latency_steps = int(latency_steps)
        self._queue: deque[FloatArray | None] = deque()
        self.outliers = 0

    def measure(self, q: ArrayLike) -> FloatArray | None:
        noise = self.rng.normal(0.0, 1.0, 3) * self.pose_std
        drop = self.rng.random() < self.dropout_prob if self.dropout_prob > 0 else False
        z: FloatArray | None = None if drop else np.asarray(q, dtype=float) + noise
        if self.outlier_prob > 0 and self.rng.random() < self.outlier_prob and z is not None:
            pos, head = self.outlier_size
            angle = self.rng.uniform(-np.pi, np.pi)
            z = z + np.array([pos * np.cos(angle), pos * np.sin(angle),
                              head * self.rng.choice((-1.0, 1.0))])  # fmt: skip
            self.outliers += 1
        if self.latency_steps == 0:
            return z
        self._queue.append(z)
        if len(self._queue) <= self.latency_steps:
            return None
        return self._queue.popleft()
