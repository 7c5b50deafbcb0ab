"""The detector's pieces alone: decision rule, free-wheel CUSUM, freeze, probabilities, phases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnifault.estimation import (
    STATUSES,
    DetectorSettings,
    DetectorStatus,
    FaultDetector,
    Phase,
)
from omnifault.estimation.decision import (
    ConfirmCounter,
    classify,
    decision_log_odds,
    most_probable_fault,
)
from omnifault.estimation.free_wheel import FreeWheelTest
from omnifault.estimation.probabilities import ModeProbabilities, freeze, logsumexp
from omnifault.model import RobotParams, step_exact

P3 = RobotParams()


def test_confirm_counter_needs_consecutive_samples_of_one_wheel():
    c = ConfirmCounter()
    counts = [c.observe(slot, above) for slot, above in
              [(1, True), (1, True), (2, True), (2, False), (3, True), (3, True), (3, True)]]
    assert counts == [1, 2, 1, 0, 1, 2, 3]
    assert (c.candidate, c.count) == (3, 3)
    c.clear()
    assert (c.candidate, c.count) == (-1, 0)


def test_most_probable_fault_skips_healthy_and_the_decided_wheel():
    lp = [math.log(0.5), math.log(0.1), math.log(0.3), math.log(0.1)]
    assert most_probable_fault(lp) == (2, pytest.approx(0.3, rel=1e-15))
    assert most_probable_fault(lp, skip=2) == (1, pytest.approx(0.1, rel=1e-15))  # first of ties


def test_decision_log_odds_is_the_rise_from_the_floor():
    # threshold 0.99 and floor 1e-6 among 4 hypotheses: log(99) - log(1e-6 / (1 - 3e-6))
    h = decision_log_odds(0.99, 1e-6, 4)
    assert h == pytest.approx(math.log(99.0) - math.log(1e-6 / (1 - 3e-6)), rel=1e-14)
    assert h == pytest.approx(18.4106, abs=1e-4)
    det = FaultDetector(P3, 0.1)
    assert det.decision_log_odds == h


def test_free_wheel_cusum_restarts_at_zero_and_confirms_once():
    t = FreeWheelTest()
    assert not t.dormant  # not started
    t.start()
    assert t.dormant
    t.accumulate(-3.0, -1.0)  # the free model explains the sample worse: back to 0
    assert t.cusum == 0.0 and t.dormant
    t.accumulate(1.0, -4.5)
    t.accumulate(0.5, 0.0)
    assert t.cusum == pytest.approx(6.0) and not t.dormant
    assert [t.confirm(5.0, 2), t.confirm(5.0, 2)] == [False, True]
    assert t.found and not t.active
    t2 = FreeWheelTest()
    t2.start()
    t2.accumulate(3.0, 0.0)
    assert not t2.confirm(5.0, 1) and t2.count == 0


def test_freeze_at_rest_and_while_moving():
    # every hypothesis but the decided one blind: at rest, all frozen
    blind, frozen = freeze([0.0, 0.5, 0.0, 0.0], [0.0, 0.001, 0.002, 0.0], 0, 0.01)
    assert blind == [False, True, True, True] and frozen == [False, True, True, True]
    # one wheel blind (commanded ~0), the others tell: only the separation decides the freeze
    blind, frozen = freeze([0.0, 0.5, 0.02, 0.005], [0.0, 0.4, 0.001, 0.3], 0, 0.01)
    assert blind == [False, False, True, False]
    assert frozen == [False, False, False, True]


def test_probabilities_floor_and_dormant_hypotheses():
    s = DetectorSettings()
    mp = ModeProbabilities(s, 4)
    np.testing.assert_allclose(mp.probabilities(), [1 - 3e-6, 1e-6, 1e-6, 1e-6], rtol=1e-12)
    assert mp.dormant(0) == [1, 2, 3]
    # wheel 2 gains 10 nats on the others: it leaves the floor, the others stay on it
    assert mp.update([0.0, -5.0, 5.0, -5.0], [False] * 4, 0)
    p = mp.probabilities()
    assert p[1] == pytest.approx(1e-6, rel=1e-9) and p[3] == pytest.approx(1e-6, rel=1e-9)
    assert p[2] / p[0] == pytest.approx(1e-6 * math.exp(5.0) / (1 - 3e-6), rel=1e-9)
    assert p.sum() == pytest.approx(1.0, abs=1e-15)
    assert mp.dormant(0) == [1, 3]
    # all but the decided hypothesis frozen: nothing changes
    before = list(mp.log_p)
    assert not mp.update([0.0, 9.0, 9.0, 9.0], [False, True, True, True], 0)
    assert mp.log_p == before
    assert logsumexp([-math.inf, -math.inf]) == -math.inf


def test_classify_snaps_and_names():
    s = DetectorSettings()
    P = np.zeros((5, 5))
    P[3, 3], P[4, 4] = 0.01, 0.01
    x = np.array([0, 0, 0, 0.03, 0.05])
    assert classify(x, P, s, 30.0) == (0.0, 0.0, "locked")
    x = np.array([0, 0, 0, -0.02, -2.5])
    assert classify(x, P, s, 30.0) == (0.0, -2.5, "stuck")
    x = np.array([0, 0, 0, 0.6, 0.1])
    assert classify(x, P, s, 30.0) == (0.6, 0.0, "partial")
    assert classify(x, P, s, 30.0, free=True)[2] == "free"
    # gamma above 1 projected onto 1; the correlated offset moves with it
    P[4, 3] = P[3, 4] = 0.005
    g, o, kind = classify(np.array([0, 0, 0, 1.2, 1.0]), P, s, 30.0)
    assert (g, kind) == (1.0, "partial") and o == pytest.approx(1.0 + 0.5 * (1.0 - 1.2))
    s0 = DetectorSettings(estimate_gamma=False, estimate_offset=False)
    assert classify(x, P, s0, 30.0) == (0.0, 0.0, "locked")


def test_status_enum_is_the_status_strings():
    assert STATUSES == ("healthy", "fault", "undetermined", "uncontrollable", "recovered")
    assert [s.value for s in DetectorStatus] == list(STATUSES)
    assert DetectorStatus.FAULT == "fault"
    assert f"{DetectorStatus.UNCONTROLLABLE}" == "uncontrollable"


def test_phases_follow_the_decisions():
    """Wheel 1 locked at 2 s, wheel 3 at 6 s: watching, one fault, uncontrollable."""
    rng = np.random.default_rng(3)
    det = FaultDetector(P3, 0.1)
    q = np.zeros(3)
    det.reset(q)
    w = np.array([4.0, -3.0, 2.5])
    seen = []
    for k in range(100):
        t = k * 0.1
        g = np.array([0.0 if t >= 2.0 else 1.0, 1.0, 0.0 if t >= 6.0 else 1.0])
        q = np.asarray(step_exact(P3, q, g * w + rng.normal(0, 0.05, 3) * (g > 0), 0.1))
        out = det.step(w, q + rng.normal(0, 0.01, 3))
        if not seen or seen[-1][0] is not det.phase:
            seen.append((det.phase, out.status, len(det.decisions)))
    assert seen == [
        (Phase.WATCHING, DetectorStatus.HEALTHY, 0),
        (Phase.ONE_FAULT, DetectorStatus.FAULT, 1),
        (Phase.UNCONTROLLABLE, DetectorStatus.UNCONTROLLABLE, 2),
    ]
    assert [d.wheel for d in det.decisions] == [1, 3]
    det.reset(np.zeros(3))
    assert det.phase is Phase.WATCHING and det.status == "healthy" and det.decisions == []


def test_outputs_do_not_alias_the_detector_state():
    """Writing into every array of every output changes nothing the detector does."""
    rng = np.random.default_rng(4)
    w = np.array([4.0, -3.0, 2.5])
    q, zs = np.zeros(3), []
    for k in range(90):
        g = np.array([1.0, 0.0 if k * 0.1 >= 2.0 else 1.0, 0.0 if k * 0.1 >= 6.0 else 1.0])
        q = np.asarray(step_exact(P3, q, g * w + rng.normal(0, 0.05, 3) * (g > 0), 0.1))
        zs.append(q + rng.normal(0, 0.01, 3))
    runs = []
    for scribble in (False, True):
        det = FaultDetector(P3, 0.1)
        det.reset(np.zeros(3))
        probs = []
        for z in zs:
            out = det.step(w, z)
            probs.append(out.probabilities.copy())
            if scribble:
                for name in ("x_hat", "probabilities", "gamma_hat", "offset_hat",
                             "log_likelihoods", "nis", "separation", "locked_separation",
                             "innovations", "innovation_cov"):
                    getattr(out, name)[...] = np.nan
                out.frozen[...] = True
        runs.append((probs, [d.to_dict() for d in det.decisions]))
    assert [d["wheel"] for d in runs[0][1]] == [2, 3]
    assert runs[1][1] == runs[0][1]
    np.testing.assert_array_equal(np.array(runs[1][0]), np.array(runs[0][0]))
