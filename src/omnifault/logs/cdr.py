"""ROS 2 CDR payloads (XCDR1, little endian) built from templates with fixed-size holes.

A ROS 2 message on the wire is a 4-byte encapsulation header followed by the fields in their
declared order; a primitive of ``s`` bytes starts at a multiple of ``min(s, 8)`` counted from the
end of the header, a string is a ``uint32`` length (terminating NUL included) then its bytes and
the NUL, a sequence a ``uint32`` count then its elements, a fixed array its elements alone.

Most of what the logger writes has the same layout at every control period (the frame names,
the joint names, the horizon length and the obstacles do not change), so a message is written
once as a :class:`Template` whose time stamps and numbers are *holes*, and each period only
fills the holes: a few array copies instead of one Python call per field. A message library's
serialiser costs 0.3-1 ms per period for the eight topics, more than the control step itself
(``benchmarks/mcap_overhead.py``); the tests check every template byte for byte against the
``rosbags`` serialiser and read the files back with two independent decoders.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Encapsulation header of a little-endian plain CDR payload.
CDR_LE = b"\x00\x01\x00\x00"
_HEADER = len(CDR_LE)
_I32 = struct.Struct("<i")
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
_F32 = struct.Struct("<f")

NS_PER_S = 1_000_000_000


def stamp_ns(t: float) -> int:
    """Time ``t`` [s] as integer nanoseconds (the MCAP log time and the header stamps)."""
    return int(round(t * NS_PER_S))


def stamp_words(t_ns: int | NDArray[np.int64]) -> NDArray[np.uint32]:
    """``builtin_interfaces/Time`` ``[sec, nanosec]`` of non-negative nanoseconds, as the two
    ``uint32`` words of its layout (``(2,)`` or ``(..., 2)``)."""
    ns = np.asarray(t_ns, dtype=np.int64)
    if np.any(ns < 0):
        raise ValueError("time stamps must be >= 0 (simulation or epoch time)")
    return np.stack([ns // NS_PER_S, ns % NS_PER_S], axis=-1).astype("<u4")


class CdrWriter:
    """Appends fields to one CDR payload; :meth:`hole` reserves a fixed-size part to fill later.

    Examples
    --------
    >>> w = CdrWriter()
    >>> w.uint8(1); w.float64(2.0)
    >>> len(w.template().data)  # header, 1 byte, 7 of padding, 8
    20
    """

    __slots__ = ("_buf", "_holes")

    def __init__(self) -> None:
        self._buf = bytearray(CDR_LE)
        self._holes: dict[str, tuple[int, list[int]]] = {}

    def _align(self, n: int) -> None:
        pad = -(len(self._buf) - _HEADER) % n
        if pad:
            self._buf.extend(bytes(pad))

    def uint8(self, v: int) -> None:
        self._buf.append(int(v) & 0xFF)

    def boolean(self, v: bool) -> None:
        self._buf.append(1 if v else 0)

    def int32(self, v: int) -> None:
        self._align(4)
        self._buf += _I32.pack(int(v))

    def uint32(self, v: int) -> None:
        self._align(4)
        self._buf += _U32.pack(int(v))

    def float32(self, v: float) -> None:
        self._align(4)
        self._buf += _F32.pack(float(v))

    def float64(self, v: float) -> None:
        self._align(8)
        self._buf += _F64.pack(float(v))

    def float32s(self, values: ArrayLike) -> None:
        """A fixed array of ``float32`` (no count)."""
        self._align(4)
        self._buf += np.asarray(values, dtype="<f4").tobytes()

    def float64s(self, values: ArrayLike) -> None:
        """A fixed array of ``float64`` (no count)."""
        self._align(8)
        self._buf += np.asarray(values, dtype="<f8").tobytes()

    def string(self, s: str) -> None:
        b = s.encode()
        self.uint32(len(b) + 1)
        self._buf += b
        self._buf.append(0)

    def sequence(self, n: int) -> None:
        """The count of a sequence; its elements follow."""
        self.uint32(n)

    def uint8s(self, values: bytes) -> None:
        """A ``uint8[]`` sequence (count and bytes)."""
        self.sequence(len(values))
        self._buf += values

    def time(self, sec: int = 0, nanosec: int = 0) -> None:
        """A ``builtin_interfaces/Time`` or ``Duration`` of fixed value."""
        self.int32(sec)
        self.uint32(nanosec)

    def hole(self, name: str, size: int, align: int) -> None:
        """Reserve ``size`` bytes aligned to ``align`` for the values of ``name``.

        The same name may be reserved several times with the same size (the stamp of every
        pose of a path): :meth:`Template.fill` takes one row per reservation.
        """
        if size:  # nothing of an empty sequence is aligned
            self._align(align)
        old = self._holes.get(name)
        if old is not None and old[0] != size:
            raise ValueError(f"hole {name!r} was reserved with {old[0]} bytes, now {size}")
        self._holes.setdefault(name, (size, []))[1].append(len(self._buf))
        self._buf.extend(bytes(size))

    def stamp_hole(self, name: str = "stamp") -> None:
        """A ``builtin_interfaces/Time`` filled at each message."""
        self.hole(name, 8, 4)

    def template(self) -> Template:
        """The payload written so far, with its holes."""
        holes = {
            name: Hole(np.asarray(offs, dtype=np.intp), size)
            for name, (size, offs) in self._holes.items()
        }
        return Template(bytes(self._buf), holes)


@dataclass(frozen=True)
class Hole:
    """Offsets ``(count,)`` of a hole's reservations and the size of each [bytes]."""

    offsets: NDArray[np.intp]
    size: int

    @property
    def count(self) -> int:
        return int(self.offsets.shape[0])

    @property
    def nbytes(self) -> int:
        """Bytes one message's values fill."""
        return self.count * self.size

    @property
    def index(self) -> NDArray[np.intp]:
        """Byte indices ``(count, size)`` of every reservation."""
        return self.offsets[:, None] + np.arange(self.size)


class Template:
    """A CDR payload with holes: :meth:`fill` writes one message, :meth:`fill_many` several.

    Parameters
    ----------
    data : bytes
        The payload with zeros in the holes.
    holes : dict of str to Hole
    """

    __slots__ = ("data", "holes", "_index", "_slices")

    def __init__(self, data: bytes, holes: dict[str, Hole]) -> None:
        self.data = data
        self.holes = holes
        # one reservation: a slice of the payload; several: their byte indices
        self._slices = {n: (int(h.offsets[0]), int(h.offsets[0]) + h.size)
                        for n, h in holes.items() if h.count == 1}  # fmt: skip
        self._index = {n: h.index for n, h in holes.items() if h.count > 1}

    def fill(self, **values: bytes | NDArray[Any]) -> bytes:
        """One message. Each hole's values are bytes, or a contiguous array whose bytes are
        laid out as the message lays them out (``'<f8'`` for doubles, ``'<u4'`` pairs for
        stamps); a hole reserved ``count`` times takes ``count`` rows."""
        buf = bytearray(self.data)
        for name, v in values.items():
            mv = memoryview(v)  # type: ignore[arg-type]
            hole = self._slices.get(name)
            if hole is not None:
                a, b = hole
                if mv.nbytes != b - a:
                    raise self._size_error(name, mv.nbytes)
                buf[a:b] = mv
            else:
                idx = self._index[name]
                if mv.nbytes != idx.size:
                    raise self._size_error(name, mv.nbytes)
                np.frombuffer(buf, dtype=np.uint8)[idx] = np.frombuffer(
                    mv.cast("B"), dtype=np.uint8
                ).reshape(idx.shape)
        return bytes(buf)

    def fill_many(self, n: int, **values: NDArray[Any]) -> NDArray[np.uint8]:
        """``n`` messages as rows ``(n, len(data))``: each value holds ``n`` messages' bytes."""
        out = np.tile(np.frombuffer(self.data, dtype=np.uint8), (n, 1))
        for name, v in values.items():
            hole = self.holes[name]
            raw = np.ascontiguousarray(v)
            if raw.nbytes != n * hole.nbytes:
                raise self._size_error(name, raw.nbytes // max(n, 1))
            out[:, hole.index] = raw.view(np.uint8).reshape(n, hole.count, hole.size)
        return out

    def _size_error(self, name: str, got: int) -> ValueError:
        h = self.holes[name]
        return ValueError(f"hole {name!r} takes {h.count} x {h.size} bytes per message, got {got}")
