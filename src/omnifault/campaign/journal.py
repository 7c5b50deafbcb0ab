"""The campaign journal: an append-only JSON-lines file of finished rows, the source of truth.

Every finished (run, controller) is one JSON object on one line, appended, flushed and synced
(``fsync``) the moment it arrives. Each record carries the ``fingerprint`` of its campaign, so a
directory's identity does not depend on ``campaign.json`` alone.

Reading never drops a good row: a line that is not UTF-8, not JSON, or JSON that is not a
campaign record (wrong shape) is skipped and reported by its line number
(:class:`SkippedLine`); every valid line before and after it is kept. Only a last line without
its newline that does not parse (torn by a crash mid-write) is cut off, and only by
:meth:`Journal.repair`, when a campaign resumes; a complete record that merely lost its newline
gets the newline back.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

JOURNAL = "journal.jsonl"
#: How many skipped lines :func:`describe_skipped` names before it says "and N more".
SHOWN_SKIPPED = 8


@dataclass(frozen=True)
class SkippedLine:
    """A journal line that holds no usable row: its 1-based line number and why."""

    line: int
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {"line": self.line, "reason": self.reason}


@dataclass
class JournalContents:
    """What :meth:`Journal.read` found.

    Attributes
    ----------
    records : list of dict
        The valid records, in file order.
    skipped : list of SkippedLine
        Damaged lines (kept in the file, left out of ``records``).
    good_bytes : int
        Length of the file up to the end of its last complete line.
    tail : bytes
        What follows the last newline (empty unless the last write was torn).
    complete_tail : bool
        Whether ``tail`` is one whole JSON value that only lacks its newline (then it is in
        ``records`` or ``skipped`` like any line); otherwise a non-empty ``tail`` is a line
        torn mid-write.
    """

    records: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[SkippedLine] = field(default_factory=list)
    good_bytes: int = 0
    tail: bytes = b""
    complete_tail: bool = False


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


#: Keys every record must hold, with a test of the value and what is expected.
_REQUIRED: tuple[tuple[str, Any, str], ...] = (
    ("run", lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    ("controller", lambda v: isinstance(v, str) and bool(v), "a controller name"),
    ("status", lambda v: isinstance(v, str) and bool(v), "a status string"),
    ("seed", _is_int, "an integer"),
)
#: Keys that may be missing or null, else must pass the test.
_OPTIONAL: tuple[tuple[str, Any, str], ...] = (
    ("fingerprint", lambda v: isinstance(v, str), "a string"),
    ("campaign", lambda v: isinstance(v, str), "a string"),
    ("redraws", lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    ("error", lambda v: isinstance(v, str), "a string"),
    ("params", lambda v: isinstance(v, dict), "a mapping"),
    ("metrics", lambda v: isinstance(v, dict), "a mapping"),
    ("layout", lambda v: isinstance(v, dict), "a mapping"),
)


def record_problem(obj: Any) -> str | None:
    """Why ``obj`` (a parsed JSON line) is not a campaign record, or ``None`` if it is one."""
    if not isinstance(obj, dict):
        return f"JSON {type(obj).__name__}, not a campaign record (an object)"
    for key, ok, what in _REQUIRED:
        if key not in obj:
            return f"not a campaign record (no {key!r})"
        if not ok(obj[key]):
            return f"not a campaign record ({key!r} is {_short(obj[key])}, not {what})"
    for key, ok, what in _OPTIONAL:
        if obj.get(key) is not None and not ok(obj[key]):
            return f"not a campaign record ({key!r} is {_short(obj[key])}, not {what})"
    return None


def _short(value: Any, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _decode(raw: bytes) -> tuple[Any, str | None]:
    """``(value, None)`` for a line holding one JSON value, ``(None, reason)`` otherwise."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        return None, f"not UTF-8 (byte 0x{raw[err.start]:02x} at column {err.start + 1})"
    try:
        return json.loads(text), None
    except RecursionError:
        return None, "not JSON (nested too deeply)"
    except ValueError as err:  # JSONDecodeError, and integers too long to convert
        return None, f"not JSON ({getattr(err, 'msg', None) or err})"


def parse_line(raw: bytes) -> tuple[dict[str, Any] | None, str | None]:
    """``(record, None)`` for a valid line, ``(None, reason)`` for a damaged one."""
    obj, reason = _decode(raw)
    if reason is None:
        reason = record_problem(obj)
    return (obj, None) if reason is None else (None, reason)


def describe_skipped(path: str | Path, skipped: Sequence[SkippedLine]) -> str:
    """One line naming the file and the skipped lines (the first :data:`SHOWN_SKIPPED`)."""
    shown = ", ".join(f"line {s.line} ({s.reason})" for s in skipped[:SHOWN_SKIPPED])
    more = len(skipped) - SHOWN_SKIPPED
    tail = f" and {more} more" if more > 0 else ""
    n = len(skipped)
    return f"{path}: skipped {n} damaged line{'s' if n != 1 else ''}: {shown}{tail}"


class Journal:
    """Append-only JSON-lines file of finished rows, flushed and synced per row."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fh: Any = None
        #: Damaged lines found by the last :meth:`load` or :meth:`read`.
        self.skipped: list[SkippedLine] = []

    def read(self) -> JournalContents:
        """Every valid record and every damaged line; changes nothing on disk.

        Raises
        ------
        OSError
            If the file exists but cannot be read.
        """
        if not self.path.exists():
            self.skipped = []
            return JournalContents()
        with open(self.path, "rb") as fh:
            data = fh.read()
        out = JournalContents()
        *lines, tail = data.split(b"\n")
        for number, line in enumerate(lines, start=1):
            if line.strip():
                self._take(out, number, line)
        out.good_bytes = len(data) - len(tail)
        out.tail = tail
        if tail.strip() and _decode(tail)[1] is None:
            # one whole JSON value that only lacks its newline: a line, not a torn write
            out.complete_tail = True
            self._take(out, len(lines) + 1, tail)
        self.skipped = out.skipped
        return out

    @staticmethod
    def _take(out: JournalContents, number: int, line: bytes) -> None:
        rec, reason = parse_line(line)
        if rec is not None:
            out.records.append(rec)
        else:
            out.skipped.append(SkippedLine(number, str(reason)))

    def repair(self, contents: JournalContents) -> None:
        """Make the file end with a newline: give a complete last line its newline, or cut a
        torn last line (never a complete record) off."""
        if not contents.tail:
            return
        if contents.complete_tail:
            with open(self.path, "ab") as fh:
                fh.write(b"\n")
        else:
            with open(self.path, "r+b") as fh:
                fh.truncate(contents.good_bytes)

    def load(self) -> list[dict[str, Any]]:
        """The valid records (damaged lines in :attr:`skipped`), after :meth:`repair`."""
        contents = self.read()
        self.repair(contents)
        return contents.records

    def append(self, record: dict[str, Any]) -> None:
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - kept open
        self._fh.write(json.dumps(record, allow_nan=True) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
