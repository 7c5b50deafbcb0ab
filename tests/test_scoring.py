"""The one detection scorer: detections, false alarms, wheels and later decisions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omnifault.estimation import ONSET_TOLERANCE_S, FaultDecision, score_detection
from omnifault.model import Fault


def dec(t: float, wheel: int) -> FaultDecision:
    return FaultDecision(t, wheel, "locked", np.ones(3), np.zeros(3), 0.995)


def test_detection_delay_and_wheel():
    sc = score_detection([dec(5.3, 2)], [Fault(wheel=2, time=5.03)])
    assert sc.detected and sc.correct_wheel and sc.wheel == 2
    assert sc.time_s == 5.3 and sc.delay_s == pytest.approx(0.27, abs=1e-12)
    assert sc.false_alarms == 0 and sc.first_false_alarm_s is None
    assert sc.second_fault_decisions == () and sc.second_faults == 0


def test_tolerance_at_the_onset():
    # 3 * 0.1 = 0.30000000000000004 > 0.3, and a decision a hair before the onset still counts
    on = 0.3
    assert score_detection([dec(3 * 0.1, 1)], [Fault(wheel=1, time=on)]).detected
    just = on - 0.5 * ONSET_TOLERANCE_S
    assert score_detection([dec(just, 1)], [Fault(wheel=1, time=on)]).delay_s == pytest.approx(
        -0.5 * ONSET_TOLERANCE_S, abs=1e-15)
    early = score_detection([dec(on - 2 * ONSET_TOLERANCE_S, 1)], [Fault(wheel=1, time=on)])
    assert not early.detected and early.false_alarms == 1
    assert early.first_false_alarm_s == pytest.approx(on - 2 * ONSET_TOLERANCE_S, abs=0)


def test_false_alarm_then_detection_of_the_wrong_wheel_then_a_second_fault():
    decisions = [dec(1.0, 3), dec(4.2, 1), dec(9.0, 2)]
    sc = score_detection(decisions, [Fault(wheel=2, time=4.0), Fault(wheel=1, time=8.0)])
    assert sc.false_alarms == 1 and sc.first_false_alarm_s == 1.0
    assert sc.detected and sc.wheel == 1 and not sc.correct_wheel
    assert sc.delay_s == pytest.approx(0.2, abs=1e-12)
    assert [d.wheel for d in sc.second_fault_decisions] == [2] and sc.second_faults == 1


def test_the_first_fault_is_the_earliest_onset():
    sc = score_detection([dec(3.5, 1)], [Fault(wheel=2, time=6.0), Fault(wheel=1, time=3.0)])
    assert sc.detected and sc.correct_wheel and sc.delay_s == pytest.approx(0.5, abs=1e-12)


def test_fault_free_and_missed():
    sc = score_detection([dec(2.0, 3), dec(7.0, 1)], [])
    assert (sc.detected, sc.wheel, sc.correct_wheel) == (False, 3, False)
    assert sc.false_alarms == 2 and sc.first_false_alarm_s == 2.0
    assert sc.time_s is None and sc.delay_s is None and sc.second_faults == 0
    missed = score_detection([], [Fault(wheel=1, time=3.0)])
    assert (missed.detected, missed.wheel, missed.false_alarms) == (False, None, 0)
    # only a false alarm before the onset: its wheel is reported, the fault is missed
    fa = score_detection([dec(1.0, 2)], [Fault(wheel=1, time=3.0)])
    assert (fa.detected, fa.wheel, fa.false_alarms) == (False, 2, 1)


def test_to_dict_is_json():
    sc = score_detection([dec(4.2, 1), dec(9.0, 2)], [Fault(wheel=1, time=4.0)])
    d = json.loads(json.dumps(sc.to_dict()))
    assert d["wheel"] == 1 and d["false_alarms"] == 0
    assert d["second_fault_decisions"][0]["wheel"] == 2
    assert d["second_fault_decisions"][0]["gamma"] == [1.0, 1.0, 1.0]
