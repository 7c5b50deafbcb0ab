"""Information bound on the detection delay (Lorden-type), from the commands of a run.

For a change from the healthy model to model ``j`` at the onset, a sequential test that must
also tell ``j`` from every other hypothesis ``i`` cannot decide before the expected
log-likelihood ratio of ``j`` against each ``i`` has grown to the decision threshold ``h``
(Lorden 1971: with a mean time between false alarms of ``exp(h)`` samples the worst-case delay
is at least ``h / KL`` samples for i.i.d. data). For our time-varying linear-Gaussian filters the
expected log-likelihood ratio is the sum over samples of the KL divergence between the two
predicted measurement densities. Both Kalman filters see the same measurements and (to first
order) have the same gains, so the difference of their predicted measurements ``e_k`` is a
deterministic function of the commands::

    e_k = F_k (I - K_{k-1}) e_{k-1} + d_k,   KL_k = 1/2 e_k^T S_k^{-1} e_k,

where ``d_k`` is the difference of one exact step of the two models from the same pose (in the
first interval both are healthy up to the onset), ``F_k`` the pose Jacobian, ``K`` the Kalman
gain and ``S`` the innovation covariance. Poses and commands are those recorded by the detector
during the run; the covariance follows the Riccati recursion of the true model.

The noise model is the true one (wheel-speed noise and the floor, without the detector's
``speed_error_rel`` allowance), and the alternatives are known exactly (healthy and the other
locked wheels), which no detector that must also cover stuck and partial wheels can do better
than: the bound is optimistic.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.estimation.history import HistoryView
from omnifault.model import RobotParams, casadi_kinematics, mode_gamma, step_exact, wrap_angle

FloatArray = NDArray[np.float64]

_kinematics = lru_cache(maxsize=32)(casadi_kinematics)


def divergence_curves(
    params: RobotParams,
    dt: float,
    R: FloatArray,
    history: HistoryView,
    true_mode: int,
    onset_time_s: float,
    gamma: ArrayLike | None = None,
    offset: ArrayLike | None = None,
    wheel_std: float = 0.05,
    process_noise_floor: float = 1e-4,
) -> tuple[FloatArray, FloatArray, list[int]]:
    """Cumulative KL divergence of the true hypothesis from each alternative after the onset.

    Returns ``(t_after_onset (M,), cumulative (M, A) [nats], alternatives)``: sample times after
    the onset, and for every alternative mode (0 healthy, ``i`` wheel ``i`` locked) the expected
    log-likelihood ratio accumulated up to that sample. ``gamma``/``offset`` (n,) describe the
    true fault (default: wheel ``true_mode`` locked). The covariance follows the Riccati
    recursion from the reset (``P0``) with the healthy model up to the onset and the true model
    after it (process noise from ``wheel_std`` [rad/s] and ``process_noise_floor``), whatever the
    detector decided.
    """
    n = params.n_wheels
    if gamma is None and offset is None:
        g_true, o_true = mode_gamma(true_mode, n), np.zeros(n)
    else:
        g_true = np.ones(n) if gamma is None else np.asarray(gamma, dtype=float).reshape(n)
        o_true = np.zeros(n) if offset is None else np.asarray(offset, dtype=float).reshape(n)
    alts = [m for m in range(n + 1) if m != true_mode]
    G_alt = np.array([mode_gamma(m, n) for m in alts])
    t = history.t
    start = int(np.searchsorted(t, onset_time_s, side="right"))
    M = max(t.size - start, 0)
    cum_out = np.zeros((M, len(alts)))
    if M == 0:
        return np.zeros(0), cum_out, alts
    jac = _kinematics(params).step_jacobians
    ones, zeros = np.ones(n), np.zeros(n)
    e_post = np.zeros((len(alts), 3))
    cum = np.zeros(len(alts))
    eye = np.eye(3)
    Qf = eye * process_noise_floor**2
    # Riccati recursion of the healthy model up to the onset ...
    P_post = history.P0.copy()
    for k in range(start):
        _, F, G = jac(history.q_prev[k], history.omega[k], ones, zeros, dt)
        F, G = np.asarray(F), np.asarray(G)
        Pp = F @ P_post @ F.T + G @ G.T * wheel_std**2 + Qf
        if history.used[k]:
            P_post = Pp - Pp @ np.linalg.solve(Pp + R, Pp)
        else:
            P_post = Pp
    # ... then of the true model, with the difference of the predicted measurements
    for m, k in enumerate(range(start, t.size)):
        q = history.q_prev[k]
        w = history.omega[k]
        lead = onset_time_s - (t[k] - dt)
        split = lead > 1e-12
        q_mid = step_exact(params, q, w, lead) if split else q
        rest = dt - lead if split else dt
        q_true = np.asarray(step_exact(params, q_mid, w, rest, g_true, o_true), dtype=float)
        _, F, G = jac(q, g_true * w + o_true, ones, zeros, dt)
        F, G = np.asarray(F), np.asarray(G)
        Pp = F @ P_post @ F.T + G @ G.T * wheel_std**2 + Qf
        Sinv = np.linalg.inv(Pp + R)
        K = Pp @ Sinv
        for i, g_alt in enumerate(G_alt):
            # the alternative fault starts at the same onset
            d = q_true - np.asarray(step_exact(params, q_mid, w, rest, g_alt), dtype=float)
            d[2] = float(wrap_angle(d[2]))
            e = F @ e_post[i] + d
            if history.used[k]:
                cum[i] += 0.5 * float(e @ Sinv @ e)
                e_post[i] = (eye - K) @ e
            else:
                e_post[i] = e
        P_post = (eye - K) @ Pp if history.used[k] else Pp
        cum_out[m] = cum
    return t[start:] - onset_time_s, cum_out, alts


def information_bound(
    params: RobotParams,
    dt: float,
    R: FloatArray,
    history: HistoryView,
    true_mode: int,
    onset_time_s: float,
    h: float,
    h_isolation: float,
    gamma: ArrayLike | None = None,
    offset: ArrayLike | None = None,
    wheel_std: float = 0.05,
    process_noise_floor: float = 1e-4,
) -> float | None:
    """Bound [s after onset] for the fault ``true_mode`` (wheel, 1-based) of a recorded run.

    The cumulative divergence (:func:`divergence_curves`) from healthy must reach ``h`` nats (the
    rise from the floor) and from every other single locked wheel, whose prior probability is
    the same as the true one's, ``h_isolation`` nats (``log(threshold / (1 - threshold))``).
    Returns None when that does not happen in the record.
    """
    if not math.isfinite(h) or not math.isfinite(h_isolation):
        return None
    t_rel, cum, alts = divergence_curves(
        params, dt, R, history, true_mode, onset_time_s, gamma=gamma, offset=offset,
        wheel_std=wheel_std, process_noise_floor=process_noise_floor,
    )
    need = np.array([h if m == 0 else h_isolation for m in alts])
    ok = np.flatnonzero(np.all(cum >= need, axis=1))
    return float(t_rel[ok[0]]) if ok.size else None
