"""Fault modes and schedules."""

from __future__ import annotations

import numpy as np
import pytest

from omnifault.model import Fault, FaultKind, FaultSchedule, fault_vectors, locked_gamma, mode_gamma
from omnifault.model.kinematics import RobotParams, forward_kinematics, wheel_matrix


def test_mode_gamma() -> None:
    np.testing.assert_array_equal(mode_gamma(0), [1, 1, 1])
    np.testing.assert_array_equal(mode_gamma(2), [1, 0, 1])
    np.testing.assert_array_equal(locked_gamma([1, 3]), [0, 1, 0])
    with pytest.raises(ValueError, match="mode"):
        mode_gamma(4)


def test_schedule_maps_commands_to_actual_speeds() -> None:
    s = FaultSchedule(
        [Fault(3, 10.0), Fault(1, 5.0, "partial", gamma=0.5), Fault(2, 20.0, "stuck", value=3.0)],
        n_wheels=3,
    )
    cmd = np.array([2.0, -4.0, 6.0])
    np.testing.assert_allclose(s.apply(cmd, 1.0), cmd)
    np.testing.assert_allclose(s.apply(cmd, 5.0), [1.0, -4.0, 6.0])
    np.testing.assert_allclose(s.apply(cmd, 12.0), [1.0, -4.0, 0.0])
    np.testing.assert_allclose(s.apply(cmd, 25.0), [1.0, 3.0, 0.0])
    assert s.failed_wheels(25.0) == (2, 3)
    assert [f.wheel for f in s.active(12.0)] == [1, 3]


def test_stuck_wheel_rim_speed_is_its_value() -> None:
    p = RobotParams()
    g, o = fault_vectors([Fault(2, 0.0, FaultKind.STUCK, value=3.0)], 3)
    qd = forward_kinematics(p, 0.4, np.array([5.0, -2.0, 1.0]), g, o)
    rim = wheel_matrix(p, 0.4) @ qd / p.wheel_radius
    np.testing.assert_allclose(rim, [5.0, 3.0, 1.0], atol=1e-12)


def test_double_fault_is_representable() -> None:
    g, o = fault_vectors([Fault(1), Fault(2)], 3)
    np.testing.assert_array_equal(g, [0, 0, 1])
    np.testing.assert_array_equal(o, [0, 0, 0])


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"wheel": 0}, "1-based"),
        ({"wheel": 1.5}, "integer"),
        ({"wheel": 1, "time": -1.0}, "time"),
        ({"wheel": 1, "time": float("nan")}, "time"),
        ({"wheel": 1, "kind": "exploded"}, "kind must be one of"),
        ({"wheel": 1, "kind": "stuck"}, "stuck fault needs"),
        ({"wheel": 1, "kind": "partial", "gamma": 1.0}, "strictly between"),
        ({"wheel": 1, "kind": "partial", "gamma": 0.0}, "strictly between"),
        ({"wheel": 1, "kind": "locked", "gamma": 0.5}, "neither"),
        ({"wheel": 1, "kind": "partial", "gamma": 0.5, "value": 1.0}, "not 'value'"),
    ],
)
def test_bad_fault_rejected(kwargs: dict[str, object], msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        Fault(**kwargs)  # type: ignore[arg-type]


def test_schedule_rejects_out_of_range_and_duplicates() -> None:
    with pytest.raises(ValueError, match="out of range"):
        FaultSchedule([Fault(4)], n_wheels=3)
    with pytest.raises(ValueError, match="more than one fault"):
        FaultSchedule([Fault(1, 1.0), Fault(1, 2.0)], n_wheels=3)
