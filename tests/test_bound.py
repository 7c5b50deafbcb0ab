"""Information bound: the divergence recursion against Monte Carlo log-likelihood ratios."""

from __future__ import annotations

import numpy as np
import pytest
from _drive import simulate

from omnifault.estimation import EKF, DetectorSettings, FaultDetector, divergence_curves
from omnifault.model import Fault, RobotParams, mode_gamma

P3 = RobotParams()
DT = 0.1
W = np.array([1.2, -2.0, 0.8])  # a straight line; modest speeds so that several samples count


def _record(fault: Fault, K: int, seed: int = 0) -> FaultDetector:
    omega = np.tile(W, (K, 1))
    _, z = simulate(P3, omega, DT, fault, np.random.default_rng(seed), np.full(3, 0.01), 0.05)
    det = FaultDetector(P3, DT, DetectorSettings())
    det.reset(z[0])
    for k in range(K):
        det.step(omega[k], z[k + 1])
    return det


def test_divergence_equals_mean_log_likelihood_ratio():
    """The cumulative KL of the bound is the expected log-likelihood ratio of two Kalman filters
    (true model vs alternative) fed the same data from the same state at onset: check it
    against 300 noise realisations."""
    onset = 2.0
    fault = Fault(wheel=2, time=onset)
    K, M = 26, 5
    det = _record(fault, K)
    hist = det._history.view()
    t_rel, cum, alts = divergence_curves(P3, DT, det._R, hist, 2, onset)
    assert alts == [0, 1, 3]
    k0 = int(np.searchsorted(hist.t, onset, side="right"))  # first interval after onset
    omega = np.tile(W, (K, 1))
    llr = np.zeros((300, M, 2))
    for s in range(300):
        _, z = simulate(P3, omega, DT, fault, np.random.default_rng(1000 + s), np.full(3, 0.01),
                        0.05)
        filters = [EKF(P3, DT) for _ in range(3)]  # true (wheel 2), healthy, wheel 3
        for f in filters:
            f.reset(z[0])
        acc = np.zeros(2)
        for k in range(k0 + M):
            if k == k0:
                filters[0].set_model(mode_gamma(2, 3))
                filters[2].set_model(mode_gamma(3, 3))
            for f in filters:
                f.predict(omega[k])
                f.update(z[k + 1])
            if k >= k0:
                ll = [f.log_likelihood for f in filters]
                acc += [ll[0] - ll[1], ll[0] - ll[2]]
                llr[s, k - k0] = acc
    mean = llr.mean(axis=0)
    se = llr.std(axis=0) / np.sqrt(llr.shape[0])
    expected = cum[:M][:, [0, 2]]  # healthy, wheel 3
    assert np.all(expected[-1] > 5.0)  # the comparison is not of two zeros
    np.testing.assert_array_less(np.abs(mean - expected), 4 * se + 0.02 * np.abs(expected) + 0.02)
    np.testing.assert_allclose(t_rel[:M], hist.t[k0:k0 + M] - onset)


@pytest.mark.parametrize("u", [0.25, 0.6])
def test_onset_inside_an_interval_counts_its_faulty_part(u):
    """With the onset a fraction ``u`` into a sampling interval, the first sample sees the fault
    for ``(1 - u) dt``: its divergence is ``(1 - u)^2`` of a full interval's (to first order)."""
    full = _record(Fault(wheel=2, time=2.0), 30)
    part = _record(Fault(wheel=2, time=2.0 + u * DT), 30)
    c_full = divergence_curves(P3, DT, full._R, full._history.view(), 2, 2.0)[1]
    c_part = divergence_curves(P3, DT, part._R, part._history.view(), 2, 2.0 + u * DT)[1]
    np.testing.assert_allclose(c_part[0], (1 - u) ** 2 * c_full[0], rtol=0.03)


def test_bound_is_none_when_the_wheel_idles():
    w = W.copy()
    w[0] = 0.0
    K = 60
    omega = np.tile(w, (K, 1))
    f = Fault(wheel=1, time=2.0)
    _, z = simulate(P3, omega, DT, f, np.random.default_rng(0), np.full(3, 0.01), 0.05)
    det = FaultDetector(P3, DT)
    det.reset(z[0])
    for k in range(K):
        det.step(omega[k], z[k + 1])
    assert det.information_bound_s(1, 2.0) is None
    assert det.information_bound_s(2, 2.0) is not None


def test_bound_shrinks_with_speed_and_the_detector_stays_near_it():
    fault = Fault(wheel=2, time=3.0)
    bounds, delays = [], []
    for scale in (1.0, 3.0):
        det = None
        ds = []
        for seed in range(8):
            omega = np.tile(W * scale, (60, 1))
            _, z = simulate(P3, omega, DT, fault, np.random.default_rng(seed), np.full(3, 0.01),
                            0.05)
            det = FaultDetector(P3, DT)
            det.reset(z[0])
            for k in range(60):
                det.step(omega[k], z[k + 1])
            assert [d.wheel for d in det.decisions] == [2]
            ds.append(det.decisions[0].time_s - 3.0)
        bounds.append(det.information_bound_s(2, 3.0))
        delays.append(float(np.median(ds)))
    assert bounds[1] < bounds[0]
    for b, d in zip(bounds, delays, strict=True):
        assert b - DT - 1e-9 <= d <= 2 * b + 1e-9


def test_bound_without_history_is_none():
    det = FaultDetector(P3, DT, DetectorSettings(keep_history=False))
    det.reset(np.zeros(3))
    for _ in range(30):
        det.step(W, np.zeros(3))
    assert det.information_bound_s(1, 1.0) is None
    with pytest.raises(ValueError, match="onset_time_s"):
        det.information_bound_s(1, -1.0)
