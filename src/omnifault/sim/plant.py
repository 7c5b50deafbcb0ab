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

from omnifault.model import (
    FaultSchedule,
    RobotParams,
    body_twist,
    fault_sets,
    fault_twist_map,
    se2_exp,
)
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

    Failed wheels act as rolling constraints (:mod:`omnifault.model.constraints`): a locked
    wheel's contact cannot move along its drive direction, a free wheel drives and constrains
    nothing (its drag sets only what the others leave open), and wheel speeds that do not fit
    are resolved by least squares of the contact-velocity mismatch. ``last_contact_slip`` (N,)
    holds each wheel's mismatch ``r_i (J_i xi - omega_i)`` [m/s] over the last step (0 for a
    free wheel, whose speed ``J_i xi`` is then its actual one) and ``last_slip_speed`` its norm
    [m/s]. Three wheels, and any base without a locked or free wheel, take the paper's
    ``r S_b^+`` (the same twist: the system is square, or no constraint is involved).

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
        if params.wheels is not None:  # the rollers' free directions
            free_dir = np.array([w.drive_angle + w.roller_angle for w in params.wheels])
            self._axle = np.column_stack([np.cos(free_dir), np.sin(free_dir)])
        self._positions = np.array([[w.x, w.y] for w in params.as_wheels()])
        self._limits = params.wheel_speed_limits
        self._radii = np.array([w.radius for w in params.as_wheels()])
        self._J = params.J
        self._maps: dict[tuple[tuple[int, ...], tuple[int, ...]], FloatArray] = {}
        self.q = np.zeros(3)
        self.last_omega_actual = np.zeros(self.n_wheels)
        self.last_slip = np.zeros(self.n_wheels)
        self.last_contact_slip = np.zeros(self.n_wheels)
        self.last_slip_speed = 0.0
        self.path_samples = 0
        self.last_path = np.zeros((0, 4))

    def reset(self, q0: ArrayLike) -> None:
        self.q = np.asarray(q0, dtype=float).copy()
        self.motors.reset()
        self.last_omega_actual = np.zeros(self.n_wheels)
        self.last_slip = np.zeros(self.n_wheels)
        self.last_contact_slip = np.zeros(self.n_wheels)
        self.last_slip_speed = 0.0

    def step(self, omega_cmd: ArrayLike, t: float) -> FloatArray:
        cmd = np.clip(np.asarray(omega_cmd, dtype=float), -self._limits, self._limits)
        noise = (
            self.rng.normal(0.0, self.wheel_std, self.n_wheels) if self.wheel_std > 0 else None
        )
        rolling = self._rolling_share(cmd)
        q = self.q
        actual_sum = np.zeros(self.n_wheels)
        slip_sum = np.zeros(self.n_wheels)
        samples = t + self.dt * np.arange(1, self.path_samples + 1) / max(self.path_samples, 1)
        path = []
        for t0, h in self._segments(t):
            driven = self.motors.advance(cmd, h)
            gamma, offset = self.faults.vectors(t0)
            actual = gamma * driven + offset
            if noise is not None:
                # a locked or stuck wheel does not jitter: its speed is set by the fault
                actual = actual + noise * (gamma > 0)
            xi, actual, slip = self._resolve(actual, actual * rolling, t0)
            if self.path_samples:
                path.append(self._sample_segment(q, xi, t0, h, samples))
            q = np.asarray(se2_exp(q, xi, h), dtype=float)
            actual_sum += actual * h
            slip_sum += slip * h
        if self.path_samples:
            self.last_path = np.vstack(path)
            self.last_path[-1, 1:] = q
        self.last_omega_actual = actual if h == self.dt else actual_sum / self.dt
        self.last_contact_slip = slip if h == self.dt else slip_sum / self.dt
        self.last_slip_speed = float(np.linalg.norm(self.last_contact_slip))
        self.q = q
        return self.q.copy()

    def _resolve(
        self, actual: FloatArray, rolling: FloatArray, t0: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Body twist of the wheels' rolling speeds under the faults at ``t0``, the wheel speeds
        (a free wheel turns with the ground) and each wheel's rim-speed mismatch [m/s]."""
        locked, free = ((), ()) if self.n_wheels == 3 else fault_sets(self.faults.active(t0))
        if not (locked or free):
            xi = np.asarray(body_twist(self.params, rolling), dtype=float)
        else:
            key = (locked, free)
            if key not in self._maps:
                self._maps[key] = fault_twist_map(self.params, locked, free)
            xi = self._maps[key] @ rolling
            if free:
                actual = actual.copy()
                actual[[w - 1 for w in free]] = self._J[[w - 1 for w in free]] @ xi
        slip = self._radii * (self._J @ xi - rolling)
        if free:
            slip[[w - 1 for w in free]] = 0.0
        return xi, actual, slip

    def _sample_segment(
        self, q: FloatArray, xi: FloatArray, t0: float, h: float, samples: FloatArray
    ) -> FloatArray:
        """Poses ``[t, x, y, phi]`` at the sample times in ``(t0, t0 + h]``, on the exact
        motion of the segment (the body twist ``xi`` held from pose ``q``)."""
        ts = samples[(samples > t0 + 1e-9) & (samples <= t0 + h + 1e-9)]
        if not ts.size:
            return np.zeros((0, 4))
        poses = np.asarray(se2_exp(q, xi, ts - t0)).reshape(3, -1)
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
            if self.params.wheels is None:
                th = np.asarray(self.params.wheel_angles)
                L = self.params.body_radius
                along = np.abs(self._axle[:, 0] * (vx - w * L * np.sin(th))
                               + self._axle[:, 1] * (vy + w * L * np.cos(th)))  # fmt: skip
            else:  # along the rollers' free direction, perpendicular to their axis
                px, py = self._positions[:, 0], self._positions[:, 1]
                along = np.abs(self._axle[:, 0] * (vx - w * py) + self._axle[:, 1] * (vy + w * px))
            roll = np.abs(self._radii * cmd)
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
