"""The FDI benchmark's plant, runs and report (figures themselves are measured, not tested)."""

from __future__ import annotations

import numpy as np
import pytest

from omnifault.estimation import DetectorSettings
from omnifault.estimation.benchmark import (
    default_trajectories,
    format_report,
    run_once,
    simulate,
    summarise,
)
from omnifault.model import Fault, RobotParams, step_exact, wrap_angle

P3 = RobotParams()


@pytest.mark.parametrize(
    "fault",
    [None, Fault(wheel=2, time=1.03), Fault(wheel=3, time=1.0, kind="stuck", value=-2.5),
     Fault(wheel=1, time=0.47, kind="partial", gamma=0.4)],
)
def test_vectorised_plant_equals_sequential_exact_steps(fault):
    rng = np.random.default_rng(0)
    K, dt = 30, 0.1
    omega = rng.uniform(-6, 6, (K, 3))
    q, z = simulate(P3, omega, dt, fault, np.random.default_rng(1), np.zeros(3), 0.0,
                    q0=np.array([0.5, -1.0, 3.0]))
    x = np.array([0.5, -1.0, 3.0])
    for k in range(K):
        t0, t1 = k * dt, (k + 1) * dt
        g, o = np.ones(3), np.zeros(3)
        if fault is not None:
            g[fault.index], o[fault.index] = fault.effectiveness, fault.offset
        if fault is not None and t0 < fault.time < t1 - 1e-12:
            x = np.asarray(step_exact(P3, x, omega[k], fault.time - t0))
            x = np.asarray(step_exact(P3, x, omega[k], t1 - fault.time, g, o))
        elif fault is not None and t0 >= fault.time - 1e-12:
            x = np.asarray(step_exact(P3, x, omega[k], dt, g, o))
        else:
            x = np.asarray(step_exact(P3, x, omega[k], dt))
        np.testing.assert_allclose(q[k + 1], x, atol=1e-12)
    # no pose noise: the measurement is the pose with the heading wrapped
    np.testing.assert_allclose(z[:, :2], q[:, :2], atol=0)
    np.testing.assert_allclose(z[:, 2], wrap_angle(q[:, 2]), atol=1e-15)


def test_wheel_noise_only_on_driven_wheels():
    K = 50
    omega = np.tile([2.0, -3.0, 1.0], (K, 1))
    f = Fault(wheel=1, time=0.0)
    q1, _ = simulate(P3, omega, 0.1, f, np.random.default_rng(5), np.zeros(3), 0.5)
    # a locked wheel does not jitter: with the other two wheels' noise known, the pose follows
    rng = np.random.default_rng(5)
    noise = rng.normal(0.0, 0.5, (K, 3))
    x = np.zeros(3)
    for k in range(K):
        a = np.array([0.0, omega[k, 1] + noise[k, 1], omega[k, 2] + noise[k, 2]])
        x = np.asarray(step_exact(P3, x, a, 0.1))
    np.testing.assert_allclose(q1[-1], x, atol=1e-10)


def test_runs_are_scored_and_reported():
    trajs = {t.name: t for t in default_trajectories()}
    s = DetectorSettings()
    line = trajs["line 45 deg 0.5 m/s"]
    locked = [run_once(P3, line, 14.0, Fault(wheel=w, time=4.0 + 0.03 * w), 10 + w, s)
              for w in (1, 2, 3)]
    for r, w in zip(locked, (1, 2, 3), strict=True):
        assert r.wheel == w and r.false_alarms == 0
        assert 0 < r.delay_s < 1.0 and r.bound_s is not None and r.bound_s > 0
        assert r.onset_wheel_speed == pytest.approx(abs(line.commands(P3, np.zeros(1))[0, w - 1]))
    stuck = [run_once(P3, trajs["figure-eight"], 20.0,
                      Fault(wheel=2, time=5.0, kind="stuck", value=3.0), 3, s, bound=False)]
    free = [run_once(P3, trajs["standing still"], 60.0, None, 4, s)]
    assert free[0].rest_steps == 600 and free[0].rest_undetermined == 600
    cost = {"hypotheses": 4, "step_median_us": 50.0, "step_p95_us": 80.0,
            "compiled_bank_function_us": 10.0}
    rep = summarise(locked, stuck, [(locked[0], locked[1])], [], free, cost, 0.1)
    assert rep["locked"]["confusion_true_x_decided"] == [[0, 1, 0, 0], [0, 0, 1, 0],
                                                         [0, 0, 0, 1]]
    assert rep["locked"]["isolation_rate"] == 1.0
    assert rep["fault_free"]["hours"] == pytest.approx(60.0 / 3600)
    # ten fault-free hours are required for that target: a minute is not enough
    assert rep["targets"]["zero_false_alarms_fault_free"] is False
    assert rep["targets"]["bank_update_le_0.2ms"] is True
    assert rep["stuck"]["isolated_correctly"] == 1
    rep["wall_time_s"] = 1.0
    text = format_report(rep)
    assert "NOT MET" in text and "delay median" in text
