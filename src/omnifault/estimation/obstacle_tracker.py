"""Tracking moving obstacles: one constant-velocity Kalman filter per obstacle, and forecasts.

Each obstacle's state is ``[x, y, vx, vy]`` [m, m/s]; between samples it moves at constant
velocity perturbed by a white-noise acceleration of spectral density ``q^2`` [m^2/s^3] per
axis (``q = accel_noise``: the velocity drifts by ``q`` m/s in one second, one standard
deviation), so over a time ``tau``

    F(tau) = [[I, tau I], [0, I]],   Q(tau) = q^2 [[tau^3/3 I, tau^2/2 I], [tau^2/2 I, tau I]]

(Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and Navigation*,
2001, ch. 6.2: the continuous white-noise acceleration model). The sensor gives each centre
with independent noise of ``position_std`` per axis; the update is in Joseph form, a missing
sample (a NaN row) skips it. An obstacle's first sample starts its filter at that position,
at rest, with a velocity standard deviation of ``initial_speed_std``.

:meth:`ObstacleTracker.forecast` predicts the centres over a horizon and the standard
deviation of each prediction along its most uncertain direction, in closed form:
``Sigma(tau) = P_pp + tau (P_pv + P_vp) + tau^2 P_vv + q^2 tau^3 / 3 I``. With
``mode="none"`` every stage holds the current estimate and its current uncertainty (a
reactive planner's view).

All obstacles are filtered together (arrays over the obstacles), so a step costs a few
vectorised operations whatever their number.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.model import ObstacleForecast
from omnifault.model.validation import check_dt, check_nonnegative, check_positive

FloatArray = NDArray[np.float64]

#: Prediction modes of :meth:`ObstacleTracker.forecast`.
PREDICTION_MODES: tuple[str, ...] = ("constant-velocity", "none")

#: Smallest position noise used in the measurement covariance [m] (a noise-free sensor).
MIN_POSITION_STD = 1e-4


def _largest_std(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
    """Square root of the largest eigenvalue of ``[[a, b], [b, c]]`` (elementwise)."""
    half = 0.5 * (a - c)
    lam = 0.5 * (a + c) + np.sqrt(half * half + b * b)
    return np.sqrt(np.maximum(lam, 0.0))


class ObstacleTracker:
    """Constant-velocity Kalman filters of ``M`` moving obstacles.

    Parameters
    ----------
    radii : array_like, shape (M,)
        Obstacle radii [m] (known; they are carried into the forecasts).
    dt : float
        Sample period [s]: :meth:`step` predicts over it before each update.
    position_std : float
        Sensor noise of each centre, per axis [m].
    accel_noise : float
        White-noise acceleration ``q`` [m/s^1.5] of the motion model.
    initial_speed_std : float
        Velocity standard deviation of a new track [m/s].

    Attributes
    ----------
    x : ndarray, shape (M, 4)
        Estimates ``[x, y, vx, vy]`` (NaN until an obstacle's first sample).
    P : ndarray, shape (M, 4, 4)
        Their covariances.
    y : ndarray, shape (M, 2)
        Last innovations (NaN where no update happened); ``S`` (M, 2, 2) their covariances,
        ``nis`` (M,) the normalised innovations squared.
    started : ndarray of bool, shape (M,)
        Obstacles with a track.

    Examples
    --------
    >>> trk = ObstacleTracker([0.3], dt=0.1, position_std=0.0, accel_noise=0.3)
    >>> for k in range(50):
    ...     trk.step([[0.05 * k, 1.0]])          # 0.5 m/s along x
    >>> trk.x[0].round(3).tolist()
    [2.45, 1.0, 0.5, 0.0]
    >>> f = trk.forecast(horizon=10, mode="constant-velocity")
    >>> f.centres[0, -1].round(3).tolist()        # one second ahead
    [2.95, 1.0]
    """

    def __init__(
        self,
        radii: ArrayLike,
        dt: float,
        position_std: float,
        accel_noise: float,
        initial_speed_std: float = 1.0,
    ) -> None:
        r = np.asarray(radii, dtype=float).reshape(-1)
        if not (np.isfinite(r).all() and (r > 0).all()):
            raise ValueError(f"radii must be finite numbers > 0 m, got {r.tolist()}")
        self.radii = r
        self.dt = check_dt(dt)
        self.position_std = check_nonnegative("position_std", position_std, "m")
        self.accel_noise = check_positive("accel_noise", accel_noise, "m/s^1.5")
        self.initial_speed_std = check_positive("initial_speed_std", initial_speed_std, "m/s")
        self._F = self.transition(self.dt)
        self._Q = self.process_noise(self.dt)
        sz = max(self.position_std, MIN_POSITION_STD)
        self._R = np.eye(2) * sz * sz
        self.reset()

    @property
    def count(self) -> int:
        return int(self.radii.shape[0])

    @staticmethod
    def transition(tau: float) -> FloatArray:
        """``F(tau)`` (4, 4) of the constant-velocity model."""
        F = np.eye(4)
        F[0, 2] = F[1, 3] = tau
        return F

    def process_noise(self, tau: float) -> FloatArray:
        """``Q(tau)`` (4, 4) of the white-noise acceleration over ``tau`` [s]."""
        q2 = self.accel_noise**2
        Q = np.zeros((4, 4))
        for i in (0, 1):
            Q[i, i] = q2 * tau**3 / 3.0
            Q[i, i + 2] = Q[i + 2, i] = q2 * tau**2 / 2.0
            Q[i + 2, i + 2] = q2 * tau
        return Q

    def reset(self) -> None:
        """Forget every track."""
        M = self.count
        self.x = np.full((M, 4), np.nan)
        self.P = np.zeros((M, 4, 4))
        self.y = np.full((M, 2), np.nan)
        self.S = np.zeros((M, 2, 2))
        self.nis = np.full(M, np.nan)
        self.started = np.zeros(M, dtype=bool)

    def _start(self, new: NDArray[np.bool_], z: FloatArray) -> None:
        self.x[new, :2] = z[new]
        self.x[new, 2:] = 0.0
        P0 = np.diag([self._R[0, 0], self._R[1, 1], *([self.initial_speed_std**2] * 2)])
        self.P[new] = P0
        self.started |= new

    def step(self, z: ArrayLike) -> None:
        """Predict every track over ``dt``, then update it with its sample.

        Parameters
        ----------
        z : array_like, shape (M, 2)
            Sensed centres [m]; a row with NaN is a missing sample (no update). An obstacle
            whose first sample this is starts its track here (no prediction).
        """
        zz = np.asarray(z, dtype=float).reshape(self.count, 2)
        seen = np.isfinite(zz).all(axis=1)
        old = self.started.copy()
        self.y[:] = np.nan
        self.nis[:] = np.nan
        if old.all():  # the usual step: every track runs (no copies of the subsets)
            self._predict(self.x, self.P)
            if seen.all():
                self._update_all(zz)
                return
        elif old.any():
            x, P = self.x[old], self.P[old]
            self._predict(x, P)
            self.x[old], self.P[old] = x, P
        upd = old & seen
        if upd.any():
            self._update(upd, zz)
        self._start(seen & ~old, zz)

    def _predict(self, x: FloatArray, P: FloatArray) -> None:
        """``x <- F x``, ``P <- F P F^T + Q`` in place."""
        x[:, :2] += self.dt * x[:, 2:]
        P[:] = self._F @ P @ self._F.T + self._Q

    def _update_all(self, z: FloatArray) -> None:
        """The Joseph-form update of every track: with ``H = [I 0]``,
        ``(I - K H) P (I - K H)^T = X - X_{:, :2} K^T`` for ``X = P - K P_{:2, :}``, and the
        2 x 2 innovation covariances inverted in closed form."""
        P = self.P
        S = P[:, :2, :2] + self._R
        det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
        Sinv = np.empty_like(S)
        Sinv[:, 0, 0], Sinv[:, 1, 1] = S[:, 1, 1] / det, S[:, 0, 0] / det
        Sinv[:, 0, 1], Sinv[:, 1, 0] = -S[:, 0, 1] / det, -S[:, 1, 0] / det
        K = P[:, :, :2] @ Sinv  # (M, 4, 2)
        y = z - self.x[:, :2]
        self.x += (K @ y[:, :, None])[:, :, 0]
        Kt = K.transpose(0, 2, 1)
        X = P - K @ P[:, :2, :]
        self.P = X - X[:, :, :2] @ Kt + self._R[0, 0] * (K @ Kt)
        self.y[:] = y
        self.S[:] = S
        Sy = (Sinv @ y[:, :, None])[:, :, 0]
        self.nis[:] = (y * Sy).sum(axis=1)

    def _update(self, upd: NDArray[np.bool_], z: FloatArray) -> None:
        P = self.P[upd]
        S = P[:, :2, :2] + self._R
        Sinv = np.linalg.inv(S)
        K = P[:, :, :2] @ Sinv  # (m, 4, 2)
        y = z[upd] - self.x[upd, :2]
        self.x[upd] += np.einsum("mij,mj->mi", K, y)
        A = np.eye(4)[None] - K @ np.eye(2, 4)[None]
        self.P[upd] = A @ P @ A.transpose(0, 2, 1) + K @ self._R @ K.transpose(0, 2, 1)
        self.y[upd] = y
        self.S[upd] = S
        self.nis[upd] = np.einsum("mi,mij,mj->m", y, Sinv, y)

    def position_std_now(self) -> FloatArray:
        """Standard deviation ``(M,)`` [m] of each current centre along its most uncertain
        direction (NaN without a track)."""
        P = self.P
        out = _largest_std(P[:, 0, 0], P[:, 0, 1], P[:, 1, 1])
        return np.where(self.started, out, np.nan)

    def forecast(self, horizon: int, mode: str = "constant-velocity") -> ObstacleForecast:
        """Predicted centres and their uncertainty at ``t + k dt``, ``k = 0..horizon``, of the
        obstacles with a track (in their order).

        ``mode="constant-velocity"``: along the estimated velocity, the uncertainty growing
        with the velocity's and the model's; ``"none"``: the current estimate at every stage.
        """
        if mode not in PREDICTION_MODES:
            raise ValueError(f"mode must be one of {', '.join(PREDICTION_MODES)}; got {mode!r}")
        N = int(horizon)
        if N < 0:
            raise ValueError(f"horizon must be >= 0 stages, got {horizon!r}")
        idx = np.flatnonzero(self.started)
        every = idx.size == self.count
        x = self.x if every else self.x[idx]
        P = self.P if every else self.P[idx]
        radii = self.radii if every else self.radii[idx]
        if mode == "none":
            centres = np.repeat(x[:, None, :2], N + 1, axis=1)
            sd = _largest_std(P[:, 0, 0], P[:, 0, 1], P[:, 1, 1])
            return ObstacleForecast(centres, np.repeat(sd[:, None], N + 1, axis=1), radii)
        tau = np.arange(N + 1) * self.dt
        centres = x[:, None, :2] + tau[None, :, None] * x[:, None, 2:]
        # Sigma(tau) = P_pp + tau (P_pv + P_vp) + tau^2 P_vv + q^2 tau^3 / 3 I, per entry
        lin = P[:, :2, 2:] + P[:, 2:, :2]  # P_pv + P_vp, (M, 2, 2)
        quad = P[:, 2:, 2:]
        growth = self.accel_noise**2 * tau**3 / 3.0
        t1, t2 = tau[None, :], (tau * tau)[None, :]

        def entry(i: int, j: int) -> FloatArray:
            return P[:, i, j, None] + t1 * lin[:, i, j, None] + t2 * quad[:, i, j, None]

        sigma = _largest_std(entry(0, 0) + growth, entry(0, 1), entry(1, 1) + growth)
        return ObstacleForecast(centres, sigma, radii)
