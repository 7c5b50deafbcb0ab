"""The ROS 2 topics a run is logged on, their message types and the types' definitions."""

from __future__ import annotations

from functools import cache
from typing import Any

#: The ROS 2 distribution whose message definitions are written (the current long-term one).
ROS_DISTRO = "jazzy"

#: Topic -> ROS 2 message type, in the order the logger writes them at each control period.
TOPICS: dict[str, str] = {
    "/tf": "tf2_msgs/msg/TFMessage",
    "/odom": "nav_msgs/msg/Odometry",
    "/ground_truth/odom": "nav_msgs/msg/Odometry",
    "/wheels/command": "sensor_msgs/msg/JointState",
    "/wheels/state": "sensor_msgs/msg/JointState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/plan": "nav_msgs/msg/Path",
    "/markers": "visualization_msgs/msg/MarkerArray",
}

#: The fixed frame and the robot's frame.
MAP_FRAME = "map"
BASE_FRAME = "base_link"
#: ``child_frame_id`` of ``/ground_truth/odom`` (the true pose; no transform is published).
TRUE_BASE_FRAME = "ground_truth/base_link"


@cache
def typestore() -> Any:
    """The ``rosbags`` type store of :data:`ROS_DISTRO` (loaded once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores(f"ros2_{ROS_DISTRO}"))


@cache
def message_definition(typename: str) -> str:
    """The ``ros2msg`` text of ``typename`` with its dependencies (what an MCAP schema holds)."""
    text, _ = typestore().generate_msgdef(typename, ros_version=2)
    return str(text)
