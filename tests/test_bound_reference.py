"""The information bound against its first implementation, a per-step loop kept here verbatim.

The vectorised :func:`omnifault.estimation.divergence_curves` must give the same cumulative
divergences (to 1e-9 relative) and the same bound on recorded runs: locked, stuck and partial
faults, onsets on a sample and inside an interval, early and late, dropped measurements. The
record the bound reads (:mod:`omnifault.estimation.history`) is checked here too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _drive import figure_eight, simulate
from numpy.typing import ArrayLike, NDArray

from omnifault.estimation import DetectorSettings, FaultDetector, divergence_curves
from omnifault.estimation.bound import first_crossing
from omnifault.estimation.history import BoundHistory, HistoryView
from omnifault.model import (
    Fault,
    RobotParams,
    casadi_kinematics,
    fault_vectors,
    mode_gamma,
    step_exact,
    wrap_angle,
)

FloatArray = NDArray[np.float64]
P3 = RobotParams()
DT = 0.1


def reference_divergence_curves(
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
    jac = casadi_kinematics(params).step_jacobians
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


def reference_information_bound(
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
    t_rel, cum, alts = reference_divergence_curves(
        params, dt, R, history, true_mode, onset_time_s, gamma=gamma, offset=offset,
        wheel_std=wheel_std, process_noise_floor=process_noise_floor,
    )
    return first_crossing(t_rel, cum, alts, h, h_isolation)


def _record(
    fault: Fault, K: int, seed: int, params: RobotParams = P3, drop_every: int = 0
) -> FaultDetector:
    """A detector run on the figure-eight with the fault; every ``drop_every``-th pose lost."""
    t = np.arange(K, dtype=float) * DT
    omega = figure_eight(params, t) if params is P3 else np.tile(
        [3.0, -2.0, 2.5, -3.5], (K, 1))
    _, z = simulate(params, omega, DT, fault, np.random.default_rng(seed), np.full(3, 0.01), 0.05)
    det = FaultDetector(params, DT, DetectorSettings())
    det.reset(z[0])
    for k in range(K):
        zk = None if drop_every and k % drop_every == drop_every - 1 else z[k + 1]
        det.step(omega[k], zk)
    return det


CASES = {
    "locked on a sample": (Fault(wheel=2, time=12.0), 260, 0, 0),
    "locked inside an interval": (Fault(wheel=1, time=4.037), 120, 1, 0),
    "locked late": (Fault(wheel=3, time=51.05), 600, 2, 0),
    "stuck": (Fault(wheel=3, time=7.46, kind="stuck", value=-2.5), 200, 3, 0),
    "partial": (Fault(wheel=1, time=20.52, kind="partial", gamma=0.4), 300, 4, 0),
    "dropouts": (Fault(wheel=2, time=9.91), 220, 5, 4),
    "onset at reset": (Fault(wheel=2, time=0.0), 80, 6, 3),
}


@pytest.mark.parametrize("case", list(CASES))
def test_vectorised_divergence_equals_the_loop(case):
    fault, K, seed, drop = CASES[case]
    det = _record(fault, K, seed, drop_every=drop)
    hist = det._history.view()
    g, o = fault_vectors([fault], 3)
    for given in (False, True):  # the default locked wheel, and the true fault vectors
        kw = {"gamma": g, "offset": o} if given else {}
        t_ref, c_ref, a_ref = reference_divergence_curves(
            P3, DT, det._R, hist, fault.wheel, fault.time, **kw)
        t_new, c_new, a_new = divergence_curves(P3, DT, det._R, hist, fault.wheel, fault.time, **kw)
        assert a_new == a_ref
        np.testing.assert_array_equal(t_new, t_ref)
        assert c_ref[-1].min() > 1.0  # the comparison is not of zeros
        np.testing.assert_allclose(c_new, c_ref, rtol=1e-9, atol=1e-12)
        b_ref = reference_information_bound(
            P3, DT, det._R, hist, fault.wheel, fault.time, det.decision_log_odds,
            det.isolation_log_odds, **kw)
        b_new = det.information_bound_s(fault.wheel, fault.time, **kw)
        assert b_new == b_ref


def test_every_alternative_wheel_and_a_four_wheel_base():
    p4 = RobotParams.regular(4)
    fault = Fault(wheel=4, time=3.55)
    det = _record(fault, 90, 7, params=p4)
    hist = det._history.view()
    for mode in range(1, 5):
        t_ref, c_ref, a_ref = reference_divergence_curves(p4, DT, det._R, hist, mode, fault.time)
        t_new, c_new, a_new = divergence_curves(p4, DT, det._R, hist, mode, fault.time)
        assert a_new == a_ref == [m for m in range(5) if m != mode]
        np.testing.assert_allclose(c_new, c_ref, rtol=1e-9, atol=1e-12)


def test_no_sample_after_the_onset():
    det = _record(Fault(wheel=1, time=50.0), 30, 8)
    t_rel, cum, alts = divergence_curves(P3, DT, det._R, det._history.view(), 1, 50.0)
    assert t_rel.shape == (0,) and cum.shape == (0, 3) and alts == [0, 2, 3]
    assert det.information_bound_s(1, 50.0) is None


def test_history_grows_past_its_capacity_and_keeps_every_step():
    h = BoundHistory(3, capacity=4)
    h.clear(np.eye(3) * 2.0)
    rows = [(0.1 * (k + 1), np.full(3, float(k)), np.array([k, -k, 0.5 * k]), k % 3 != 0)
            for k in range(11)]
    for t, w, q, used in rows:
        h.append(t, w, q, used)
    v = h.view()
    assert v.t.shape == (11,) and h._t.size == 16
    np.testing.assert_array_equal(v.t, [r[0] for r in rows])
    np.testing.assert_array_equal(v.omega, np.array([r[1] for r in rows]))
    np.testing.assert_array_equal(v.q_prev, np.array([r[2] for r in rows]))
    np.testing.assert_array_equal(v.used, [r[3] for r in rows])
    np.testing.assert_array_equal(v.P0, np.eye(3) * 2.0)
    h.clear(np.eye(3))
    assert h.view().t.shape == (0,)


def test_recorded_pose_is_the_decided_pose_before_each_step():
    K = 80
    omega = figure_eight(P3, np.arange(K, dtype=float) * DT)
    fault = Fault(wheel=3, time=3.0)
    _, z = simulate(P3, omega, DT, fault, np.random.default_rng(9), np.full(3, 0.01), 0.05)
    det = FaultDetector(P3, DT)
    det.reset(z[0])
    x_prev = [det.output().x_hat]
    for k in range(K):
        x_prev.append(det.step(omega[k], None if k == 40 else z[k + 1]).x_hat)
    assert [d.wheel for d in det.decisions] == [3]  # the decided filter changes on the way
    v = det._history.view()
    np.testing.assert_array_equal(v.q_prev, np.array(x_prev[:-1]))
    np.testing.assert_array_equal(v.omega, omega)
    np.testing.assert_allclose(v.t, DT * np.arange(1, K + 1), rtol=1e-15)
    assert np.flatnonzero(~v.used).tolist() == [40]
