"""The CDR templates of the run log, byte for byte against the rosbags serialiser."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omnifault.logs import messages as M
from omnifault.logs.cdr import CdrWriter, stamp_words
from omnifault.logs.schemas import TOPICS, message_definition, typestore

TS = typestore()
T = TS.types
finite = st.floats(-1e6, 1e6, allow_nan=False)
stamps = st.integers(0, 2**31 * 10**9 - 1)
text = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=12)


def _ref(msg, typename: str) -> bytes:
    return bytes(TS.serialize_cdr(msg, typename))


def _header(ns: int, frame: str):
    s = stamp_words(ns)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=int(s[0]), nanosec=int(s[1])), frame_id=frame
    )


def _pose(v):
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](*v[:3]),
                                       orientation=T["geometry_msgs/msg/Quaternion"](*v[3:7]))


@settings(max_examples=30, deadline=None)
@given(ns=stamps, values=st.lists(finite, min_size=85, max_size=85), child=text)
def test_odometry(ns: int, values: list[float], child: str) -> None:
    v = np.array(values)
    V3 = T["geometry_msgs/msg/Vector3"]
    ref = T["nav_msgs/msg/Odometry"](
        header=_header(ns, "map"), child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(v), covariance=v[7:43]),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=V3(*v[43:46]), angular=V3(*v[46:49])),
            covariance=v[49:85]),
    )  # fmt: skip
    got = M.odometry("map", child).fill(stamp=stamp_words(ns), values=v)
    assert got == _ref(ref, "nav_msgs/msg/Odometry")


@settings(max_examples=30, deadline=None)
@given(ns=stamps, n=st.integers(0, 6), data=st.data())
def test_joint_state_and_transforms(ns: int, n: int, data: st.DataObject) -> None:
    vel = np.array(data.draw(st.lists(finite, min_size=n, max_size=n)), dtype=float)
    names = [f"wheel_{j}" for j in range(1, n + 1)]
    ref = T["sensor_msgs/msg/JointState"](header=_header(ns, ""), name=names,
                                          position=np.zeros(0), velocity=vel, effort=np.zeros(0))
    got = M.joint_state(names).fill(stamp=stamp_words(ns), velocity=vel)
    assert got == _ref(ref, "sensor_msgs/msg/JointState")
    v7 = np.array(data.draw(st.lists(finite, min_size=7, max_size=7)))
    tf = T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](*v7[:3]),
                                          rotation=T["geometry_msgs/msg/Quaternion"](*v7[3:]))
    ref = T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
        header=_header(ns, "map"), child_frame_id="base_link", transform=tf)])  # fmt: skip
    got = M.transforms("map", "base_link").fill(stamp=stamp_words(ns), values=v7)
    assert got == _ref(ref, "tf2_msgs/msg/TFMessage")


@settings(max_examples=30, deadline=None)
@given(ns=st.integers(0, 10**15), n=st.integers(0, 25), seed=st.integers(0, 2**16))
def test_path(ns: int, n: int, seed: int) -> None:
    poses = np.random.default_rng(seed).normal(size=(n, 7))
    pose_ns = ns + 100_000_000 * np.arange(n, dtype=np.int64)
    PS = T["geometry_msgs/msg/PoseStamped"]
    ref = T["nav_msgs/msg/Path"](header=_header(ns, "map"), poses=[
        PS(header=_header(int(t), "map"), pose=_pose(p))
        for t, p in zip(pose_ns, poses, strict=True)])
    values = {"pose_stamps": stamp_words(pose_ns), "poses": poses} if n else {}
    got = M.path("map", n).fill(stamp=stamp_words(ns), **values)
    assert got == _ref(ref, "nav_msgs/msg/Path")


@settings(max_examples=40, deadline=None)
@given(ns=stamps, level=st.integers(0, 3), strings=st.lists(text, min_size=4, max_size=4),
       fixed=st.lists(st.tuples(text, text), max_size=4),
       numbers=st.lists(st.floats(0, 1), max_size=5))  # fmt: skip
def test_diagnostics_with_fixed_width_numbers(ns, level, strings, fixed, numbers) -> None:
    name, message, hardware, key = strings
    numbers_text = [f"{p:.15f}" for p in numbers]
    pairs = list(fixed) + [(f"{key}{i}", None) for i in range(len(numbers))]
    template = M.diagnostics(level, name, message, hardware, pairs, 17)
    kw = {"values": np.array(numbers_text, dtype="S17")} if numbers else {}
    got = template.fill(stamp=stamp_words(ns), **kw)
    KV = T["diagnostic_msgs/msg/KeyValue"]
    values = [KV(key=k, value=v) for k, v in fixed]
    values += [KV(key=f"{key}{i}", value=t) for i, t in enumerate(numbers_text)]
    ref = T["diagnostic_msgs/msg/DiagnosticArray"](header=_header(ns, ""), status=[
        T["diagnostic_msgs/msg/DiagnosticStatus"](level=level, name=name, message=message,
                                                  hardware_id=hardware, values=values)])
    assert got == _ref(ref, "diagnostic_msgs/msg/DiagnosticArray")


def _ref_marker(m: M.Marker, ns: int):
    P, C = T["geometry_msgs/msg/Point"], T["std_msgs/msg/ColorRGBA"]
    return T["visualization_msgs/msg/Marker"](
        header=_header(ns, m.frame_id), ns=m.ns, id=m.id, type=m.type, action=0,
        pose=_pose(m.pose), scale=T["geometry_msgs/msg/Vector3"](*m.scale), color=C(*m.color),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
        frame_locked=m.frame_locked, points=[P(*p) for p in m.points],
        colors=[C(*c) for c in m.colors], texture_resource="",
        texture=T["sensor_msgs/msg/CompressedImage"](header=_header(0, ""), format="",
                                                     data=np.zeros(0, np.uint8)),
        uv_coordinates=[], text="", mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False,
    )  # fmt: skip


def test_marker_array_of_a_scene() -> None:
    from omnifault.logs import RobotScene
    from omnifault.logs.markers import scene_markers

    scene = RobotScene.build(np.radians([90, 210, 330]), 0.2, 0.05, 0.25, 0.1,
                             obstacles=[(1, 2, 0.3), (3, 1, 0.2)], waypoints=[(2, 0), (4, 2)],
                             hypotheses=["healthy"])  # fmt: skip
    markers = scene_markers(scene, frozenset({3}), 1)
    ns = 1_234_567_890_123
    template = M.marker_array(markers)
    got = template.fill(stamp=np.tile(stamp_words(ns), (len(markers), 1)))
    ref = T["visualization_msgs/msg/MarkerArray"](markers=[_ref_marker(m, ns) for m in markers])
    assert got == _ref(ref, "visualization_msgs/msg/MarkerArray")
    assert [m.ns for m in markers].count("wheels") == 3 and markers[-1].color[0] > 0.8


def test_fill_many_is_fill_row_by_row() -> None:
    t = M.odometry("map", "base_link")
    rng = np.random.default_rng(3)
    values = rng.normal(size=(5, M.ODOMETRY_VALUES))
    ns = np.arange(5, dtype=np.int64) * 10**8
    many = t.fill_many(5, stamp=stamp_words(ns), values=values)
    assert [r.tobytes() for r in many] == [
        t.fill(stamp=stamp_words(int(n)), values=v) for n, v in zip(ns, values, strict=True)]


def test_holes_refuse_values_of_the_wrong_size() -> None:
    t = M.joint_state(["a", "b"])
    with pytest.raises(ValueError, match="'velocity' takes 1 x 16 bytes"):
        t.fill(velocity=np.zeros(3))
    w = CdrWriter()
    w.hole("x", 8, 8)
    with pytest.raises(ValueError, match="reserved with 8 bytes"):
        w.hole("x", 4, 4)
    with pytest.raises(ValueError, match=">= 0"):
        stamp_words(-1)


def test_every_topic_type_has_a_definition_the_second_reader_parses() -> None:
    from mcap_ros2._dynamic import generate_dynamic

    for typename in set(TOPICS.values()):
        text_ = message_definition(typename)
        assert typename in generate_dynamic(typename, text_)
