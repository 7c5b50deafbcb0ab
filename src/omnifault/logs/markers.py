"""The markers of ``/markers``: obstacles, route and waypoints, the robot's outline and wheels.

What they show changes only when a wheel is decided failed (it turns red) or the tracked
waypoint moves on, so the logger keeps one template per such state.
"""

from __future__ import annotations

import math

from omnifault.logs.messages import CUBE, CYLINDER, LINE_STRIP, SPHERE_LIST, Marker
from omnifault.logs.records import RobotScene
from omnifault.logs.schemas import BASE_FRAME, MAP_FRAME

OBSTACLE_HEIGHT_M = 0.5
WHEEL_WIDTH_M = 0.03
GREY = (0.55, 0.55, 0.55, 1.0)
OBSTACLE = (0.85, 0.45, 0.15, 0.9)
ROUTE = (0.3, 0.3, 0.8, 0.6)
REACHED = (0.6, 0.6, 0.6, 1.0)
CURRENT = (0.1, 0.8, 0.2, 1.0)
AHEAD = (0.2, 0.4, 1.0, 1.0)
FOOTPRINT = (0.2, 0.6, 1.0, 0.3)
WHEEL = (0.15, 0.15, 0.15, 1.0)
FAILED = (0.9, 0.05, 0.05, 1.0)


def yaw_quaternion(phi: float) -> tuple[float, float, float, float]:
    """Quaternion ``(x, y, z, w)`` of a rotation by ``phi`` [rad] about z."""
    return (0.0, 0.0, math.sin(0.5 * phi), math.cos(0.5 * phi))


def _pose(x: float, y: float, z: float, phi: float = 0.0) -> tuple[float, ...]:
    return (x, y, z, *yaw_quaternion(phi))


def scene_markers(
    scene: RobotScene, failed_wheels: frozenset[int], waypoint_index: int
) -> list[Marker]:
    """Every marker of the scene (1-based ``failed_wheels`` in red; waypoints before
    ``waypoint_index`` grey, that one green, the others blue)."""
    markers = [
        Marker("obstacles", i, CYLINDER, MAP_FRAME, _pose(x, y, 0.5 * OBSTACLE_HEIGHT_M),
               (2 * r, 2 * r, OBSTACLE_HEIGHT_M), OBSTACLE)
        for i, (x, y, r) in enumerate(scene.obstacles.tolist())
    ]  # fmt: skip
    wps = scene.waypoints.tolist()
    if wps:
        route = tuple((x, y, 0.0) for x, y in [scene.start.tolist(), *wps])
        colors = tuple(
            REACHED if i < waypoint_index else CURRENT if i == waypoint_index else AHEAD
            for i in range(len(wps))
        )
        markers.append(Marker("route", 0, LINE_STRIP, MAP_FRAME, _pose(0, 0, 0),
                              (0.02, 0.0, 0.0), ROUTE, points=route))  # fmt: skip
        markers.append(Marker("waypoints", 0, SPHERE_LIST, MAP_FRAME, _pose(0, 0, 0),
                              (0.12, 0.12, 0.12), AHEAD, points=route[1:],
                              colors=colors))  # fmt: skip
    R = scene.footprint_radius
    markers.append(Marker("footprint", 0, CYLINDER, BASE_FRAME, _pose(0, 0, 0.01),
                          (2 * R, 2 * R, 0.02), FOOTPRINT, frame_locked=True))  # fmt: skip
    L, r = scene.body_radius, scene.wheel_radius
    for j, a in enumerate(scene.wheel_angles.tolist(), start=1):
        # a wheel rolls along the tangent of the body circle at its contact point
        at = _pose(L * math.cos(a), L * math.sin(a), r, a + math.pi / 2)
        color = FAILED if j in failed_wheels else WHEEL
        markers.append(Marker("wheels", j, CUBE, BASE_FRAME, at, (2 * r, WHEEL_WIDTH_M, 2 * r),
                              color, frame_locked=True))  # fmt: skip
    return markers
