"""The ROS 2 messages of a run log, written as CDR templates (see :mod:`omnifault.logs.cdr`).

Every builder writes the fields of one standard message type in their declared order (ROS 2
Jazzy definitions, :mod:`omnifault.logs.schemas`); what changes from one control period to the
next is a hole. The numbers go in as ``float64`` rows laid out as the message lays them out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from omnifault.logs.cdr import CdrWriter, Template

#: ``visualization_msgs/Marker`` types and actions used here.
CUBE, SPHERE, CYLINDER, LINE_STRIP, SPHERE_LIST = 1, 2, 3, 4, 7
ADD = 0
#: ``diagnostic_msgs/DiagnosticStatus`` levels.
OK, WARN, ERROR = 0, 1, 2

#: Doubles of a ``nav_msgs/Odometry`` after its frame names: pose (position, orientation),
#: its covariance (6x6, row-major over x, y, z, rotation about x, y, z), twist (linear,
#: angular) and its covariance.
ODOMETRY_VALUES = 7 + 36 + 6 + 36
#: Doubles of a ``geometry_msgs/Pose`` (position, orientation quaternion x, y, z, w).
POSE_VALUES = 7


def _header(w: CdrWriter, frame_id: str, hole: str = "stamp") -> None:
    w.stamp_hole(hole)
    w.string(frame_id)


def odometry(frame_id: str, child_frame_id: str) -> Template:
    """``nav_msgs/msg/Odometry``; holes ``stamp`` and ``values`` (:data:`ODOMETRY_VALUES`)."""
    w = CdrWriter()
    _header(w, frame_id)
    w.string(child_frame_id)
    w.hole("values", 8 * ODOMETRY_VALUES, 8)
    return w.template()


def transforms(frame_id: str, child_frame_id: str) -> Template:
    """``tf2_msgs/msg/TFMessage`` with one transform; holes ``stamp`` and ``values``
    (translation x, y, z and rotation quaternion x, y, z, w)."""
    w = CdrWriter()
    w.sequence(1)
    _header(w, frame_id)
    w.string(child_frame_id)
    w.hole("values", 8 * 7, 8)
    return w.template()


def joint_state(names: Sequence[str]) -> Template:
    """``sensor_msgs/msg/JointState`` with velocities only; holes ``stamp`` and ``velocity``."""
    w = CdrWriter()
    _header(w, "")
    w.sequence(len(names))
    for name in names:
        w.string(name)
    w.sequence(0)  # position
    w.sequence(len(names))
    w.hole("velocity", 8 * len(names), 8)
    w.sequence(0)  # effort
    return w.template()


def path(frame_id: str, n_poses: int) -> Template:
    """``nav_msgs/msg/Path`` of ``n_poses`` poses; holes ``stamp``, ``pose_stamps`` (one per
    pose) and ``poses`` (:data:`POSE_VALUES` each)."""
    w = CdrWriter()
    _header(w, frame_id)
    w.sequence(n_poses)
    for _ in range(n_poses):
        _header(w, frame_id, "pose_stamps")
        w.hole("poses", 8 * POSE_VALUES, 8)
    return w.template()


def diagnostics(
    level: int,
    name: str,
    message: str,
    hardware_id: str,
    values: Sequence[tuple[str, str | None]],
    width: int,
) -> Template:
    """``diagnostic_msgs/msg/DiagnosticArray`` with one status; holes ``stamp`` and
    ``values``: the strings given as None, ``width`` characters each (numbers written with a
    fixed width, so that the layout stays fixed)."""
    w = CdrWriter()
    _header(w, "")
    w.sequence(1)
    w.uint8(level)
    w.string(name)
    w.string(message)
    w.string(hardware_id)
    w.sequence(len(values))
    for key, value in values:
        w.string(key)
        if value is None:
            w.uint32(width + 1)
            w.hole("values", width, 1)
            w.uint8(0)
        else:
            w.string(value)
    return w.template()


@dataclass(frozen=True)
class Marker:
    """One ``visualization_msgs/msg/Marker`` (an ``ADD`` that lasts until replaced).

    Attributes
    ----------
    ns, id, type
        Namespace, identifier and shape (:data:`CUBE`, :data:`CYLINDER`, ...).
    frame_id : str
    pose : (7,) position x, y, z and orientation quaternion x, y, z, w
    scale : (3,) size [m] along the marker's axes
    color : (4,) r, g, b, a in [0, 1]
    points : sequence of (x, y, z)
        Points of a line strip or sphere list.
    colors : sequence of (r, g, b, a)
        One color per point (empty: ``color`` for all).
    frame_locked : bool
        Re-attach the marker to its frame at every render (markers on the robot).
    """

    ns: str
    id: int
    type: int
    frame_id: str
    pose: tuple[float, ...]
    scale: tuple[float, float, float]
    color: tuple[float, float, float, float]
    points: tuple[tuple[float, float, float], ...] = ()
    colors: tuple[tuple[float, float, float, float], ...] = field(default=())
    frame_locked: bool = False


def _marker(w: CdrWriter, m: Marker) -> None:
    _header(w, m.frame_id)
    w.string(m.ns)
    w.int32(m.id)
    w.int32(m.type)
    w.int32(ADD)
    w.float64s(m.pose)
    w.float64s(m.scale)
    w.float32s(m.color)
    w.time(0, 0)  # lifetime: forever
    w.boolean(m.frame_locked)
    w.sequence(len(m.points))
    for p in m.points:
        w.float64s(p)
    w.sequence(len(m.colors))
    for c in m.colors:
        w.float32s(c)
    w.string("")  # texture_resource
    w.time(0, 0)  # texture: sensor_msgs/CompressedImage, empty
    w.string("")
    w.string("")
    w.uint8s(b"")
    w.sequence(0)  # uv_coordinates
    w.string("")  # text
    w.string("")  # mesh_resource
    w.string("")  # mesh_file: visualization_msgs/MeshFile, empty
    w.uint8s(b"")
    w.boolean(False)  # mesh_use_embedded_materials


def marker_array(markers: Sequence[Marker]) -> Template:
    """``visualization_msgs/msg/MarkerArray``; hole ``stamp`` (one per marker)."""
    w = CdrWriter()
    w.sequence(len(markers))
    for m in markers:
        _marker(w, m)
    return w.template()
