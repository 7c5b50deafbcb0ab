"""Blindness: the divergence between hypotheses that planned commands will give, forward in time.

:mod:`.bound` looks back: over a recorded run, the expected log-likelihood ratio of the true
fault against each alternative is the sum of the per-sample KL divergences between the
predicted measurement densities of linearised Kalman filters that see the same poses. The same
recursion run over *planned* commands (the NMPC's plan, a designed manoeuvre) from the current
estimate says how much evidence the robot will gather: for a pair (the decided model, wheel
``j`` failed) whose divergence stays below the decision's ``h`` nats for ``window_s`` seconds,
the robot is blind to that fault. Same noise model as the bound (wheel-speed noise and the
floor; the detector's allowances for model error left out), so the forecast over commands that
are then executed equals the bound's divergence over the recorded run, up to the poses (the
plan's against the estimates; only the heading enters, through the rotation of the twists).

Cost: the prediction differences are batched over the horizon with NumPy (exact steps on
arrays), the recursion is the bound's compiled chunk (:data:`.bound.CHUNK_STEPS` samples per
call). About 60-100 microseconds for a 20-step horizon and three alternatives.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.estimation.bound import _prediction_differences, _recursion
from omnifault.estimation.detector import FaultDetector
from omnifault.estimation.history import HistoryView
from omnifault.estimation.robust import CommandChangeNoise
from omnifault.estimation.settings import DetectorSettings
from omnifault.model import RobotParams, step_exact

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DivergenceForecast:
    """Predicted evidence between the reference model and each alternative.

    Attributes
    ----------
    t : (N,) array
        End of each planned step, from now [s].
    cumulative : (N, A) array
        Expected log-likelihood ratio [nats] accumulated up to that step, per alternative.
    labels : tuple of str
        The alternatives (``"wheel 2"``, ``"wheel 2 partial"``, ...).
    needed : (A,) array
        What a decision needs [nats] (the detector's ``decision_log_odds``).
    """

    t: FloatArray
    cumulative: FloatArray
    labels: tuple[str, ...]
    needed: FloatArray

    @property
    def total(self) -> FloatArray:
        """(A,) divergence over the whole horizon [nats]."""
        if self.t.size == 0:
            return np.zeros(len(self.labels))
        return self.cumulative[-1].copy()

    def reach_s(self) -> FloatArray:
        """(A,) first planned time [s] at which each divergence reaches what it needs (inf:
        not within the horizon)."""
        ok = self.cumulative >= self.needed
        first = np.argmax(ok, axis=0) if self.t.size else np.zeros(len(self.labels), int)
        return np.where(ok.any(axis=0), self.t[first] if self.t.size else np.inf, np.inf)

    def blind(self, window_s: float) -> NDArray[np.bool_]:
        """(A,) the divergence within ``window_s`` stays below what a decision needs. A plan
        shorter than the window is extended at its mean rate."""
        t = self.t
        if t.size == 0:
            return np.ones(len(self.labels), dtype=bool)
        k = int(np.searchsorted(t, window_s - 1e-9 * max(window_s, 1.0)))
        if k < t.size:
            return self.cumulative[k] < self.needed
        return self.cumulative[-1] * (window_s / t[-1]) < self.needed


def rollout(
    params: RobotParams, q0: ArrayLike, commands: ArrayLike, dt: float,
    gamma: ArrayLike | None = None, offset: ArrayLike | None = None,
) -> FloatArray:
    """Poses (N+1, 3) from ``q0`` under the commands (N, n) held ``dt`` each (exact steps)."""
    w = np.atleast_2d(np.asarray(commands, dtype=float))
    q = np.empty((w.shape[0] + 1, 3))
    q[0] = np.asarray(q0, dtype=float)
    for k in range(w.shape[0]):
        q[k + 1] = step_exact(params, q[k], w[k], dt, gamma, offset)
    return q


def forecast_divergence(
    params: RobotParams,
    dt: float,
    R: ArrayLike,
    P: ArrayLike,
    commands: ArrayLike,
    poses: ArrayLike,
    alternatives: ArrayLike,
    alternative_offsets: ArrayLike | None = None,
    gamma: ArrayLike | None = None,
    offset: ArrayLike | None = None,
    wheel_std: float = 0.05,
    process_noise_floor: float = 1e-4,
    wheel_var: ArrayLike | None = None,
) -> FloatArray:
    """Cumulative KL divergence (N, A) [nats] of the reference model from each alternative.

    Parameters
    ----------
    params, dt
        Geometry and sample time [s].
    R : (3, 3) array
        Pose measurement covariance.
    P : (3, 3) array
        Pose covariance now (after the last update).
    commands : (N, n) array
        Planned wheel speeds [rad/s], one per step.
    poses : (N, 3) or (N+1, 3) array
        Pose at the start of each step (the plan's predicted poses; :func:`rollout`).
    alternatives, alternative_offsets : (A, n) arrays
        Fault vectors ``gamma`` and offsets [rad/s] of the alternatives (offsets 0 if None).
    gamma, offset : (n,) arrays
        The reference model (healthy if None), which the covariance follows.
    wheel_std, process_noise_floor
        Noise model, as in :func:`.bound.divergence_curves`.
    wheel_var : (N, n) array, optional
        Wheel-speed variances of each step [rad^2/s^2] instead of ``wheel_std**2``: the bank's
        own (:func:`bank_wheel_variances`).
    """
    n = params.n_wheels
    w = np.atleast_2d(np.asarray(commands, dtype=float)).reshape(-1, n)
    N = w.shape[0]
    G_alt = np.atleast_2d(np.asarray(alternatives, dtype=float)).reshape(-1, n)
    A = G_alt.shape[0]
    if N == 0 or A == 0:
        return np.zeros((N, A))
    O_alt = (
        None if alternative_offsets is None
        else np.asarray(alternative_offsets, dtype=float).reshape(A, n)
    )  # fmt: skip
    g = np.ones(n) if gamma is None else np.asarray(gamma, dtype=float).reshape(n)
    o = np.zeros(n) if offset is None else np.asarray(offset, dtype=float).reshape(n)
    q = np.asarray(poses, dtype=float).reshape(-1, 3)[:N]
    if q.shape[0] != N:
        raise ValueError(f"poses must hold at least {N} poses, got {q.shape[0]}")
    hv = HistoryView(
        t=dt * np.arange(1, N + 1, dtype=float), omega=w, q_prev=q, used=np.ones(N, dtype=bool),
        P0=np.asarray(P, dtype=float).reshape(3, 3),
    )
    D = _prediction_differences(params, dt, hv, 0, 0.0, g, o, G_alt, O_alt)
    var = None if wheel_var is None else np.asarray(wheel_var, dtype=float).reshape(N, n)
    kl = _recursion(
        params, dt, np.asarray(R, dtype=float), hv, g * w + o, D, wheel_std, process_noise_floor,
        var,
    )
    return np.cumsum(kl, axis=0)


def bank_wheel_variances(
    settings: DetectorSettings,
    dt: float,
    wheel_std: float,
    commands: ArrayLike,
    previous: ArrayLike | None = None,
    scale_std: ArrayLike | None = None,
) -> FloatArray:
    """The wheel-speed variances (N, n) [rad^2/s^2] the bank uses over planned ``commands``
    (N, n): the wheel noise, the command-change allowance for motor lag (:mod:`.robust`, from
    the command ``previous`` sent before), the relative model error ``speed_error_rel`` and the
    calibration uncertainty of each wheel's scale (``scale_std`` (n,), default the prior)."""
    w = np.atleast_2d(np.asarray(commands, dtype=float))
    N, n = w.shape
    noise = CommandChangeNoise(n, dt, wheel_std, settings)
    noise.reset(None if previous is None else np.asarray(previous, dtype=float))
    k = (
        np.full(n, settings.calibration_prior_std if settings.calibrate else 0.0)
        if scale_std is None else np.asarray(scale_std, dtype=float)
    )  # fmt: skip
    rel2 = settings.speed_error_rel**2 + k**2
    return noise.over(w) + rel2 * w**2


def detector_alternatives(det: FaultDetector) -> tuple[FloatArray, FloatArray, list[int]]:
    """Reference model and alternatives of a detector now: ``(gamma, offset, wheels)``; each
    alternative is the reference with one more wheel locked (the hypotheses at their prior
    mean): every wheel while watching, every other wheel after a first decision, none once
    two are decided."""
    out = det.output()
    if det.phase.decided:
        return out.gamma_hat, out.offset_hat, []
    decided = out.decided_mode
    wheels = [j for j in range(1, det.n + 1) if j != decided]
    return out.gamma_hat, out.offset_hat, wheels


def detector_forecast(
    det: FaultDetector,
    commands: ArrayLike,
    poses: ArrayLike | None = None,
    previous: ArrayLike | None = None,
) -> DivergenceForecast:
    """The divergence forecast of a detector's decided model against each wheel failing next,
    over planned ``commands`` (N, n) from its estimate (``poses`` (N, 3): the plan's, else
    rolled out on the decided model), with the bank's own wheel-speed variances
    (:func:`bank_wheel_variances`; ``previous``: the command sent before the plan's first)."""
    out = det.output()
    g, o, wheels = detector_alternatives(det)
    w = np.atleast_2d(np.asarray(commands, dtype=float)).reshape(-1, det.n)
    if poses is None:
        poses = rollout(det.params, out.x_hat, w, det.dt, g, o)
    G = np.repeat(g[None], len(wheels), axis=0)
    O = np.repeat(o[None], len(wheels), axis=0)
    for i, j in enumerate(wheels):
        G[i, j - 1], O[i, j - 1] = 0.0, 0.0
    P = det.filter_state(out.decided_mode)[1][:3, :3]
    var = bank_wheel_variances(
        det.settings, det.dt, det.wheel_std, w, previous, det.calibration.std[:-1]
    )
    cum = forecast_divergence(
        det.params, det.dt, np.diag(det.pose_std**2), P, w, poses, G, O, g, o,
        det.wheel_std, det.settings.process_noise_floor, var,
    )
    return DivergenceForecast(
        t=det.dt * np.arange(1, w.shape[0] + 1, dtype=float), cumulative=cum,
        labels=tuple(f"wheel {j}" for j in wheels),
        needed=np.full(len(wheels), det.decision_log_odds),
    )


def fault_alternatives(
    n: int, kinds: Sequence[tuple[str, float]] = (("locked", 0.0),)
) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
    """Alternatives ``(G (A, n), O (A, n), labels)``: every wheel failed in each kind, given as
    ``(kind, value)``: ``locked`` (value unused), ``partial`` (``gamma`` = value), ``stuck``
    (offset = value [rad/s])."""
    G, O, labels = [], [], []
    for kind, value in kinds:
        if kind not in ("locked", "partial", "stuck"):
            raise ValueError(f"kind must be locked, partial or stuck, got {kind!r}")
        for j in range(n):
            g, o = np.ones(n), np.zeros(n)
            g[j] = value if kind == "partial" else 0.0
            o[j] = value if kind == "stuck" else 0.0
            G.append(g)
            O.append(o)
            labels.append(f"wheel {j + 1}" + ("" if kind == "locked" else f" {kind}"))
    return np.array(G), np.array(O), tuple(labels)
