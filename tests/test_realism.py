"""Plant and sensor realism: motors with lag and an acceleration limit, per-wheel calibration
errors, slip, pose latency and glitches; each scenario field validated."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from omnifault.config import ScenarioError, load_scenario, scenario_from_dict
from omnifault.model import FaultSchedule, RobotParams, step_exact
from omnifault.sim import Simulator
from omnifault.sim.loop import make_plant, make_sensor
from omnifault.sim.motors import Motors
from omnifault.sim.plant import KinematicPlant, PoseSensor


def _euler(m0: np.ndarray, u: np.ndarray, tau: float, a: float | None, h: float, n=200000):
    m = m0.copy()
    dt = h / n
    area = np.zeros_like(m)
    for _ in range(n):
        if tau > 0:
            rate = (u - m) / tau
            step = (np.clip(rate, -a, a) if a is not None else rate) * dt
        else:
            step = np.clip(u - m, -a * dt, a * dt)
        area += (m + 0.5 * step) * dt
        m = m + step
    return area / h, m


@pytest.mark.parametrize(("tau", "accel"), [(0.05, None), (0.0, 30.0), (0.08, 30.0), (0.08, 1e3)])
def test_motor_mean_and_end_speed_are_exact(tau: float, accel: float | None) -> None:
    m0 = np.array([0.0, 5.0, -3.0, 1.0])
    u = np.array([10.0, -5.0, -3.2, 1.0])
    mot = Motors(4, tau, accel)
    mot.speed = m0.copy()
    mean = mot.advance(u, 0.1)
    ref_mean, ref_end = _euler(m0, u, tau, accel, 0.1, n=20000)
    np.testing.assert_allclose(mean, ref_mean, atol=2e-3)
    np.testing.assert_allclose(mot.speed, ref_end, atol=2e-3)
    if accel is not None:
        assert np.all(np.abs(mot.speed - m0) <= accel * 0.1 + 1e-12)


def test_acceleration_limit_holds_in_every_applied_step() -> None:
    p = RobotParams()
    plant = KinematicPlant(p, FaultSchedule(), 0.1, np.random.default_rng(0), max_wheel_accel=25.0)
    plant.reset(np.zeros(3))
    rng = np.random.default_rng(1)
    prev = np.zeros(3)
    for _ in range(200):
        plant.step(rng.uniform(-20, 20, 3), 0.0)
        # the mean over a step moves at most a*dt from the previous end speed
        assert np.all(np.abs(plant.motors.speed - prev) <= 25.0 * 0.1 + 1e-9)
        prev = plant.motors.speed.copy()


def test_per_wheel_radius_error_is_a_per_wheel_speed_scale() -> None:
    p = RobotParams()
    f = np.array([1.04, 0.97, 1.01])
    plant = KinematicPlant(p, FaultSchedule(), 0.1, np.random.default_rng(0), wheel_factors=f)
    plant.reset(np.zeros(3))
    u = np.array([3.0, -2.0, 1.0])
    q = plant.step(u, 0.0)
    np.testing.assert_allclose(q, step_exact(p, np.zeros(3), u * f, 0.1), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(plant.last_omega_actual, u)  # the encoders see the wheel


def test_slip_only_shortens_the_motion() -> None:
    p = RobotParams()
    u = np.array([4.0, -4.0, 0.0])
    free = KinematicPlant(p, FaultSchedule(), 0.1, np.random.default_rng(0))
    slip = KinematicPlant(p, FaultSchedule(), 0.1, np.random.default_rng(0), slip_random=0.02,
                          slip_directional=0.02)  # fmt: skip
    for pl in (free, slip):
        pl.reset(np.zeros(3))
        for _ in range(50):
            pl.step(u, 0.0)
    d_free, d_slip = np.hypot(*free.q[:2]), np.hypot(*slip.q[:2])
    assert 0.95 * d_free < d_slip < d_free
    assert np.all((slip.last_slip >= 0) & (slip.last_slip < 0.2))


def test_sensor_latency_delays_every_sample() -> None:
    s = PoseSensor([0.0, 0.0, 0.0], np.random.default_rng(0), latency_steps=2)
    out = [s.measure([float(k), 0.0, 0.0]) for k in range(6)]
    assert out[0] is None and out[1] is None
    assert [z[0] for z in out[2:]] == [0.0, 1.0, 2.0, 3.0]


def test_sensor_glitches_have_the_set_size_and_rate() -> None:
    s = PoseSensor([0.0, 0.0, 0.0], np.random.default_rng(3), outlier_prob=0.05,
                   outlier_position=0.1, outlier_heading=0.05)  # fmt: skip
    zs = np.array([s.measure([0.0, 0.0, 0.0]) for _ in range(4000)])
    bad = np.hypot(zs[:, 0], zs[:, 1]) > 0
    assert bad.sum() == s.outliers
    assert 150 <= s.outliers <= 250  # 5 % of 4000 = 200
    np.testing.assert_allclose(np.hypot(zs[bad, 0], zs[bad, 1]), 0.1)
    np.testing.assert_allclose(np.abs(zs[bad, 2]), 0.05)


def _scenario(**changes: Any) -> dict[str, Any]:
    d = load_scenario("paper").model_dump(mode="json")
    for path, value in changes.items():
        node = d
        *head, last = path.split(".")
        for k in head:
            node = node[k]
        node[last] = value
    return d


@pytest.mark.parametrize(
    ("path", "value", "expect"),
    [
        ("plant.mismatch.wheel_radius_pct", [1.0, 2.0], "lists 2 values but the robot has 3"),
        ("plant.mismatch.wheel_radius_pct", [1.0, 60.0, 0.0], "wheel_radius_pct"),
        ("plant.slip.random_pct", -1.0, "plant.slip.random_pct"),
        ("plant.slip.directional_pct", 50.0, "plant.slip.directional_pct"),
        ("plant.max_wheel_accel", 0.0, "plant.max_wheel_accel"),
        ("robot.max_wheel_accel", -5.0, "robot.max_wheel_accel"),
        ("noise.latency_steps", 1.5, "noise.latency_steps"),
        ("noise.latency_steps", -1, "noise.latency_steps"),
        ("noise.outlier_prob", 0.9, "noise.outlier_prob"),
        ("noise.outlier_position", -0.1, "noise.outlier_position"),
    ],
)
def test_realism_fields_validated(path: str, value: Any, expect: str) -> None:
    with pytest.raises(ScenarioError, match=expect.replace("[", r"\[")):
        scenario_from_dict(_scenario(**{path: value}))


def test_realism_fields_reach_the_plant_and_the_sensor() -> None:
    sc = scenario_from_dict(_scenario(**{
        "plant.mismatch.wheel_radius_pct": [4.0, -3.0, 1.0], "plant.slip.random_pct": 1.0,
        "plant.motor_tau": 0.08, "plant.max_wheel_accel": 30.0, "noise.latency_steps": 1,
        "noise.outlier_prob": 0.01,
    }))
    plant = make_plant(sc, np.random.default_rng(0))
    assert isinstance(plant, KinematicPlant)
    np.testing.assert_allclose(plant.wheel_factors, [1.04, 0.97, 1.01])
    assert plant.motors.tau == 0.08 and plant.motors.accel == 30.0
    assert plant.slip_random == 0.01
    sensor = make_sensor(sc, np.random.default_rng(0))
    assert sensor.latency_steps == 1 and sensor.outlier_prob == 0.01


def test_latency_is_predicted_forward_by_the_controller() -> None:
    sim = Simulator()
    late = sim.run(_scenario(**{"noise.latency_steps": 2}))
    # the controller plans from the pose it predicts for now, not the 0.2 s old measurement
    err = np.linalg.norm(late.q_est[30:, :2] - late.q_true[30:, :2], axis=1)
    assert np.median(err) < 0.02
    assert late.metrics.status == "completed"
