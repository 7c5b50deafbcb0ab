"""Kinematics of an N-wheel omnidirectional base, written once for NumPy and CasADi.

Conventions
-----------
* Pose ``q = [x, y, phi]`` in the world frame, metres and radians. ``phi`` is kept continuous
  (not wrapped) in the state; compare angles with :func:`wrap_angle`.
* ``R_phi`` (paper eq. 3) maps world-frame vectors into the moving (body) frame.
* Wheel matrix ``S(phi)`` (paper eq. 6): row ``i`` is ``[-sin(phi+theta_i), cos(phi+theta_i), L]``
  so that wheel rim speeds are ``v = S(phi) qdot`` and wheel speeds ``omega = v / r``.
  It factors as ``S(phi) = S_b R_phi`` with the constant body matrix ``S_b = S(0)``. Hence
  ``S(phi)^+ = R_phi^T S_b^+`` and the body twist ``xi = r S_b^+ (gamma * omega + offset)`` does not
  depend on the pose: with wheel speeds held over a step the body twist is constant and the exact
  pose update is the SE(2) exponential (:func:`se2_exp`).
* Fault model (paper eq. 20-21, extended): actual wheel speeds are ``gamma * omega + offset``;
  ``gamma_j = 0`` locks wheel ``j``, ``gamma_j in (0, 1)`` is a partial loss, ``gamma_j = 0`` with
  ``offset_j != 0`` is a wheel stuck at a speed.

Every function accepts NumPy arrays or CasADi ``SX``/``MX`` values and returns the same kind, so
the NMPC, the Kalman filters and the simulator all evaluate these very equations.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.model.geometry import Wheel, mecanum_wheels, radial_omni_wheels, wheel_row
from omnifault.model.validation import check_finite

FloatArray = NDArray[np.float64]

#: Below this |phi_dot * dt| the SE(2) exponential uses its Taylor series.
SERIES_THRESHOLD = 1e-4


def _is_symbolic(*values: Any) -> bool:
    return any(isinstance(v, ca.SX | ca.MX) for v in values)


def _vec(values: list[Any], symbolic: bool) -> Any:
    return ca.vertcat(*values) if symbolic else np.array(values, dtype=float)


def _sin(a: Any) -> Any:
    return ca.sin(a) if _is_symbolic(a) else np.sin(a)


def _cos(a: Any) -> Any:
    return ca.cos(a) if _is_symbolic(a) else np.cos(a)


def _matvec(matrix: FloatArray, v: Any) -> Any:
    """Constant numeric matrix times a NumPy or CasADi vector."""
    if _is_symbolic(v):
        return ca.mtimes(ca.DM(matrix), v)
    return matrix @ np.asarray(v, dtype=float)


#: Named geometries of :meth:`RobotParams.preset` and the fields each one takes.
PRESETS: dict[str, tuple[str, ...]] = {
    "omni3": ("wheel_radius", "body_radius", "max_wheel_speed", "max_wheel_accel"),
    "omni4-plus": ("wheel_radius", "body_radius", "max_wheel_speed", "max_wheel_accel"),
    "omni4-x": ("wheel_radius", "body_radius", "max_wheel_speed", "max_wheel_accel"),
    "mecanum4": ("lx", "ly", "wheel_radius", "max_wheel_speed", "max_wheel_accel"),
}
_PRESET_ANGLES_DEG = {
    "omni3": (0.0, 120.0, 240.0), "omni4-plus": (0.0, 90.0, 180.0, 270.0),
    "omni4-x": (45.0, 135.0, 225.0, 315.0),
}
#: Half wheelbase and half track [m] of the ``mecanum4`` preset.
MECANUM_LX, MECANUM_LY = 0.20, 0.15
#: Fields that a general (wheel list) geometry derives from its wheels.
_DERIVED = ("wheel_radius", "body_radius", "wheel_angles", "max_wheel_speed")


def wrap_angle(a: Any) -> Any:
    """Wrap an angle (or array of angles) to (-pi, pi].

    Smooth almost everywhere for CasADi inputs (``atan2(sin a, cos a)``).

    >>> float(wrap_angle(3 * np.pi / 2))
    -1.5707963267948966
    """
    if _is_symbolic(a):
        return ca.atan2(ca.sin(a), ca.cos(a))
    w = np.arctan2(np.sin(a), np.cos(a))
    # arctan2 returns -pi for the branch point; (-pi, pi] wants +pi
    return np.where(np.isclose(w, -np.pi, rtol=0.0, atol=1e-15), np.pi, w)


@dataclass(frozen=True)
class RobotParams:
    """Geometry and limits of an N-wheel omnidirectional base.

    Two forms. The *radial* form (the default) is the paper's: omni wheels of one radius at
    one body radius ``L`` and mounting angles ``theta_i``, driving tangentially. The *general*
    form lists the wheels (:class:`omnifault.model.geometry.Wheel`: position, drive direction,
    roller angle, radius, speed limit), for mecanum and other bases; ``wheel_radius``,
    ``body_radius``, ``wheel_angles`` and ``max_wheel_speed`` are then derived from the wheels
    (mean radius, farthest contact, contact bearings, smallest limit) and serve the figures and
    the NMPC's common bound. :meth:`preset` builds the named ones.

    In both forms ``S_body = wheel_radius * J`` where ``omega = J xi`` maps the body twist
    ``xi = [vx, vy, w]`` to the wheel speeds (:func:`omnifault.model.geometry.wheel_row`); for
    the radial form it is the paper's ``S_b`` with rows ``[-sin theta_i, cos theta_i, L]``.

    Parameters
    ----------
    wheel_radius : float
        Wheel radius ``r`` [m], > 0.
    body_radius : float
        Distance ``L`` from the body centre to each wheel contact [m], > 0.
    wheel_angles : tuple of float
        Mounting angles ``theta_i`` [rad] of the N >= 3 wheels, measured from the body x axis.
    max_wheel_speed : float
        Bound on each wheel's angular speed [rad/s], > 0.
    max_wheel_accel : float or None
        Bound on each wheel's angular acceleration [rad/s^2], > 0 (``None``: unbounded). The
        NMPC keeps every planned change of command within ``max_wheel_accel * dt`` per step and
        the plants' motors cannot change speed faster.
    wheels : tuple of Wheel, optional
        The general form (N >= 3 wheels); ``None``: the radial form.

    Examples
    --------
    >>> RobotParams().n_wheels
    3
    >>> RobotParams.regular(4).wheel_angles_deg
    (0.0, 90.0, 180.0, 270.0)
    >>> RobotParams.preset("mecanum4").J.round(9).tolist()[0]
    [20.0, -20.0, -7.0]
    """

    wheel_radius: float = 0.05
    body_radius: float = 0.20
    wheel_angles: tuple[float, ...] = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
    max_wheel_speed: float = 20.0
    max_wheel_accel: float | None = None
    wheels: tuple[Wheel, ...] | None = None
    S_body: FloatArray = field(init=False, repr=False, compare=False)
    S_body_pinv: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.wheels is not None:
            self._derive_from_wheels()
        check_finite("wheel_radius", self.wheel_radius)
        check_finite("body_radius", self.body_radius)
        check_finite("max_wheel_speed", self.max_wheel_speed)
        if self.wheel_radius <= 0:
            raise ValueError(f"wheel_radius must be > 0 m, got {self.wheel_radius}")
        if self.body_radius <= 0:
            raise ValueError(f"body_radius must be > 0 m, got {self.body_radius}")
        if self.max_wheel_speed <= 0:
            raise ValueError(f"max_wheel_speed must be > 0 rad/s, got {self.max_wheel_speed}")
        if self.max_wheel_accel is not None:
            check_finite("max_wheel_accel", self.max_wheel_accel)
            if self.max_wheel_accel <= 0:
                raise ValueError(
                    f"max_wheel_accel must be > 0 rad/s^2 or None, got {self.max_wheel_accel}"
                )
        angles = tuple(float(a) for a in self.wheel_angles)
        if len(angles) < 3:
            raise ValueError(
                f"wheel_angles must list at least 3 wheels, got {len(angles)}: {angles}"
            )
        for i, a in enumerate(angles):
            check_finite(f"wheel_angles[{i}]", a)
        object.__setattr__(self, "wheel_angles", angles)
        th = np.array(angles)
        if self.wheels is None:
            S_b = np.column_stack([-np.sin(th), np.cos(th), np.full(th.shape, self.body_radius)])
        else:
            S_b = self.wheel_radius * np.array(
                [wheel_row(w.x, w.y, w.drive_angle, w.roller_angle, w.radius) for w in self.wheels]
            )
        sv = np.linalg.svd(S_b, compute_uv=False)
        if sv[-1] < 1e-9 * max(sv[0], 1.0):
            what = (
                f"wheel_angles {np.degrees(th).round(3).tolist()} deg" if self.wheels is None
                else "the wheels' positions, drive and roller angles"
            )
            raise ValueError(
                f"{what} make the wheel matrix S rank-deficient (singular values "
                f"{sv.round(6).tolist()}); the base could not move in every direction"
            )
        S_b.setflags(write=False)
        pinv = np.linalg.pinv(S_b)
        pinv.setflags(write=False)
        object.__setattr__(self, "S_body", S_b)
        object.__setattr__(self, "S_body_pinv", pinv)

    def _derive_from_wheels(self) -> None:
        wheels = tuple(self.wheels or ())
        if len(wheels) < 3:
            raise ValueError(f"wheels must list at least 3 wheels, got {len(wheels)}")
        for i, w in enumerate(wheels):
            if not isinstance(w, Wheel):
                raise ValueError(f"wheels[{i}] must be a Wheel, got {type(w).__name__}")
            w.check(f"wheels[{i}]")
        derived: dict[str, Any] = {
            "wheel_radius": float(np.mean([w.radius for w in wheels])),
            "body_radius": max(math.hypot(w.x, w.y) for w in wheels),
            "wheel_angles": tuple(math.atan2(w.y, w.x) for w in wheels),
            "max_wheel_speed": min(w.max_speed for w in wheels),
        }
        defaults = {f.name: f.default for f in dataclasses.fields(RobotParams)}
        for name in _DERIVED:
            given = getattr(self, name)
            if name == "wheel_angles":
                given = tuple(float(a) for a in given)
            if given != defaults[name] and given != derived[name]:
                raise ValueError(
                    f"{name} = {given!r} conflicts with the wheels, which give "
                    f"{derived[name]!r}: set it on the wheels instead"
                )
        object.__setattr__(self, "wheels", wheels)
        for name, value in derived.items():
            object.__setattr__(self, name, value)

    @classmethod
    def from_wheels(
        cls, wheels: tuple[Wheel, ...] | list[Wheel], max_wheel_accel: float | None = None
    ) -> RobotParams:
        """The general form: a base with these wheels."""
        return cls(wheels=tuple(wheels), max_wheel_accel=max_wheel_accel)

    @classmethod
    def preset(cls, name: str, **overrides: float | None) -> RobotParams:
        """A named geometry, with any of its fields overridden.

        ``omni3`` (the default ``RobotParams()``), ``omni4-plus`` (omni wheels at 0, 90, 180,
        270 deg), ``omni4-x`` (at 45, 135, 225, 315 deg), each with ``wheel_radius``,
        ``body_radius``, ``max_wheel_speed``, ``max_wheel_accel``; ``mecanum4``
        (:func:`omnifault.model.geometry.mecanum_wheels`) with ``lx`` (half wheelbase, 0.20 m),
        ``ly`` (half track, 0.15 m), ``wheel_radius``, ``max_wheel_speed``, ``max_wheel_accel``.
        """
        if name not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}; got {name!r}")
        unknown = sorted(set(overrides) - set(PRESETS[name]))
        if unknown:
            raise ValueError(
                f"preset {name} takes {', '.join(PRESETS[name])}; got {', '.join(unknown)}"
            )
        opts = {k: v for k, v in overrides.items() if v is not None or k == "max_wheel_accel"}
        if name != "mecanum4":
            return cls.from_degrees(_PRESET_ANGLES_DEG[name], **opts)
        lx = float(opts.pop("lx", MECANUM_LX) or 0.0)
        ly = float(opts.pop("ly", MECANUM_LY) or 0.0)
        for label, v in (("lx", lx), ("ly", ly)):
            check_finite(label, v)
            if v <= 0:
                raise ValueError(f"{label} must be > 0 m, got {v}")
        r = float(opts.pop("wheel_radius", 0.05) or 0.0)
        top = float(opts.pop("max_wheel_speed", 20.0) or 0.0)
        for label, v in (("wheel_radius", r), ("max_wheel_speed", top)):
            check_finite(label, v)
            if v <= 0:
                raise ValueError(f"{label} must be > 0, got {v}")
        accel = opts.pop("max_wheel_accel", None)
        return cls.from_wheels(mecanum_wheels(lx, ly, r, top), max_wheel_accel=accel)

    def as_wheels(self) -> tuple[Wheel, ...]:
        """The wheels of either form (the radial form's written out)."""
        if self.wheels is not None:
            return self.wheels
        return radial_omni_wheels(
            self.wheel_angles, self.body_radius, self.wheel_radius, self.max_wheel_speed
        )

    @property
    def J(self) -> FloatArray:
        """``omega = J xi``: wheel speeds [rad/s] of a body twist (N x 3), ``S_body / r``."""
        return self.S_body / self.wheel_radius

    @property
    def wheel_speed_limits(self) -> FloatArray:
        """Each wheel's speed bound [rad/s], (N,)."""
        if self.wheels is None:
            return np.full(self.n_wheels, self.max_wheel_speed)
        return np.array([w.max_speed for w in self.wheels])

    @classmethod
    def regular(cls, n_wheels: int = 3, **kwargs: float) -> RobotParams:
        """Evenly spaced wheels starting at 0 rad."""
        if n_wheels < 3:
            raise ValueError(f"n_wheels must be >= 3, got {n_wheels}")
        angles = tuple(2.0 * math.pi * i / n_wheels for i in range(n_wheels))
        return cls(wheel_angles=angles, **kwargs)  # type: ignore[arg-type]

    @classmethod
    def from_degrees(cls, wheel_angles_deg: ArrayLike, **kwargs: float | None) -> RobotParams:
        angles = tuple(math.radians(float(a)) for a in np.atleast_1d(wheel_angles_deg))
        return cls(wheel_angles=angles, **kwargs)  # type: ignore[arg-type]

    @property
    def n_wheels(self) -> int:
        return len(self.wheel_angles)

    @property
    def wheel_angles_deg(self) -> tuple[float, ...]:
        return tuple(round(math.degrees(a), 9) for a in self.wheel_angles)

    def scaled(self, radius_factor: float = 1.0, body_factor: float = 1.0) -> RobotParams:
        """A copy with r and L multiplied (model-mismatch studies); in the general form every
        wheel's radius and contact position."""
        if self.wheels is not None:
            return RobotParams.from_wheels(
                [dataclasses.replace(w, x=w.x * body_factor, y=w.y * body_factor,
                                     radius=w.radius * radius_factor) for w in self.wheels],
                max_wheel_accel=self.max_wheel_accel,
            )  # fmt: skip
        return RobotParams(
            wheel_radius=self.wheel_radius * radius_factor,
            body_radius=self.body_radius * body_factor,
            wheel_angles=self.wheel_angles,
            max_wheel_speed=self.max_wheel_speed,
            max_wheel_accel=self.max_wheel_accel,
        )


def rotation(phi: Any) -> Any:
    """``R_phi`` of paper eq. 3: world-frame vector -> body-frame vector (3x3)."""
    c, s = _cos(phi), _sin(phi)
    if _is_symbolic(phi):
        return ca.vertcat(ca.horzcat(c, s, 0), ca.horzcat(-s, c, 0), ca.horzcat(0, 0, 1))
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def wheel_matrix(params: RobotParams, phi: Any) -> Any:
    """``S(phi) = S_b R_phi`` (N x 3), paper eq. 6."""
    if _is_symbolic(phi):
        return ca.mtimes(ca.DM(params.S_body), rotation(phi))
    return params.S_body @ rotation(phi)


def world_to_body(phi: Any, v: Any) -> Any:
    """Rotate a world-frame twist ``[xdot, ydot, phidot]`` into the body frame."""
    c, s = _cos(phi), _sin(phi)
    return _vec([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]], _is_symbolic(phi, v))


def body_to_world(phi: Any, xi: Any) -> Any:
    """Rotate a body-frame twist ``[vx, vy, w]`` into the world frame (``R_phi^T xi``)."""
    c, s = _cos(phi), _sin(phi)
    return _vec([c * xi[0] - s * xi[1], s * xi[0] + c * xi[1], xi[2]], _is_symbolic(phi, xi))


def inverse_kinematics(params: RobotParams, phi: Any, qdot: Any) -> Any:
    """Wheel speeds ``omega = S(phi) qdot / r`` [rad/s] for a world-frame velocity ``qdot``."""
    return _matvec(params.S_body / params.wheel_radius, world_to_body(phi, qdot))


def actual_wheel_speeds(omega: Any, gamma: Any = None, offset: Any = None) -> Any:
    """Wheel speeds after the fault: ``gamma * omega + offset`` (element-wise)."""
    out = omega
    if gamma is not None:
        out = out * gamma
    if offset is not None:
        out = out + offset
    return out


def body_twist(
    params: RobotParams, omega: Any, gamma: Any = None, offset: Any = None, mix: Any = None
) -> Any:
    """Body-frame twist ``xi = r S_b^+ (gamma * omega + offset)`` = ``[vx, vy, w]``.

    ``mix`` (N x N, optional) first maps the actual wheel speeds ``a`` to ``mix a``: with
    :func:`omnifault.model.wheel_mix` this is the failed-wheel model of a base with more than
    three wheels (a locked wheel's rolling constraint held exactly).
    """
    w = actual_wheel_speeds(omega, gamma, offset)
    if mix is not None:
        w = ca.mtimes(mix, w) if _is_symbolic(w, mix) else np.asarray(mix) @ w
    return _matvec(params.wheel_radius * params.S_body_pinv, w)


def calibrated_twist(
    params: RobotParams, wheel_speeds: Any, wheel_scale: Any, yaw_scale: Any
) -> Any:
    """Body twist of a robot whose wheels and body are off from ``params``.

    ``wheel_scale`` (N,) is each wheel's true over nominal radius and ``yaw_scale`` the nominal
    over true body radius ``L / L_true``: the twist is
    ``diag(1, 1, yaw_scale) r S_b^+ (wheel_scale * wheel_speeds)``, exact for any N because
    ``S_b(lambda L)^+ = diag(1, 1, 1 / lambda) S_b(L)^+``.
    """
    xi = body_twist(params, wheel_speeds * wheel_scale)
    return _vec([xi[0], xi[1], xi[2] * yaw_scale], _is_symbolic(xi, yaw_scale))


def forward_kinematics(
    params: RobotParams, phi: Any, omega: Any, gamma: Any = None, offset: Any = None
) -> Any:
    """World-frame velocity ``qdot = r S(phi)^+ (gamma * omega + offset)`` (paper eq. 8-9).

    ``S^+`` is the inverse for three wheels and the least-squares pseudo-inverse for N > 3.
    """
    return body_to_world(phi, body_twist(params, omega, gamma, offset))


def se2_coefficients(theta: Any) -> tuple[Any, Any]:
    """``(sin(t)/t, (1 - cos(t))/t)``, exact and smooth through ``t = 0``.

    ``1 - cos t`` is written ``2 sin^2(t/2)`` so there is no cancellation; at
    ``|t| < SERIES_THRESHOLD`` the Taylor series is used (error below 1e-17).
    """
    if _is_symbolic(theta):
        small = ca.fabs(theta) < SERIES_THRESHOLD
        ts = ca.if_else(small, 1.0, theta)
        a = ca.if_else(small, 1.0 - theta**2 / 6.0, ca.sin(ts) / ts)
        b = ca.if_else(small, theta / 2.0 - theta**3 / 24.0, 2.0 * ca.sin(ts / 2.0) ** 2 / ts)
        return a, b
    t = np.asarray(theta, dtype=float)
    small = np.abs(t) < SERIES_THRESHOLD
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t**2 / 6.0, np.sin(ts) / ts)
    b = np.where(small, t / 2.0 - t**3 / 24.0, 2.0 * np.sin(ts / 2.0) ** 2 / ts)
    if a.ndim == 0:
        return float(a), float(b)
    return a, b


def _se2_exp_float(q: FloatArray, xi: FloatArray, dt: float) -> FloatArray:
    """:func:`se2_exp` for one pose and one twist in plain floats (the same operations in the
    same order, with ``math`` instead of array functions: the plant and the controllers call it
    every step, where the array path costs tens of microseconds)."""
    x, y, phi = float(q[0]), float(q[1]), float(q[2])
    vx, vy, w = float(xi[0]), float(xi[1]), float(xi[2])
    theta = w * dt
    if abs(theta) < SERIES_THRESHOLD:
        a = 1.0 - theta**2 / 6.0
        b = theta / 2.0 - theta**3 / 24.0
    else:
        a = math.sin(theta) / theta
        b = 2.0 * math.sin(theta / 2.0) ** 2 / theta
    dxb = (a * vx - b * vy) * dt
    dyb = (b * vx + a * vy) * dt
    c, s = math.cos(phi), math.sin(phi)
    return np.array([x + c * dxb - s * dyb, y + s * dxb + c * dyb, phi + theta])


def se2_exp(q: Any, xi: Any, dt: Any) -> Any:
    """Pose after moving with the constant body twist ``xi`` for ``dt`` seconds (exact)."""
    if (
        isinstance(q, np.ndarray) and q.shape == (3,)
        and isinstance(xi, np.ndarray) and xi.shape == (3,)
        and isinstance(dt, float | int)
    ):  # fmt: skip
        return _se2_exp_float(q, xi, float(dt))
    theta = xi[2] * dt
    a, b = se2_coefficients(theta)
    dxb = (a * xi[0] - b * xi[1]) * dt
    dyb = (b * xi[0] + a * xi[1]) * dt
    c, s = _cos(q[2]), _sin(q[2])
    return _vec(
        [q[0] + c * dxb - s * dyb, q[1] + s * dxb + c * dyb, q[2] + theta],
        _is_symbolic(q, xi, dt),
    )


def step_exact(
    params: RobotParams,
    q: Any,
    omega: Any,
    dt: Any,
    gamma: Any = None,
    offset: Any = None,
    mix: Any = None,
) -> Any:
    """Exact discrete pose update with wheel speeds held constant over ``dt`` (``mix``: see
    :func:`body_twist`)."""
    return se2_exp(q, body_twist(params, omega, gamma, offset, mix), dt)


def step_rk4(
    params: RobotParams,
    q: Any,
    omega: Any,
    dt: float,
    gamma: Any = None,
    offset: Any = None,
    substeps: int = 1,
) -> Any:
    """Classical Runge-Kutta 4 on ``qdot = forward_kinematics(...)`` with ``substeps`` steps."""
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    xi = body_twist(params, omega, gamma, offset)
    h = dt / substeps
    sym = _is_symbolic(q, omega)

    def f(state: Any) -> Any:
        return body_to_world(state[2], xi)

    x = q if sym else np.asarray(q, dtype=float)
    for _ in range(substeps):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@dataclass(frozen=True)
class CasadiKinematics:
    """Compiled CasADi ``Function``s of the same equations (built once per geometry).

    Attributes
    ----------
    step : casadi.Function
        ``(q[3], omega[N], gamma[N], offset[N], dt) -> q_next[3]``, exact discretisation.
    qdot : casadi.Function
        ``(q[3], omega[N], gamma[N], offset[N]) -> qdot[3]``.
    step_jacobians : casadi.Function
        ``(q, omega, gamma, offset, dt) -> (q_next, dq_next/dq [3x3], dq_next/domega [3xN])``.
    calibrated_jacobians : casadi.Function
        ``(q, a, wheel_scale[N], yaw_scale, dt) -> (q_next, dq_next/dq, dq_next/da,
        dq_next/d[wheel_scale, yaw_scale] [3x(N+1)])`` for actual wheel speeds ``a`` of a robot
        off from its model (:func:`calibrated_twist`).
    """

    params: RobotParams
    step: ca.Function
    qdot: ca.Function
    step_jacobians: ca.Function
    calibrated_jacobians: ca.Function


def casadi_kinematics(params: RobotParams) -> CasadiKinematics:
    """Build the CasADi twins of :func:`step_exact` and :func:`forward_kinematics`."""
    n = params.n_wheels
    q = ca.SX.sym("q", 3)
    w = ca.SX.sym("omega", n)
    g = ca.SX.sym("gamma", n)
    o = ca.SX.sym("offset", n)
    dt = ca.SX.sym("dt")
    qn = step_exact(params, q, w, dt, g, o)
    qd = forward_kinematics(params, q[2], w, g, o)
    names = ["q", "omega", "gamma", "offset", "dt"]
    step = ca.Function("omni_step", [q, w, g, o, dt], [qn], names, ["q_next"])
    qdot = ca.Function("omni_qdot", [q, w, g, o], [qd], names[:4], ["qdot"])
    jac = ca.Function(
        "omni_step_jac",
        [q, w, g, o, dt],
        [qn, ca.jacobian(qn, q), ca.jacobian(qn, w)],
        names,
        ["q_next", "F", "G"],
    )
    k = ca.SX.sym("wheel_scale", n)
    b = ca.SX.sym("yaw_scale")
    qc = se2_exp(q, calibrated_twist(params, w, k, b), dt)
    cal = ca.Function(
        "omni_step_calibrated_jac",
        [q, w, k, b, dt],
        [qc, ca.jacobian(qc, q), ca.jacobian(qc, w), ca.jacobian(qc, ca.vertcat(k, b))],
        ["q", "a", "wheel_scale", "yaw_scale", "dt"],
        ["q_next", "F", "G", "C"],
    )
    return CasadiKinematics(
        params=params, step=step, qdot=qdot, step_jacobians=jac, calibrated_jacobians=cal
    )
