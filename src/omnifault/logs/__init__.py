"""Run logs with ROS 2 message types: MCAP files and a live Foxglove view.

Plain data in (:class:`RobotScene` once, a :class:`StepRecord` per control period), the
standard ROS 2 topics out (:data:`TOPICS`), CDR-encoded, to an MCAP file that Foxglove and ROS 2
tooling open directly and/or to a Foxglove WebSocket server (:class:`LiveServer`). Nothing here
knows the simulator: :mod:`omnifault.sim.recording` feeds it from the closed loop.

Writing needs the ``logs`` extra (``pip install omnifault[logs]``: the Foxglove SDK, and
``rosbags`` for the message definitions).
"""

from omnifault.logs.layout import LAYOUT_FILE, foxglove_layout
from omnifault.logs.live import DEFAULT_PORT, LiveServer, LiveServerError, check_port, check_speed
from omnifault.logs.logger import DETECTOR_NAME, METADATA_NAME, RunLogger
from omnifault.logs.records import RobotScene, StepBatch, StepRecord, slug
from omnifault.logs.schemas import BASE_FRAME, MAP_FRAME, ROS_DISTRO, TOPICS, TRUE_BASE_FRAME

__all__ = [
    "BASE_FRAME",
    "DEFAULT_PORT",
    "DETECTOR_NAME",
    "LAYOUT_FILE",
    "MAP_FRAME",
    "METADATA_NAME",
    "ROS_DISTRO",
    "TOPICS",
    "TRUE_BASE_FRAME",
    "LiveServer",
    "LiveServerError",
    "RobotScene",
    "RunLogger",
    "StepBatch",
    "StepRecord",
    "check_port",
    "check_speed",
    "foxglove_layout",
    "slug",
]
