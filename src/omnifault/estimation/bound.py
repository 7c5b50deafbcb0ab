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

Computation (:func:`divergence_curves`): the per-sample differences ``d_k`` of every
alternative are batched over the samples with NumPy (the exact steps of
:func:`omnifault.model.step_exact` on arrays). The recursion over time - the Riccati recursion
of ``P``, with the Jacobians ``F_k``, ``G_k`` of the recorded poses and commands, and that of
every ``e_k`` - is sequential; it runs as one compiled CasADi function of :data:`CHUNK_STEPS`
samples (built once per geometry and number of alternatives, some 10 ms) called over the record
chunk by chunk: about 2 microseconds per recorded sample. Nothing is computed while the detector
runs: it only records (:mod:`.history`).
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.estimation._functions import chol3_inv
from omnifault.estimation._packed import Compiled, Layout
from omnifault.estimation.history import HistoryView
from omnifault.model import RobotParams, casadi_kinematics, mode_gamma, step_exact, wrap_angle

FloatArray = NDArray[np.float64]

#: Samples per call of the compiled recursion (longer: fewer calls, slower first build).
CHUNK_STEPS = 32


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
    t = history.t
    start = int(np.searchsorted(t, onset_time_s, side="right"))
    if t.size - start <= 0:
        return np.zeros(0), np.zeros((0, len(alts))), alts
    G_alt = np.array([mode_gamma(m, n) for m in alts])
    # the difference of the predictions is zero up to the onset
    D = np.zeros((t.size, len(alts), 3))
    D[start:] = _prediction_differences(
        params, dt, history, start, onset_time_s, g_true, o_true, G_alt
    )
    # the Jacobians of the healthy model up to the onset, of the true model after it
    a = history.omega.copy()
    a[start:] = g_true * a[start:] + o_true
    kl = _recursion(params, dt, R, history, a, D, wheel_std, process_noise_floor)
    return t[start:] - onset_time_s, np.cumsum(kl[start:], axis=0), alts


def _prediction_differences(
    params: RobotParams,
    dt: float,
    history: HistoryView,
    start: int,
    onset_time_s: float,
    g_true: FloatArray,
    o_true: FloatArray,
    G_alt: FloatArray,
    O_alt: FloatArray | None = None,
) -> FloatArray:
    """``d_k`` (M, A, 3) of the samples from ``start`` on: one exact step of the true model minus
    one of each alternative (fault vectors ``G_alt``, ``O_alt`` (A, n); offsets 0 when None),
    from the recorded pose; an interval containing the onset is healthy up to it (both models
    start at the same onset)."""
    q = history.q_prev[start:].T
    w = history.omega[start:].T
    n, M = w.shape
    lead = onset_time_s - (history.t[start:] - dt)
    split = lead > 1e-12
    if split.any():
        q_mid = np.where(split, step_exact(params, q, w, np.where(split, lead, 0.0)), q)
        rest: FloatArray | float = np.where(split, dt - lead, dt)
    else:
        q_mid, rest = q, dt
    # the true model and every alternative in one batch of exact steps: (A + 1) * M columns
    A = len(G_alt)
    G = np.repeat(np.vstack([g_true[None], G_alt]), M, axis=0).T
    O_all = np.zeros((A, n)) if O_alt is None else np.asarray(O_alt, dtype=float)
    O = np.repeat(np.vstack([o_true[None], O_all]), M, axis=0).T
    reps = (1, A + 1)
    qs = np.asarray(
        step_exact(
            params, np.tile(q_mid, reps), np.tile(w, reps),
            rest if isinstance(rest, float) else np.tile(rest, A + 1), G, O,
        ), dtype=float,
    ).reshape(3, A + 1, M)
    d = qs[:, :1] - qs[:, 1:]
    d[2] = wrap_angle(d[2])
    return np.ascontiguousarray(d.transpose(2, 1, 0))


def _recursion(
    params: RobotParams,
    dt: float,
    R: FloatArray,
    history: HistoryView,
    a: FloatArray,
    D: FloatArray,
    wheel_std: float,
    process_noise_floor: float,
    wheel_var: FloatArray | None = None,
) -> FloatArray:
    """Per-sample KL divergences (K, A) [nats] of the recursion over the whole record.

    ``a`` (K, n) are the wheel speeds of each sample's Jacobians, ``D`` (K, A, 3) the prediction
    differences; ``wheel_var`` (K, n) the wheel-speed variances of each sample [rad^2/s^2]
    (default ``wheel_std**2`` on every wheel); the compiled chunk runs :data:`CHUNK_STEPS`
    samples per call, the last chunk padded with samples that only follow the record.
    """
    K, A = D.shape[0], D.shape[1]
    C = CHUNK_STEPS
    b = _chunk_function(params, A, C).bind()
    inp, out = b.inp, b.out
    inp["P"][0] = history.P0.ravel(order="F")
    inp["R"][0] = np.asarray(R, dtype=float).ravel(order="F")
    inp["qfloor"][0] = process_noise_floor**2
    inp["dt"][0] = dt
    q, w, used, d, qw = inp["q"], inp["a"], inp["used"][:, 0], inp["D"], inp["qw"]
    qw[:] = wheel_std**2
    D2 = D.reshape(K, 3 * A)
    kl = np.empty((K, A))
    for k0 in range(0, K, C):
        m = min(C, K - k0)
        if m < C:
            q[m:], w[m:], used[m:], d[m:] = 0.0, 0.0, 0.0, 0.0
        if wheel_var is not None:
            qw[:m] = wheel_var[k0 : k0 + m]
        q[:m] = history.q_prev[k0 : k0 + m]
        w[:m] = a[k0 : k0 + m]
        used[:m] = history.used[k0 : k0 + m]
        d[:m] = D2[k0 : k0 + m]
        b.evaluate()
        kl[k0 : k0 + m] = out["KL"][:m]
        inp["P"][:] = out["P"]
        inp["E"][:] = out["E"]
    return kl


def _sample_function(params: RobotParams, A: int) -> ca.Function:
    """One sample of the recursion: ``(P, E, R, qw, qfloor, dt, q, a, used, D) -> (P, E, KL)``.

    ``P`` (3, 3) and ``E`` (3, A) after the previous sample; ``qw`` (n) the wheel-speed
    variances; ``q`` (3) the pose and ``a`` (n) the wheel speeds of the Jacobians ``F``, ``G``;
    ``D`` (3, A) the prediction differences; ``KL`` (A) the divergences, 0 unless ``used``.
    """
    n = params.n_wheels
    kin = casadi_kinematics(params).step_jacobians
    P, E = ca.SX.sym("P", 3, 3), ca.SX.sym("E", 3, A)
    R, D = ca.SX.sym("R", 3, 3), ca.SX.sym("D", 3, A)
    qw, qfloor = ca.SX.sym("qw", n), ca.SX.sym("qfloor")
    dt, used = ca.SX.sym("dt"), ca.SX.sym("used")
    q, a = ca.SX.sym("q", 3), ca.SX.sym("a", n)
    eye = ca.DM.eye(3)
    _q, F, G = kin(q, a, ca.DM.ones(n), ca.DM.zeros(n), dt)
    Pp = ca.mtimes([F, P, F.T]) + ca.mtimes([G, ca.diag(qw), G.T]) + qfloor * eye
    Sinv, _logdet = chol3_inv(0.5 * (Pp + Pp.T) + R)
    K = ca.mtimes(Pp, Sinv)
    e = ca.mtimes(F, E) + D
    kl = used * 0.5 * ca.sum1(e * ca.mtimes(Sinv, e)).T
    IK = eye - used * K
    return ca.Function(
        "bound_sample", [P, E, R, qw, qfloor, dt, q, a, used, D],
        [ca.mtimes(IK, Pp), ca.mtimes(IK, e), kl],
    )


@lru_cache(maxsize=16)
def _chunk_function(params: RobotParams, A: int, C: int) -> Compiled:
    """``C`` samples of the linearised Kalman recursion with ``A`` prediction differences.

    Packed inputs: ``P (9)`` pose covariance after the previous sample, ``E (3,A)`` the
    differences ``(I - K) e`` after it, ``R (9)``, ``qfloor`` process-noise floor variance,
    ``dt``; per sample ``qw (n,C)`` the wheel-speed variances, ``q (3,C)`` the pose and
    ``a (n,C)`` the wheel speeds of the Jacobians, ``used (1,C)`` the measurement was used,
    ``D (3A,C)`` the prediction differences. Packed outputs: ``P``, ``E`` after the last sample and
    ``KL (A,C)`` the per-sample divergences (0 where not used). The samples are symbolic calls
    of :func:`_sample_function`, expanded into one flat function.
    """
    n = params.n_wheels
    sample = _sample_function(params, A)
    inp = Layout.of([
        ("P", 9, 1), ("E", 3, A), ("R", 9, 1), ("qfloor", 1, 1), ("dt", 1, 1),
        ("qw", n, C), ("q", 3, C), ("a", n, C), ("used", 1, C), ("D", 3 * A, C),
    ])
    v = ca.SX.sym("inp", inp.size)
    s = inp.symbols(v)
    P, E = ca.reshape(s["P"], 3, 3), s["E"]
    R = ca.reshape(s["R"], 3, 3)
    kl = []
    for c in range(C):
        P, E, kl_c = sample(
            P, E, R, s["qw"][:, c], s["qfloor"], s["dt"], s["q"][:, c], s["a"][:, c],
            s["used"][0, c], ca.reshape(s["D"][:, c], 3, A),
        )
        kl.append(kl_c)
    out = Layout.of([("P", 9, 1), ("E", 3, A), ("KL", A, C)])
    res = ca.vertcat(ca.vec(P), ca.vec(E), ca.vec(ca.horzcat(*kl)))
    fun = ca.Function(f"bound_chunk_{A}_{C}", [v], [ca.densify(res)], ["inp"], ["out"])
    return Compiled(fun, inp, out)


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
    return first_crossing(t_rel, cum, alts, h, h_isolation)


def first_crossing(
    t_rel: FloatArray, cum: FloatArray, alts: list[int], h: float, h_isolation: float
) -> float | None:
    """First time at which every divergence has reached its level: ``h`` from healthy (mode 0),
    ``h_isolation`` from every other wheel; None when that does not happen."""
    need = np.array([h if m == 0 else h_isolation for m in alts])
    ok = np.flatnonzero(np.all(cum >= need, axis=1))
    return float(t_rel[ok[0]]) if ok.size else None
