"""The run logger: one control period in, the ROS 2 topics out to an MCAP file and a live view.

Messages are CDR-encoded once (:mod:`omnifault.logs.messages`) and handed to the Foxglove SDK,
whose channels deliver them to every sink of the logger's context: an MCAP file (ROS 2
profile, zstd chunks, schemas as ``ros2msg`` definitions) and/or a
:class:`~omnifault.logs.live.LiveServer`. Log times and header stamps are the records' time.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from omnifault.logs import messages
from omnifault.logs.cdr import NS_PER_S, Template, stamp_ns, stamp_words
from omnifault.logs.live import LiveServer
from omnifault.logs.markers import scene_markers
from omnifault.logs.records import RobotScene, StepBatch, StepRecord
from omnifault.logs.schemas import (
    BASE_FRAME,
    MAP_FRAME,
    ROS_DISTRO,
    TOPICS,
    TRUE_BASE_FRAME,
    message_definition,
)

#: Name of the MCAP metadata record describing the run.
METADATA_NAME = "omnifault"
#: ``DiagnosticStatus.name`` and ``hardware_id`` of the fault detector.
DETECTOR_NAME = "omnifault: fault detector"
HARDWARE_ID = "omnifault"
#: Keys of the detector's status, before one ``p_<hypothesis>`` per mode probability.
STATUS_KEYS = ("decided_mode", "failed_wheels", "kind", "planner_status", "waypoint_index")

# (x, y, phi) -> the (x, y, z, rot x, rot y, rot z) indices of a 6x6 row-major covariance
_COV6 = np.array([6 * a + b for a in (0, 1, 5) for b in (0, 1, 5)])
_POSE_AT, _COV_AT, _TWIST_AT = 0, 7, 43
#: Mode probabilities in ``/diagnostics``: fixed width for values in [0, 1] (1e-15 absolute).
PROBABILITY_FORMAT = "%.15f"
_PROBABILITY_WIDTH = 17


def _pose_rows(q: np.ndarray) -> np.ndarray:
    """``geometry_msgs/Pose`` doubles ``(..., 7)`` of planar poses ``(..., 3)``."""
    out = np.zeros((*q.shape[:-1], messages.POSE_VALUES))
    out[..., 0:2] = q[..., 0:2]
    out[..., 5] = np.sin(0.5 * q[..., 2])
    out[..., 6] = np.cos(0.5 * q[..., 2])
    return out


def _odometry_rows(q: np.ndarray, cov: np.ndarray | None, twist: np.ndarray | None) -> np.ndarray:
    """Odometry doubles ``(B, 85)``: pose, its 6x6 covariance (zeros where unknown), twist
    (``vx, vy`` linear, ``wz`` angular; zeros where unknown) and a zero twist covariance."""
    out = np.zeros((q.shape[0], messages.ODOMETRY_VALUES))
    out[:, _POSE_AT : _POSE_AT + 7] = _pose_rows(q)
    if cov is not None:
        out[:, _COV_AT + _COV6] = cov.reshape(-1, 9)
    if twist is not None:
        out[:, [_TWIST_AT, _TWIST_AT + 1, _TWIST_AT + 5]] = twist
    return out


def _grouped(keys: list[Any], encode: Callable[[Any, np.ndarray], np.ndarray]) -> list[bytes]:
    """One message per row: rows of equal key encoded together by ``encode(key, rows)``."""
    out: list[bytes] = [b""] * len(keys)
    groups: dict[Any, list[int]] = {}
    for i, key in enumerate(keys):
        groups.setdefault(key, []).append(i)
    for key, rows in groups.items():
        idx = np.asarray(rows)
        for i, data in zip(rows, encode(key, idx), strict=True):
            out[i] = data.tobytes()
    return out


class RunLogger:
    """Writes the ROS 2 topics of a run, one :meth:`log` per control period.

    Parameters
    ----------
    scene : RobotScene
        The robot and its map.
    mcap : path, optional
        MCAP file to write (replaced if it exists).
    live : LiveServer, optional
        Also publish to this server, paced to its speed.
    metadata : mapping of str to str, optional
        Added to the file's ``omnifault`` metadata record (scenario, controller, seed, ...).

    Examples
    --------
    >>> with RunLogger(scene, mcap="run.mcap") as log:      # doctest: +SKIP
    ...     log.log(StepRecord(t=0.0, x_hat=x, omega_cmd=u))
    """

    def __init__(
        self,
        scene: RobotScene,
        mcap: str | Path | None = None,
        live: LiveServer | None = None,
        metadata: Mapping[str, str] | None = None,
    ) -> None:
        import foxglove
        from foxglove.mcap import MCAPWriteOptions

        if mcap is None and live is None:
            raise ValueError("RunLogger needs an MCAP path, a live server or both")
        self.scene = scene
        self.live = live
        self.path = None if mcap is None else Path(mcap)
        # the channels live as long as their context: keep it
        self._context = ctx = live.context if live is not None else foxglove.Context()
        self._writer: Any = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # compression stays in this thread: the loop shares the cores with the solver
            options = MCAPWriteOptions(profile="ros2", compression_threads=0)
            self._writer = foxglove.open_mcap(
                self.path, allow_overwrite=True, context=ctx, writer_options=options
            )
            self._writer.write_metadata(METADATA_NAME, self._run_metadata(metadata or {}))
        self._channels = {
            topic: foxglove.Channel(
                topic, message_encoding="cdr", context=ctx,
                schema=foxglove.Schema(name=typename, encoding="ros2msg",
                                       data=message_definition(typename).encode()),
            )
            for topic, typename in TOPICS.items()
        }  # fmt: skip
        self._build_templates()
        self._failed: frozenset[int] = frozenset()
        self.periods = 0
        self._last_ns: int | None = None
        self._closed = False
        if live is not None:
            live.begin_run()

    def _run_metadata(self, extra: Mapping[str, str]) -> dict[str, str]:
        s = self.scene
        base = {
            "name": s.name, "ros_distro": ROS_DISTRO, "dt_s": repr(s.dt),
            "hypotheses": json.dumps(list(s.hypotheses)), "joints": json.dumps(s.joint_names),
        }  # fmt: skip
        return {**base, **{str(k): str(v) for k, v in extra.items()}}

    def _build_templates(self) -> None:
        self._tf = messages.transforms(MAP_FRAME, BASE_FRAME)
        self._odom = messages.odometry(MAP_FRAME, BASE_FRAME)
        self._true = messages.odometry(MAP_FRAME, TRUE_BASE_FRAME)
        self._joints = messages.joint_state(self.scene.joint_names)
        self._templates: dict[Any, Template] = {}
        self._dt_ns = stamp_ns(self.scene.dt)
        # the channels' own log (bytes, log time, sink): the wrapper's type checks cost more
        # than the message
        self._log = {topic: ch.base.log for topic, ch in self._channels.items()}

    def _template(self, key: Any, make: Callable[[], Template]) -> Template:
        t = self._templates.get(key)
        if t is None:
            t = self._templates[key] = make()
        return t

    # ---------------------------------------------------------------- periods
    def log(self, rec: StepRecord) -> None:
        """Publish every topic of one control period (times must increase)."""
        self.log_batch(StepBatch.from_records([rec]))

    def log_batch(self, batch: StepBatch) -> None:
        """Publish every topic of consecutive control periods, encoded together (times must
        increase); with a live server each period waits for its time."""
        if self._closed:
            raise RuntimeError("the logger is closed")
        B = len(batch)
        t_ns = np.round(np.asarray(batch.t, dtype=float) * NS_PER_S).astype(np.int64)
        if np.any(np.diff(t_ns) <= 0) or (self._last_ns is not None and t_ns[0] <= self._last_ns):
            raise ValueError("record times must increase (by at least 1 ns)")
        self._last_ns = int(t_ns[-1])
        stamps = stamp_words(t_ns)
        failed = self._failed_rows(batch.decided_mode)
        rows: dict[str, Any] = {
            "/tf": self._tf.fill_many(B, stamp=stamps, values=_pose_rows(batch.x_hat)),
            "/odom": self._odom.fill_many(B, stamp=stamps, values=_odometry_rows(
                batch.x_hat, batch.covariance, batch.twist_hat)),
            "/wheels/command": self._joints.fill_many(B, stamp=stamps, velocity=np.asarray(
                batch.omega_cmd, dtype="<f8")),
            "/diagnostics": self._diagnostics(batch, stamps, failed),
            "/plan": self._plans(batch.plan, stamps, t_ns),
            "/markers": self._marker_arrays(batch.waypoint_index, stamps, failed),
        }  # fmt: skip
        if batch.q_true is not None:
            rows["/ground_truth/odom"] = self._true.fill_many(B, stamp=stamps, values=(
                _odometry_rows(batch.q_true, None, batch.twist_true)))  # fmt: skip
        if batch.omega_actual is not None:
            rows["/wheels/state"] = self._joints.fill_many(B, stamp=stamps, velocity=np.asarray(
                batch.omega_actual, dtype="<f8"))  # fmt: skip
        order = [(self._log[topic], rows[topic]) for topic in TOPICS if topic in rows]
        times = t_ns.tolist()
        for k, t in enumerate(times):
            if self.live is not None:
                self.live.pace(float(batch.t[k]))
            for log, r in order:
                data = r[k]
                log(data if isinstance(data, bytes) else data.tobytes(), t, None)
        self.periods += B

    def _failed_rows(self, decided: np.ndarray) -> list[frozenset[int]]:
        """Wheels decided failed so far, at each row."""
        out = []
        for mode in decided.tolist():
            if mode > 0 and mode not in self._failed:
                self._failed = self._failed | {mode}
            out.append(self._failed)
        return out

    def _diagnostics(
        self, b: StepBatch, stamps: np.ndarray, failed: list[frozenset[int]]
    ) -> list[bytes]:
        text = np.char.mod(PROBABILITY_FORMAT, np.clip(np.nan_to_num(b.probabilities), 0, 1))
        values = np.asarray(text, dtype=f"S{_PROBABILITY_WIDTH}")
        keys = [(int(m), f, k, s, int(w)) for m, f, k, s, w in zip(
            b.decided_mode.tolist(), failed, b.kind, b.status, b.waypoint_index.tolist(),
            strict=True)]  # fmt: skip

        def encode(key: Any, idx: np.ndarray) -> np.ndarray:
            t = self._template(("diagnostics", key), lambda: self._diagnostics_template(*key))
            if values.shape[1] == 0:
                return t.fill_many(len(idx), stamp=stamps[idx])
            return t.fill_many(len(idx), stamp=stamps[idx], values=values[idx])

        return _grouped(keys, encode)

    def _diagnostics_template(
        self, mode: int, failed: frozenset[int], kind: str, status: str, waypoint: int
    ) -> Template:
        wheels = ",".join(str(j) for j in sorted(failed))
        if mode < 0:
            besides = f" besides wheel {wheels}" if wheels else ""
            level, text = messages.ERROR, f"uncontrollable: a wheel failed{besides}; stopped"
        elif mode > 0:
            level, text = messages.WARN, f"wheel {mode} {kind or 'failed'}"
        else:
            level, text = messages.OK, "healthy"
        fixed = [str(mode), wheels, kind, status, str(waypoint)]
        values: list[tuple[str, str | None]] = list(zip(STATUS_KEYS, fixed, strict=True))
        values += [(k, None) for k in self.scene.probability_keys]
        return messages.diagnostics(level, DETECTOR_NAME, text, HARDWARE_ID, values,
                                    _PROBABILITY_WIDTH)  # fmt: skip

    def _plans(self, plan: np.ndarray | None, stamps: np.ndarray, t_ns: np.ndarray) -> list[bytes]:
        B = len(t_ns)
        if plan is None:
            t = self._template(("plan", 0), lambda: messages.path(MAP_FRAME, 0))
            return [r.tobytes() for r in t.fill_many(B, stamp=stamps)]
        lengths = np.sum(~np.isnan(plan[:, :, 0]), axis=1).tolist()

        def encode(n: int, idx: np.ndarray) -> np.ndarray:
            t = self._template(("plan", n), lambda: messages.path(MAP_FRAME, n))
            if n == 0:
                return t.fill_many(len(idx), stamp=stamps[idx])
            pose_ns = t_ns[idx, None] + self._dt_ns * np.arange(n, dtype=np.int64)
            return t.fill_many(len(idx), stamp=stamps[idx], pose_stamps=stamp_words(pose_ns),
                               poses=_pose_rows(plan[idx, :n]))  # fmt: skip

        return _grouped(lengths, encode)

    def _marker_arrays(
        self, waypoint_index: np.ndarray, stamps: np.ndarray, failed: list[frozenset[int]]
    ) -> list[bytes]:
        keys = list(zip(failed, waypoint_index.tolist(), strict=True))

        def encode(key: Any, idx: np.ndarray) -> np.ndarray:
            t = self._template(("markers", key), lambda: messages.marker_array(
                scene_markers(self.scene, key[0], key[1])))  # fmt: skip
            n = t.holes["stamp"].count
            return t.fill_many(len(idx), stamp=np.repeat(stamps[idx, None], n, axis=1))

        return _grouped(keys, encode)

    # ---------------------------------------------------------------- end
    def write_metadata(self, name: str, metadata: Mapping[str, str]) -> None:
        """Add a metadata record to the MCAP file (nothing without one)."""
        if self._writer is not None and metadata:
            self._writer.write_metadata(name, {str(k): str(v) for k, v in metadata.items()})

    def close(self) -> None:
        """Unadvertise the topics and finish the MCAP file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for channel in self._channels.values():
            channel.close()
        if self._writer is not None:
            self._writer.close()

    def __enter__(self) -> RunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
