"""Kinematic plant and pose sensor."""

from __future__ import annotations

import numpy as np
import pytest

from omnifault.model import Fault, FaultSchedule, RobotParams, step_exact, wheel_matrix
from omnifault.sim.metrics import SolverMetrics, distance_to_polyline, solver_metrics
from omnifault.sim.plant import KinematicPlant, PoseSensor


def make(faults: list[Fault] | None = None, **kw: float) -> KinematicPlant:
    return KinematicPlant(RobotParams(), FaultSchedule(faults or []), 0.1,
                          np.random.default_rng(0), **kw)


def test_noise_free_plant_is_exact_kinematics() -> None:
    p = make()
    p.reset([1.0, 2.0, 0.3])
    u = np.array([3.0, -1.0, 2.0])
    q = p.step(u, 0.0)
    np.testing.assert_allclose(q, step_exact(RobotParams(), np.array([1.0, 2.0, 0.3]), u, 0.1))
    np.testing.assert_allclose(p.last_omega_actual, u)


def test_fault_applied_from_onset() -> None:
    p = make([Fault(2, 0.5)])
    p.reset(np.zeros(3))
    u = np.array([3.0, -1.0, 2.0])
    p.step(u, 0.4)
    np.testing.assert_allclose(p.last_omega_actual, u)
    q0 = p.q.copy()
    q1 = p.step(u, 0.5)
    np.testing.assert_allclose(p.last_omega_actual, [3.0, 0.0, 2.0])
    # the locked wheel's rim does not move: S(phi) qdot has a zero second row (exact arc)
    rim = wheel_matrix(RobotParams(), q0[2]) @ ((q1 - q0) / 0.1)
    assert abs(rim[1]) < 0.05 * np.abs(rim).max()


def test_commands_are_clipped_to_the_wheel_limit() -> None:
    p = make()
    p.reset(np.zeros(3))
    p.step(np.array([100.0, -100.0, 0.0]), 0.0)
    np.testing.assert_allclose(p.last_omega_actual, [20.0, -20.0, 0.0])


def test_motor_lag_first_order() -> None:
    p = make(motor_tau=0.2)
    p.reset(np.zeros(3))
    for k in range(100):
        p.step(np.ones(3) * 5.0, k * 0.1)
    np.testing.assert_allclose(p.last_omega_actual, 5.0, atol=1e-6)
    p.reset(np.zeros(3))
    p.step(np.ones(3) * 5.0, 0.0)
    # mean of 5 (1 - exp(-s/tau)) over [0, 0.1]
    expected = 5.0 * (1 - 0.2 / 0.1 * (1 - np.exp(-0.5)))
    np.testing.assert_allclose(p.last_omega_actual, expected)


def test_wheel_noise_is_seeded_and_spares_locked_wheels() -> None:
    runs = []
    for _ in range(2):
        p = KinematicPlant(RobotParams(), FaultSchedule([Fault(1, 0.0)]), 0.1,
                           np.random.default_rng(5), wheel_std=0.1)
        p.reset(np.zeros(3))
        runs.append([p.step(np.ones(3), 0.0).copy() for _ in range(5)])
        assert p.last_omega_actual[0] == 0.0
        assert p.last_omega_actual[1] != 1.0
    np.testing.assert_array_equal(runs[0], runs[1])


def test_sensor_noise_statistics_and_dropouts() -> None:
    s = PoseSensor([0.01, 0.02, 0.03], np.random.default_rng(1))
    z = np.array([s.measure(np.zeros(3)) for _ in range(20000)])
    np.testing.assert_allclose(z.std(axis=0), [0.01, 0.02, 0.03], rtol=0.03)
    d = PoseSensor([0.01] * 3, np.random.default_rng(2), dropout_prob=0.3)
    lost = sum(d.measure(np.zeros(3)) is None for _ in range(5000))
    assert 1300 < lost < 1700
    with pytest.raises(ValueError, match="pose_std"):
        PoseSensor([0.01, 0.01], np.random.default_rng(0))
    with pytest.raises(ValueError, match="dropout_prob"):
        PoseSensor([0.01] * 3, np.random.default_rng(0), dropout_prob=1.0)


def test_distance_to_polyline() -> None:
    poly = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    d = distance_to_polyline(np.array([[1.0, 0.5], [3.0, 1.0], [-1.0, 0.0], [2.0, 3.0]]), poly)
    np.testing.assert_allclose(d, [0.5, 1.0, 1.0, 1.0])


def test_solver_metrics() -> None:
    s = solver_metrics([1.0, 2.0, 3.0, 0.0], ["converged", "fallback", "failed", "uncontrollable"])
    assert s == SolverMetrics(steps=3, median_ms=2.0, p95_ms=pytest.approx(2.9), max_ms=3.0,
                              failures=1, fallbacks=1)
    s = solver_metrics([1.0, 2.0], ["converged", "converged"], [3, 8], [0, 2])
    assert (s.obstacles_considered_max, s.obstacles_dropped_steps) == (8, 1)
