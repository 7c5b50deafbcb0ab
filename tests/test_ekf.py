"""EKF of one hypothesis: linear-KF identity, Jacobians, wrapped residuals, skipped updates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnifault.estimation import EKF
from omnifault.model import RobotParams, step_exact, wrap_angle

P3 = RobotParams()


def _fd_step(params, x5, omega, g, o, sel, dt):
    """Reference augmented step with numpy: pose by step_exact, (gamma, offset) constant."""
    base = g * omega + o
    a = base + sel * (x5[3] * omega + x5[4] - base)
    q = np.asarray(step_exact(params, x5[:3], a, dt), dtype=float)
    return np.concatenate([q, x5[3:]]), a


def _fd_jacobian(fun, x, eps=1e-6):
    f0 = fun(x)
    J = np.zeros((f0.size, x.size))
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = eps
        J[:, i] = (fun(x + dx) - fun(x - dx)) / (2 * eps)
    return J


def test_equals_linear_kalman_filter_for_rotation_in_place():
    """Rotation in place is exactly linear in the mean (F = I): the EKF must equal a textbook
    Kalman filter (standard-form covariance update) with the same Q, R."""
    dt, pose_std, wheel_std = 0.1, np.array([0.01, 0.02, 0.015]), 0.05
    f = EKF(P3, dt, pose_std=pose_std, wheel_std=wheel_std, process_noise_floor=1e-4)
    rng = np.random.default_rng(3)
    x = np.array([0.3, -0.2, 0.1])
    P = np.diag([1e-3, 2e-3, 5e-4])
    f.reset(x, P)
    R = np.diag(pose_std**2)
    omega = np.full(3, 2.5)  # equal wheel speeds: pure rotation
    rate = P3.wheel_radius / (3 * P3.body_radius) * 3 * 2.5
    for _ in range(40):
        # G = dq'/da by finite differences of the exact step at the current estimate
        G = _fd_jacobian(lambda a, xx=x: np.asarray(step_exact(P3, xx, a, dt)), omega)
        Q = G @ G.T * wheel_std**2 + np.eye(3) * 1e-8
        x_pred = x + np.array([0.0, 0.0, rate * dt])
        P_pred = P + Q
        f.predict(omega)
        np.testing.assert_allclose(f.F[:3, :3], np.eye(3), atol=1e-12)
        np.testing.assert_allclose(f.x, x_pred, atol=1e-12)
        np.testing.assert_allclose(f.P, P_pred, rtol=1e-9, atol=1e-12)
        z = x_pred + rng.normal(0, 1, 3) * pose_std
        S = P_pred + R
        K = P_pred @ np.linalg.inv(S)
        y = z - x_pred
        x = x_pred + K @ y
        P = (np.eye(3) - K) @ P_pred
        assert f.update(z)
        np.testing.assert_allclose(f.x, x, atol=1e-12)
        np.testing.assert_allclose(f.P, P, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(f.y, y, atol=1e-14)
        np.testing.assert_allclose(f.S, S, rtol=1e-10, atol=1e-12)
        nis = float(y @ np.linalg.solve(S, y))
        assert f.nis == pytest.approx(nis, rel=1e-9)
        ll = -0.5 * (nis + math.log(np.linalg.det(S)) + 3 * math.log(2 * math.pi))
        assert f.log_likelihood == pytest.approx(ll, rel=1e-10)


@pytest.mark.parametrize("n_wheels", [3, 4])
@pytest.mark.parametrize("case", range(6))
def test_jacobians_match_finite_differences(n_wheels, case):
    params = RobotParams.regular(n_wheels)
    n = params.n_wheels
    rng = np.random.default_rng(100 + case)
    dt = 0.1
    omega = rng.uniform(-8, 8, n)
    if case == 0:
        omega = np.full(n, 1e-6)  # through the series branch of the SE(2) exponential
    g = np.ones(n)
    o = np.zeros(n)
    wheel = 1 + case % n
    sel = np.zeros(n)
    sel[wheel - 1] = 1.0
    if case % 2:
        other = 1 + (wheel % n)
        g[other - 1] = rng.uniform(0, 1)
        o[other - 1] = rng.uniform(-2, 2)
    x5 = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-4, 4, 1), [rng.uniform(0, 1)],
                         [rng.uniform(-3, 3)]])
    f = EKF(params, dt, gamma=g, offset=o, estimate_wheel=wheel, wheel_std=0.05,
            process_noise_floor=0.0)
    f.reset(x5[:3])
    f._x = x5.copy()  # set the augmented state directly for the check
    f.predict(omega)
    x_ref, a = _fd_step(params, x5, omega, g, o, sel, dt)
    np.testing.assert_allclose(f._x, x_ref, atol=1e-12)
    J = _fd_jacobian(lambda v: _fd_step(params, v, omega, g, o, sel, dt)[0], x5)
    np.testing.assert_allclose(f.F, J, atol=1e-7)
    Ga = _fd_jacobian(lambda aa: np.asarray(step_exact(params, x5[:3], aa, dt)), a)
    np.testing.assert_allclose(f.Q[:3, :3], Ga @ Ga.T * 0.05**2, atol=1e-12)


def test_heading_residual_is_wrapped():
    f = EKF(P3, 0.1)
    f.reset([0.0, 0.0, math.pi - 0.01])
    f.predict(np.zeros(3))
    assert f.update([0.0, 0.0, -math.pi + 0.01])
    assert f.y[2] == pytest.approx(0.02, abs=1e-12)
    # the state stays continuous (just above pi), not wrapped
    assert f.x[2] > math.pi - 0.01
    assert float(wrap_angle(f.x[2] - (math.pi + 0.0))) == pytest.approx(0.0, abs=0.01)


@pytest.mark.parametrize("z", [None, [np.nan, 0.0, 0.0], [0.0, np.inf, 0.0]])
def test_missing_measurement_is_skipped(z):
    f = EKF(P3, 0.1)
    f.reset([1.0, 2.0, 0.5])
    f.predict([1.0, 2.0, 3.0])
    x, P = f.x, f.P
    assert not f.update(z)
    assert f.skipped_updates == 1
    np.testing.assert_array_equal(f.x, x)
    np.testing.assert_array_equal(f.P, P)
    assert np.all(np.isfinite(f.x))


def test_gamma_and_offset_are_estimated():
    """A partial wheel with varying command: the augmented EKF recovers gamma and offset."""
    dt = 0.1
    rng = np.random.default_rng(7)
    f = EKF(P3, dt, estimate_wheel=2, theta_prior=(0.0, 0.0), theta_prior_std=(0.5, 2.0))
    q = np.zeros(3)
    f.reset(q)
    for k in range(600):
        t = k * dt
        w = np.array([3 * math.sin(0.4 * t), 4 * math.cos(0.3 * t) + 1, 2 * math.sin(0.7 * t)])
        a = w.copy()
        a[1] = 0.6 * w[1] + 1.5
        q = np.asarray(step_exact(P3, q, a, dt))
        f.predict(w)
        f.update(q + rng.normal(0, 0.01, 3))
    assert f.theta[0] == pytest.approx(0.6, abs=0.03)
    assert f.theta[1] == pytest.approx(1.5, abs=0.1)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="dt"):
        EKF(P3, 0.0)
    with pytest.raises(ValueError, match="pose_std"):
        EKF(P3, 0.1, pose_std=(0.01, 0.01))
    with pytest.raises(ValueError, match="wheel_std"):
        EKF(P3, 0.1, wheel_std=-1.0)
    with pytest.raises(ValueError, match="estimate_wheel"):
        EKF(P3, 0.1, estimate_wheel=4)
    with pytest.raises(ValueError, match="gamma"):
        EKF(P3, 0.1, gamma=[1.0, 1.0])
    f = EKF(P3, 0.1)
    with pytest.raises(ValueError, match="omega_cmd"):
        f.predict([1.0, 2.0])
    with pytest.raises(ValueError, match="omega_cmd"):
        f.predict([1.0, np.nan, 2.0])
    with pytest.raises(ValueError, match="measurement"):
        f.update([1.0, 2.0])
    with pytest.raises(ValueError, match="P0"):
        f.reset(np.zeros(3), P0=-np.eye(3))
