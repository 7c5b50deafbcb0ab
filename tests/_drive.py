"""Open-loop drives shared by the estimator tests: the simulator's plant and sensor under given
wheel commands, and a figure-eight command sequence."""

from __future__ import annotations

import math

import numpy as np

from omnifault.model import Fault, FaultSchedule, RobotParams, inverse_kinematics
from omnifault.sim import KinematicPlant, PoseSensor


def simulate(params: RobotParams, omega: np.ndarray, dt: float, fault: Fault | None,
             rng: np.random.Generator, pose_std: np.ndarray,
             wheel_std: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """True poses ``(K+1, 3)`` and measurements ``(K+1, 3)`` under the commands ``(K, n)``
    (the simulator's plant and sensor, the fault acting from its onset)."""
    faults = FaultSchedule([fault] if fault is not None else [], params.n_wheels)
    plant = KinematicPlant(params, faults, dt, rng, wheel_std=wheel_std)
    sensor = PoseSensor(pose_std, rng)
    q = [np.zeros(3)]
    plant.reset(q[0])
    for k in range(omega.shape[0]):
        q.append(plant.step(omega[k], k * dt))
    return np.array(q), np.array([sensor.measure(x) for x in q])


def figure_eight(params: RobotParams, t: np.ndarray, amplitude: float = 1.2,
                 period: float = 16.0) -> np.ndarray:  # fmt: skip
    """Wheel speeds ``(K, n)`` of a figure-eight with a swinging heading."""
    om = 2 * math.pi / period
    phi = 0.4 * np.sin(om * t)
    qd = np.vstack([amplitude * om * np.cos(om * t), amplitude * om * np.cos(2 * om * t),
                    0.4 * om * np.cos(om * t)])  # fmt: skip
    w = inverse_kinematics(params, phi, qd)
    return np.asarray(w, dtype=float).T.reshape(t.size, params.n_wheels)
