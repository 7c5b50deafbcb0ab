"""Waypoint references for the NMPC horizon and their shaping around obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnifault.control import NMPCSettings, WaypointReference
from omnifault.control.reference import shape_around_obstacles

S = NMPCSettings(horizon=10, dt=0.1, path_speed=0.5)


def test_path_reference_samples_the_segment_at_the_nominal_speed() -> None:
    ref = WaypointReference([[2.0, 0.0], [2.0, 2.0]], [0.0, 0.0, 0.3], S)
    r = ref.update(np.array([0.4, 0.1, 0.0]))
    assert r.shape == (11, 3)
    # starts at the projection of the robot on the segment, 0.05 m apart (0.5 m/s * 0.1 s)
    np.testing.assert_allclose(r[:, 0], 0.4 + 0.05 * np.arange(11))
    np.testing.assert_allclose(r[:, 1], 0.0)
    np.testing.assert_allclose(r[:, 2], 0.3)  # [x, y] waypoints keep the start heading
    assert ref.index == 0 and ref.reached == 0 and not ref.done


def test_path_reference_stops_at_the_waypoint() -> None:
    ref = WaypointReference([[1.0, 0.0], [1.0, 1.0]], [0.0, 0.0, 0.0], S)
    r = ref.update(np.array([0.8, 0.0, 0.0]))
    np.testing.assert_allclose(r[-1, :2], [1.0, 0.0])
    assert np.all(np.diff(r[:, 0]) >= 0.0)
    assert np.count_nonzero(np.isclose(r[:, 0], 1.0)) == 7  # 0.8 + 0.05 k clamped at 1.0


def test_waypoint_advances_at_tolerance() -> None:
    ref = WaypointReference([[1.0, 0.0], [1.0, 1.0]], [0.0, 0.0, 0.0], S, tolerance=0.1)
    ref.update(np.array([0.89, 0.0, 0.0]))
    assert ref.reached == 0
    r = ref.update(np.array([0.91, 0.0, 0.0]))
    assert ref.reached == 1 and ref.index == 1
    # the next segment starts at the reached waypoint: the projection of (0.91, 0) onto it
    np.testing.assert_allclose(r[0, :2], [1.0, 0.0])
    np.testing.assert_allclose(r[1:, 1], 0.05 * np.arange(1, 11))
    ref.update(np.array([1.0, 0.95, 0.0]))
    assert ref.done and ref.reached == 2 and ref.index == 1
    np.testing.assert_allclose(ref.update(np.array([0.0, 0.0, 0.0])), [[1.0, 1.0, 0.0]] * 11)


def test_several_waypoints_within_tolerance_at_once() -> None:
    ref = WaypointReference([[0.05, 0.0], [0.0, 0.05], [3.0, 0.0]], [0.0, 0.0, 0.0], S)
    ref.update(np.zeros(3))
    assert ref.reached == 2 and ref.index == 2


def test_setpoint_mode() -> None:
    s = S.model_copy(update={"reference": "setpoint"})
    ref = WaypointReference([[2.0, 1.0, 0.5]], [0.0, 0.0, 0.0], s)
    np.testing.assert_allclose(ref.update(np.zeros(3)), [[2.0, 1.0, 0.5]] * 11)


def test_heading_interpolated_along_the_shorter_arc() -> None:
    start = [0.0, 0.0, math.radians(170.0)]
    ref = WaypointReference([[1.0, 0.0, math.radians(-170.0)]], start, S)
    r = ref.update(np.array([0.5, 0.0, 0.0]))
    # halfway along: 170 deg + 10 deg = 180 deg (not 0 deg through the long way)
    assert math.degrees(r[0, 2]) == pytest.approx(180.0)
    assert np.all(np.diff(r[:, 2]) >= 0.0)
    assert math.degrees(r[-1, 2]) == pytest.approx(190.0)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([[1.0]], [0, 0, 0]), "waypoints must have shape"),
        ((np.zeros((0, 2)), [0, 0, 0]), "waypoints must have shape"),
        (([[np.nan, 1.0]], [0, 0, 0]), "waypoints must be finite"),
        (([[1.0, 1.0]], [0, 0]), "start must be"),
        (([[1.0, 1.0]], [0, np.inf, 0]), "start must be"),
    ],
)
def test_bad_reference_input(args: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        WaypointReference(*args, settings=S)


def test_bad_tolerance_and_pose() -> None:
    with pytest.raises(ValueError, match="tolerance"):
        WaypointReference([[1.0, 0.0]], [0, 0, 0], S, tolerance=0.0)
    ref = WaypointReference([[1.0, 0.0]], [0, 0, 0], S)
    with pytest.raises(ValueError, match="x must be"):
        ref.update(np.array([np.nan, 0.0, 0.0]))


# --- shaping around obstacles -----------------------------------------------------------------


def test_shaping_moves_points_onto_the_circle_sideways() -> None:
    ref = np.zeros((11, 3))
    ref[:, 0] = np.linspace(0.0, 2.0, 11)
    sides = np.zeros(1, dtype=np.int8)
    out = shape_around_obstacles(
        ref, np.array([[1.0, 0.0]]), np.array([0.5]), sides, np.array([0.0, 0.0])
    )
    assert sides[0] == 1  # robot on the line: left
    d = np.hypot(out[:, 0] - 1.0, out[:, 1])
    inside = np.hypot(ref[:, 0] - 1.0, ref[:, 1]) < 0.5
    np.testing.assert_allclose(d[inside], 0.5)
    np.testing.assert_allclose(out[inside, 0], ref[inside, 0])  # moved perpendicular only
    assert np.all(out[inside, 1] > 0.0)
    np.testing.assert_array_equal(out[~inside], ref[~inside])
    # the side is kept while the obstacle is in the way, even from the other side of the line
    out2 = shape_around_obstacles(
        ref, np.array([[1.0, 0.0]]), np.array([0.5]), sides, np.array([0.0, -0.3])
    )
    assert np.all(out2[inside, 1] > 0.0)
    # and forgotten once it is not
    shape_around_obstacles(
        ref + [0.0, 3.0, 0.0], np.array([[1.0, 0.0]]), np.array([0.5]), sides, np.array([0.0, 3.0])
    )
    assert sides[0] == 0


def test_shaping_picks_the_robots_side() -> None:
    ref = np.zeros((11, 3))
    ref[:, 0] = np.linspace(0.0, 2.0, 11)
    sides = np.zeros(1, dtype=np.int8)
    out = shape_around_obstacles(
        ref, np.array([[1.0, 0.0]]), np.array([0.5]), sides, np.array([0.2, -0.1])
    )
    assert sides[0] == -1
    assert np.all(out[:, 1] <= 0.0)


def test_shaping_leaves_setpoints_alone() -> None:
    ref = np.tile([1.0, 0.0, 0.0], (11, 1))
    sides = np.zeros(1, dtype=np.int8)
    out = shape_around_obstacles(ref, np.array([[1.0, 0.0]]), np.array([0.5]), sides, np.zeros(2))
    np.testing.assert_array_equal(out, ref)


def test_shaping_takes_the_shorter_detour_then_the_previous_plan() -> None:
    c, rad = np.array([[1.0, 0.0]]), np.array([0.5])
    ref = np.zeros((11, 3))
    ref[:, 0] = np.linspace(0.0, 2.0, 11)
    ref[:, 1] = -0.05  # the path passes 5 cm right of the centre
    sides = np.zeros(1, dtype=np.int8)
    shape_around_obstacles(ref, c, rad, sides, np.array([0.0, 0.3]))  # robot left of it
    assert sides[0] == -1
    # a path through the centre: the previous plan decides (it went round on the right)
    ref[:, 1] = 0.0
    sides[:] = 0
    guide = np.column_stack([np.linspace(0.0, 2.0, 31), -0.6 * np.sin(np.linspace(0, np.pi, 31))])
    out = shape_around_obstacles(ref, c, rad, sides, np.array([0.0, 0.3]), guide)
    assert sides[0] == -1
    assert np.all(out[:, 1] <= 0.0)


def test_shaping_clearance_keeps_a_feasible_goal() -> None:
    c, rad = np.array([[1.0, 0.0]]), np.array([0.5])
    ref = np.zeros((11, 3))
    ref[:, 0] = np.minimum(np.linspace(0.0, 2.0, 11), 1.55)  # stops at a goal 0.55 m away
    sides = np.zeros(1, dtype=np.int8)
    out = shape_around_obstacles(ref, c, rad, sides, np.zeros(2), clearance=0.2)
    d = np.hypot(out[:, 0] - 1.0, out[:, 1])
    moved = np.hypot(ref[:, 0] - 1.0, ref[:, 1]) < 0.7
    goal = ref[:, 0] == 1.55
    np.testing.assert_allclose(d[moved & ~goal], 0.7)  # onto R + clearance
    np.testing.assert_array_equal(out[goal], ref[goal])  # the goal itself stays
