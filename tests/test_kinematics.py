"""Kinematics: identities, known values, the locked-wheel constraint and exact discretisation."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omnifault.model import (
    RobotParams,
    body_twist,
    casadi_kinematics,
    forward_kinematics,
    inverse_kinematics,
    mode_gamma,
    se2_exp,
    step_exact,
    step_rk4,
    wheel_matrix,
    wrap_angle,
)
from omnifault.model.kinematics import se2_coefficients

finite = st.floats(-5.0, 5.0, allow_nan=False)
angle = st.floats(-10.0, 10.0, allow_nan=False)


@st.composite
def geometries(draw: st.DrawFn) -> RobotParams:
    n = draw(st.sampled_from([3, 4, 5]))
    base = np.linspace(0, 2 * np.pi, n, endpoint=False)
    jitter = draw(st.lists(st.floats(-0.3, 0.3), min_size=n, max_size=n))
    return RobotParams(
        wheel_radius=draw(st.floats(0.01, 0.2)),
        body_radius=draw(st.floats(0.05, 0.6)),
        wheel_angles=tuple(base + np.array(jitter)),
    )


@settings(max_examples=60, deadline=None)
@given(p=geometries(), phi=angle, qd=st.lists(finite, min_size=3, max_size=3))
def test_forward_of_inverse_is_identity(p: RobotParams, phi: float, qd: list[float]) -> None:
    omega = inverse_kinematics(p, phi, np.array(qd))
    back = forward_kinematics(p, phi, omega)
    np.testing.assert_allclose(back, qd, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(phi=angle, w=st.lists(finite, min_size=3, max_size=3))
def test_inverse_of_forward_is_identity_three_wheels(phi: float, w: list[float]) -> None:
    p = RobotParams()
    np.testing.assert_allclose(inverse_kinematics(p, phi, forward_kinematics(p, phi, w)), w,
                               atol=1e-9)


def test_known_values_at_phi_zero() -> None:
    p = RobotParams()  # r = 0.05, L = 0.2, angles 0, 120, 240 deg
    S = wheel_matrix(p, 0.0)
    s3 = math.sqrt(3) / 2
    np.testing.assert_allclose(S, [[0, 1, 0.2], [-s3, -0.5, 0.2], [s3, -0.5, 0.2]], atol=1e-15)
    # paper eq. 9: qdot = (2r/3) [[-sin th_i], [cos th_i], [1/(2L)]] omega
    th = np.array(p.wheel_angles)
    J = (2 * p.wheel_radius / 3) * np.vstack([-np.sin(th), np.cos(th), np.full(3, 1 / (2 * 0.2))])
    for w in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [2.0, -1.0, 0.5]):
        np.testing.assert_allclose(forward_kinematics(p, 0.0, np.array(w, float)),
                                   J @ np.array(w, float), atol=1e-15)
    # equal wheel speeds spin in place: phidot = r w / L
    np.testing.assert_allclose(forward_kinematics(p, 0.3, np.ones(3)), [0, 0, 0.25], atol=1e-15)


def test_four_wheel_base_pseudo_inverse() -> None:
    p = RobotParams.regular(4)
    omega = inverse_kinematics(p, 0.4, np.array([0.3, -0.1, 0.2]))
    np.testing.assert_allclose(forward_kinematics(p, 0.4, omega), [0.3, -0.1, 0.2], atol=1e-12)
    np.testing.assert_allclose(p.S_body_pinv, np.linalg.pinv(p.S_body))


@settings(max_examples=50, deadline=None)
@given(phi=angle, w=st.lists(finite, min_size=3, max_size=3), j=st.integers(1, 3))
def test_locked_wheel_satisfies_nonholonomic_constraint(phi: float, w: list[float],
                                                        j: int) -> None:
    p = RobotParams()
    qd = forward_kinematics(p, phi, np.array(w), mode_gamma(j))
    rim = wheel_matrix(p, phi) @ qd
    assert abs(rim[j - 1]) < 1e-12
    # the other wheels still get exactly what was commanded
    others = [i for i in range(3) if i != j - 1]
    np.testing.assert_allclose(rim[others] / p.wheel_radius, np.array(w)[others], atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(q=st.lists(finite, min_size=3, max_size=3), w=st.lists(finite, min_size=3, max_size=3),
       dt=st.floats(0.01, 0.5))
def test_exact_step_matches_fine_rk4(q: list[float], w: list[float], dt: float) -> None:
    p = RobotParams()
    exact = step_exact(p, np.array(q), np.array(w), dt)
    fine = step_rk4(p, np.array(q), np.array(w), dt, substeps=400)
    np.testing.assert_allclose(exact, fine, atol=1e-10)


def test_rk4_single_step_is_not_exact() -> None:
    # a fast turn: one RK4 step has a visible error, the exponential map does not
    p = RobotParams()
    q, w, dt = np.zeros(3), np.array([20.0, -5.0, 12.0]), 0.5
    err = np.abs(step_rk4(p, q, w, dt) - step_rk4(p, q, w, dt, substeps=1000)).max()
    assert err > 1e-5
    assert np.abs(step_exact(p, q, w, dt) - step_rk4(p, q, w, dt, substeps=1000)).max() < 1e-10


def test_pure_rotation_closed_form() -> None:
    p = RobotParams()
    w = 4.0
    q = step_exact(p, np.array([1.0, 2.0, 0.5]), np.full(3, w), 0.3)
    np.testing.assert_allclose(q, [1.0, 2.0, 0.5 + p.wheel_radius * w / p.body_radius * 0.3],
                               atol=1e-15)


def test_pure_translation_closed_form() -> None:
    p = RobotParams()
    phi = 0.7
    v = np.array([0.4, -0.3, 0.0])
    omega = inverse_kinematics(p, phi, v)
    q = step_exact(p, np.array([0.0, 0.0, phi]), omega, 2.0)
    np.testing.assert_allclose(q, [0.8, -0.6, phi], atol=1e-12)


def test_constant_twist_arc_closed_form() -> None:
    # body twist (v, 0, w): a circle of radius v / w
    xi = np.array([0.5, 0.0, 0.25])
    q = se2_exp(np.zeros(3), xi, np.pi / 0.25)  # half a turn
    np.testing.assert_allclose(q, [0.0, 2 * 0.5 / 0.25, np.pi], atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 1e-12, 1e-8, 9.9e-5, 1.01e-4, 1e-3, 0.5, -2.0])
def test_se2_coefficients_smooth_through_zero(theta: float) -> None:
    a, b = se2_coefficients(theta)
    if theta == 0.0:
        assert (a, b) == (1.0, 0.0)
    else:
        # compare with high-precision evaluation
        import mpmath

        mpmath.mp.dps = 40
        t = mpmath.mpf(theta)
        assert abs(a - float(mpmath.sin(t) / t)) < 1e-16
        assert abs(b - float((1 - mpmath.cos(t)) / t)) < 1e-16


def test_casadi_twin_equals_numpy_and_is_differentiable_at_zero_rotation() -> None:
    p = RobotParams()
    k = casadi_kinematics(p)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, w = rng.normal(size=3), rng.normal(size=3) * 5
        g, o = rng.uniform(0, 1, 3), rng.normal(size=3)
        np.testing.assert_allclose(np.array(k.step(q, w, g, o, 0.1)).ravel(),
                                   step_exact(p, q, w, 0.1, g, o), atol=1e-13)
    # zero rotation rate: a pure translation command; Jacobians finite and correct
    q = np.array([0.0, 0.0, 0.2])
    w = inverse_kinematics(p, 0.2, np.array([0.3, 0.1, 0.0]))
    qn, F, G = (np.array(v) for v in k.step_jacobians(q, w, np.ones(3), np.zeros(3), 0.1))
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(G))
    eps = 1e-6
    G_fd = np.column_stack([
        (step_exact(p, q, w + eps * e, 0.1) - step_exact(p, q, w - eps * e, 0.1)) / (2 * eps)
        for e in np.eye(3)
    ])
    np.testing.assert_allclose(G, G_fd, atol=1e-8)


def test_symbolic_and_numeric_share_one_definition() -> None:
    p = RobotParams()
    phi = ca.SX.sym("phi")
    w = ca.SX.sym("w", 3)
    f = ca.Function("f", [phi, w], [forward_kinematics(p, phi, w)])
    np.testing.assert_allclose(np.array(f(0.9, [1, 2, 3])).ravel(),
                               forward_kinematics(p, 0.9, np.array([1.0, 2.0, 3.0])), atol=1e-15)
    np.testing.assert_allclose(body_twist(p, np.ones(3)), [0, 0, 0.25], atol=1e-15)


def test_wrap_angle() -> None:
    assert wrap_angle(np.pi) == pytest.approx(np.pi)
    assert wrap_angle(-np.pi) == pytest.approx(np.pi)
    assert wrap_angle(np.radians(179) - np.radians(-179)) == pytest.approx(np.radians(-2))
    x = ca.SX.sym("x")
    assert float(ca.Function("w", [x], [wrap_angle(x)])(7.0)) == pytest.approx(7 - 2 * np.pi)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"wheel_radius": 0.0}, "wheel_radius"),
        ({"wheel_radius": -0.1}, "wheel_radius"),
        ({"body_radius": 0.0}, "body_radius"),
        ({"body_radius": float("nan")}, "body_radius"),
        ({"wheel_radius": float("nan")}, "wheel_radius"),
        ({"max_wheel_speed": 0.0}, "max_wheel_speed"),
        ({"max_wheel_speed": float("inf")}, "max_wheel_speed"),
        ({"wheel_angles": (0.0, 1.0)}, "at least 3 wheels"),
        ({"wheel_angles": (0.0, 0.0, 0.0)}, "rank-deficient"),
        ({"wheel_angles": (0.0, np.pi, 0.0)}, "rank-deficient"),
        ({"wheel_angles": (0.0, float("nan"), 1.0)}, "wheel_angles[1]"),
    ],
)
def test_bad_geometry_rejected(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        RobotParams(**kwargs)  # type: ignore[arg-type]


def test_regular_needs_three_wheels() -> None:
    with pytest.raises(ValueError, match="n_wheels"):
        RobotParams.regular(2)
