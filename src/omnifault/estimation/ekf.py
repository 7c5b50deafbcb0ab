"""Extended Kalman filter of the pose of an omni base under one fault hypothesis (paper eq. 23-24).

Process model: the project's exact discretisation (:func:`omnifault.model.step_exact`, through
its compiled CasADi twin) with the hypothesis' fault vectors and the commanded wheel speeds.
Process noise: wheel-speed noise mapped through the kinematics, ``Q = G diag(sigma_w^2) G^T``
plus a small floor. Measurement: the pose ``[x, y, phi]`` with Gaussian noise; the heading
residual is wrapped to (-pi, pi]. Update in Joseph form.

Optionally the filter estimates the effectiveness ``gamma_j`` and stuck offset ``o_j`` [rad/s]
of one wheel as augmented states (actual speed ``gamma_j * omega_j + o_j``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.estimation._functions import NX, predict_function, update_function
from omnifault.model import RobotParams
from omnifault.model.validation import (
    check_dt,
    check_pose,
    check_pose_std,
    check_vector,
    check_wheel_std,
    measurement_or_none,
)

FloatArray = NDArray[np.float64]


class EKF:
    """EKF over ``q = [x, y, phi]`` (plus ``[gamma_j, o_j]`` when ``estimate_wheel`` is set).

    Parameters
    ----------
    params : RobotParams
        Geometry.
    dt : float
        Sample time [s]; the command passed to :meth:`predict` is held over it.
    gamma, offset : array (n,), optional
        Fault vectors of the hypothesis (default healthy: ones, zeros).
    pose_std : sequence of 3 float
        Measurement noise standard deviation [m, m, rad].
    wheel_std : float
        Wheel-speed noise [rad/s].
    estimate_wheel : int, optional
        1-based wheel whose ``gamma`` and offset are estimated (augmented state).
    theta_prior : (float, float)
        Prior mean of ``(gamma_j, o_j)`` (default locked: ``(0, 0)``).
    theta_prior_std : (float, float)
        Prior standard deviation of ``(gamma_j, o_j)``; a zero fixes that parameter.
    theta_walk_std : (float, float)
        Random-walk intensity of ``(gamma_j, o_j)`` per sqrt(second).
    process_noise_floor : float
        Standard deviation added to each pose state of Q per sample [m, rad].
    speed_error_rel : float
        Extra wheel-speed noise proportional to the command, ``speed_error_rel * |omega_i|``.

    Attributes
    ----------
    x : (3,) or (5,) state; P : covariance; F, Q : last process Jacobian and noise;
    y : (3,) last innovation; S : (3, 3) its covariance; nis : normalised innovation squared;
    log_likelihood : log N(y; 0, S); skipped_updates : missing measurements so far.

    Examples
    --------
    >>> f = EKF(RobotParams(), 0.1)
    >>> f.reset([0.0, 0.0, 0.0])
    >>> f.predict([1.0, 1.0, 1.0])  # 1 rad/s on every wheel: rotation at 0.25 rad/s
    >>> round(float(f.x[2]), 4)
    0.025
    >>> f.update([0.0, 0.0, 0.025])
    True
    """

    def __init__(
        self,
        params: RobotParams,
        dt: float,
        gamma: ArrayLike | None = None,
        offset: ArrayLike | None = None,
        pose_std: Sequence[float] = (0.01, 0.01, 0.01),
        wheel_std: float = 0.05,
        estimate_wheel: int | None = None,
        theta_prior: tuple[float, float] = (0.0, 0.0),
        theta_prior_std: tuple[float, float] = (0.5, 2.0),
        theta_walk_std: tuple[float, float] = (0.0, 0.0),
        process_noise_floor: float = 1e-4,
        speed_error_rel: float = 0.0,
    ) -> None:
        n = params.n_wheels
        self.params = params
        self.n = n
        self.dt = check_dt(dt)
        self.gamma = np.ones(n) if gamma is None else check_vector("gamma", gamma, n)
        self.offset = np.zeros(n) if offset is None else check_vector("offset", offset, n)
        self.pose_std = check_pose_std(pose_std)
        self.wheel_std = check_wheel_std(wheel_std)
        sel = np.zeros(n)
        if estimate_wheel is not None:
            if isinstance(estimate_wheel, bool) or not 1 <= int(estimate_wheel) <= n:
                raise ValueError(f"estimate_wheel must be a wheel in 1..{n}, got {estimate_wheel}")
            sel[int(estimate_wheel) - 1] = 1.0
        self.estimate_wheel = estimate_wheel
        prior = check_vector("theta_prior", theta_prior, 2)
        pstd = check_vector("theta_prior_std", theta_prior_std, 2)
        wstd = check_vector("theta_walk_std", theta_walk_std, 2)
        if np.any(pstd < 0) or np.any(wstd < 0):
            raise ValueError("theta_prior_std and theta_walk_std must be >= 0")
        if not np.isfinite(process_noise_floor) or process_noise_floor < 0:
            raise ValueError(f"process_noise_floor must be >= 0, got {process_noise_floor}")
        if not np.isfinite(speed_error_rel) or speed_error_rel < 0:
            raise ValueError(f"speed_error_rel must be >= 0, got {speed_error_rel}")
        self._rel = float(speed_error_rel)
        self._theta_prior = prior
        self._theta_var = pstd**2 if estimate_wheel is not None else np.zeros(2)
        self._pf = predict_function(params)
        self._uf = update_function()
        pb, ub = self._pf.bind(), self._uf.bind()
        self._pi, self._po, self._peval = pb.inp, pb.out, pb.evaluate
        self._ui, self._uo, self._ueval = ub.inp, ub.out, ub.evaluate
        self._pi["omega"][:] = 0.0
        self._pi["G"][0] = self.gamma
        self._pi["O"][0] = self.offset
        self._pi["Sel"][0] = sel
        self._pi["qw"][0] = self.wheel_std**2
        self._pi["qfloor"][0] = process_noise_floor**2
        self._pi["qth"][0] = wstd**2 * self.dt if estimate_wheel is not None else 0.0
        self._pi["dt"][0] = self.dt
        self._ui["r2"][0] = self.pose_std**2
        self._x = np.zeros(NX)
        self._P = np.zeros((NX, NX))
        self.F = np.eye(NX)
        self.Q = np.zeros((NX, NX))
        self.y = np.zeros(3)
        self.S = np.diag(self.pose_std**2)
        self.nis = 0.0
        self.log_likelihood = 0.0
        self.skipped_updates = 0
        self.reset(np.zeros(3))

    @property
    def dim(self) -> int:
        return NX if self.estimate_wheel is not None else 3

    @property
    def x(self) -> FloatArray:
        return self._x[: self.dim].copy()

    @property
    def P(self) -> FloatArray:
        d = self.dim
        return self._P[:d, :d].copy()

    @property
    def theta(self) -> FloatArray:
        """Estimated ``(gamma_j, o_j)`` of the estimated wheel (prior when none)."""
        return self._x[3:].copy()

    def reset(self, q0: ArrayLike, P0: ArrayLike | None = None) -> None:
        """Start from pose ``q0`` with covariance ``P0`` (3x3; default the measurement noise)."""
        q = check_pose("q0", q0)
        self._x = np.concatenate([q, self._theta_prior])
        self._P = np.zeros((NX, NX))
        if P0 is None:
            self._P[:3, :3] = np.diag(self.pose_std**2)
        else:
            p0 = np.asarray(P0, dtype=float)
            if p0.shape != (3, 3) or not np.all(np.isfinite(p0)):
                raise ValueError(f"P0 must be a finite 3x3 matrix, got shape {p0.shape}")
            if not np.allclose(p0, p0.T) or np.min(np.linalg.eigvalsh(p0)) < 0:
                raise ValueError("P0 must be symmetric positive semi-definite")
            self._P[:3, :3] = p0
        self._P[3:, 3:] = np.diag(self._theta_var)
        self.skipped_updates = 0

    def set_model(self, gamma: ArrayLike | None = None, offset: ArrayLike | None = None) -> None:
        """Change the hypothesis' fault vectors (n,) from the next prediction on."""
        self.gamma = np.ones(self.n) if gamma is None else check_vector("gamma", gamma, self.n)
        self.offset = np.zeros(self.n) if offset is None else check_vector("offset", offset, self.n)
        self._pi["G"][0] = self.gamma
        self._pi["O"][0] = self.offset

    def predict(self, omega_cmd: ArrayLike) -> None:
        """Propagate over ``dt`` with the commanded wheel speeds ``omega_cmd`` (n,) [rad/s]."""
        w = check_vector("omega_cmd", omega_cmd, self.n)
        self._pi["X"][0] = self._x
        self._pi["P"][0] = self._P.ravel(order="F")
        self._pi["omega"][0] = w
        self._pi["qw"][0] = self.wheel_std**2 + (self._rel * w) ** 2
        self._peval()
        self._x = self._po["x"][0].copy()
        self._P = self._po["P"][0].reshape(NX, NX).T.copy()
        self.F = self._po["F"][0].reshape(NX, NX).T.copy()
        self.Q = self._po["Q"][0].reshape(NX, NX).T.copy()

    def update(self, z: ArrayLike | None) -> bool:
        """Correct with the pose measurement ``z`` (3,); ``None`` or non-finite is skipped.

        Returns ``True`` when the measurement was used.
        """
        v = measurement_or_none(z)
        if v is None:
            self.skipped_updates += 1
            return False
        self._ui["x"][0] = self._x
        self._ui["P"][0] = self._P.ravel(order="F")
        self._ui["z"][0] = v
        self._ueval()
        self._x = self._uo["x"][0].copy()
        self._P = self._uo["P"][0].reshape(NX, NX).T.copy()
        self.y = self._uo["e"][0].copy()
        self.S = self._uo["S"][0].reshape(3, 3).T.copy()
        self.nis = float(self._uo["nis"][0, 0])
        self.log_likelihood = float(self._uo["ll"][0, 0])
        return True
