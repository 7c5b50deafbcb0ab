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
        ({"wheel": 1, "time": 2.0, "until": 2.0}, "after its onset"),
        ({"wheel": 1, "time": 2.0, "until": float("inf")}, "after its onset"),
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


def test_transient_fault_acts_from_onset_to_end() -> None:
    s = FaultSchedule([Fault(2, 5.0, "locked", until=6.0)], n_wheels=3)
    assert s.apply([1.0, 2.0, 3.0], 4.9).tolist() == [1.0, 2.0, 3.0]
    assert s.apply([1.0, 2.0, 3.0], 5.0).tolist() == [1.0, 0.0, 3.0]
    assert s.apply([1.0, 2.0, 3.0], 5.99).tolist() == [1.0, 0.0, 3.0]
    assert s.apply([1.0, 2.0, 3.0], 6.0).tolist() == [1.0, 2.0, 3.0]
    assert s.change_times() == (5.0, 6.0)
    assert s.failed_wheels(6.5) == ()


def test_kinematic_plant_releases_a_jammed_wheel_mid_period() -> None:
    from omnifault.model import RobotParams, step_exact
    from omnifault.sim.plant import KinematicPlant

    p = RobotParams()
    s = FaultSchedule([Fault(1, 0.0, "locked", until=0.05)], n_wheels=3)
    plant = KinematicPlant(p, s, 0.1, np.random.default_rng(0))
    plant.reset(np.zeros(3))
    w = np.array([4.0, -2.0, 1.0])
    q = plant.step(w, 0.0)
    # first half with wheel 1 locked, second half healthy
    half = step_exact(p, np.zeros(3), w * [0.0, 1.0, 1.0], 0.05)
    np.testing.assert_allclose(q, step_exact(p, half, w, 0.05), atol=1e-12)
    np.testing.assert_allclose(plant.last_omega_actual, w * [0.5, 1.0, 1.0])


@pytest.mark.parametrize(
    ("until", "msg"),
    [(9.0, "until = 9.0 s must be after the onset"), (99.0, r"faults\[0\].until = 99.0 s")],
)
def test_scenario_fault_end_validated(until: float, msg: str) -> None:
    from omnifault.config import ScenarioError, load_scenario, scenario_from_dict

    d = load_scenario("paper").model_dump(mode="json")
    d["faults"] = [{"wheel": 3, "time": 10.0, "kind": "locked", "until": until}]
    with pytest.raises(ScenarioError, match=msg):
        scenario_from_dict(d)
    d["faults"][0]["until"] = 11.0
    assert scenario_from_dict(d).fault_list()[0].until == 11.0
