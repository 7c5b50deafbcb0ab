"""Helpers of the run-log tests: short missions, and two independent readers of run.mcap."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

from omnifault.config import Scenario, load_scenario, scenario_from_dict


def short_mission(
    name: str = "paper-obstacles", duration: float = 14.0, faults: list[dict] | None = None
) -> Scenario:
    """A built-in scenario cut to ``duration`` [s] (a fault early enough to be decided)."""
    d = load_scenario(name).model_dump(mode="json")
    d["name"] = f"{name}-short"
    d["duration"] = duration
    if faults is not None:
        d["faults"] = faults
    return scenario_from_dict(d, f"{name}, {duration:g} s")


def read_with_rosbags(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message by topic as ``(log_time, message)``: the MCAP records through rosbags'
    reader, the CDR through the rosbags ROS 2 Jazzy type store."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with AnyReader([path], default_typestore=store) as reader:
        for conn, t, raw in reader.messages():
            out[conn.topic].append((t, store.deserialize_cdr(raw, conn.msgtype)))
    return dict(out)


def read_with_mcap(path: Path) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, dict]]:
    """Messages by topic (``mcap`` reader, ``mcap-ros2-support`` decoding from the schema text
    stored in the file) and the metadata records by name."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
            log_time_order=False
        ):
            out[channel.topic].append((message.log_time, decoded))
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return dict(out), meta


def stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
