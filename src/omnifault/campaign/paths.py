"""Field paths into a scenario mapping: ``faults[0].wheel``, ``noise.pose_std``, ``obstacles[*]``.

Grammar: ``name ( "." name | "[" index "]" )*`` where ``index`` is a non-negative integer or
``*`` (every element of the list). Paths are resolved against the plain-dict form of a scenario
(``Scenario.model_dump(mode="json")``), so every field, including defaults, can be addressed.
"""

from __future__ import annotations

import re
from typing import Any

from omnifault.model.validation import printable

Token = str | int  # a mapping key or a list index
WILDCARD = "*"

_TOKEN = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_\-]*)|\[(\d+|\*)\]")


class PathError(ValueError):
    """A field path that is malformed or does not exist in the scenario."""


def parse_path(path: str) -> list[Token | None]:
    """Split ``path`` into keys (str) and indices (int; ``None`` for the ``*`` wildcard).

    Raises
    ------
    PathError
        If the path does not follow the grammar above.
    """
    if not isinstance(path, str) or not path:
        raise PathError(f"a field path must be a non-empty string, got {path!r}")
    tokens: list[Token | None] = []
    pos = 0
    while pos < len(path):
        m = _TOKEN.match(path, pos)
        if m is None or (pos == 0 and path[0] in ".["):
            raise PathError(
                f"path {path!r} is malformed at character {pos} ({path[pos:]!r}); "
                "write e.g. faults[0].wheel, noise.pose_std or obstacles[*]"
            )
        if m.group(1) is not None:
            if pos > 0 and path[pos] != ".":
                raise PathError(f"path {path!r}: expected '.' or '[' at character {pos}")
            tokens.append(m.group(1))
        else:
            idx = m.group(2)
            tokens.append(None if idx == WILDCARD else int(idx))
        pos = m.end()
    return tokens


def format_path(tokens: list[Token | None]) -> str:
    """Inverse of :func:`parse_path`."""
    out = ""
    for t in tokens:
        if isinstance(t, str):
            out += ("." if out else "") + t
        else:
            out += f"[{WILDCARD if t is None else t}]"
    return out


def expand_path(path: str, data: Any) -> list[str]:
    """Concrete paths (wildcards replaced by every index) that exist in ``data``.

    Raises
    ------
    PathError
        Naming ``path`` and the first part of it that does not exist.
    """
    tokens = parse_path(path)
    out: list[list[Token]] = []

    def walk(node: Any, i: int, done: list[Token]) -> None:
        if i == len(tokens):
            out.append(done)
            return
        tok = tokens[i]
        here = printable(format_path(list(done))) or "the scenario"
        if isinstance(tok, str):
            if not isinstance(node, dict):
                raise PathError(
                    f"path {path!r}: {here} is a {_kind(node)}, it has no field {tok!r}"
                )
            if tok not in node:
                fields = ", ".join(sorted(printable(k) for k in node)) or "none"
                raise PathError(
                    f"path {path!r}: {here} has no field {tok!r} (fields: {fields})"
                )
            walk(node[tok], i + 1, [*done, tok])
            return
        if not isinstance(node, list):
            raise PathError(f"path {path!r}: {here} is a {_kind(node)}, not a list")
        if tok is None:  # an empty list matches nothing (e.g. obstacles[*] without obstacles)
            for j in range(len(node)):
                walk(node[j], i + 1, [*done, j])
            return
        if tok >= len(node):
            raise PathError(
                f"path {path!r}: {here} has {len(node)} element(s), index {tok} does not exist"
            )
        walk(node[tok], i + 1, [*done, tok])

    walk(data, 0, [])
    return [format_path(list(t)) for t in out]


def _walk(data: Any, path: str, tokens: list[Token | None]) -> Any:
    """The node at ``tokens``; :class:`PathError` when the path does not lead anywhere."""
    node = data
    for i, tok in enumerate(tokens):
        if tok is None:
            raise PathError(f"a wildcard path cannot be read or written directly, got {path!r}")
        if isinstance(tok, str) and isinstance(node, dict) and tok in node:
            node = node[tok]
        elif isinstance(tok, int) and isinstance(node, list) and tok < len(node):
            node = node[tok]
        else:
            here = format_path(tokens[:i]) or "the scenario"
            what = f"list of {len(node)}" if isinstance(node, list) else _kind(node)
            raise PathError(
                f"path {path!r} does not exist in the sampled scenario ({here} is a {what}: "
                "an earlier vary entry changed its shape)"
            )
    return node


def get_path(data: Any, path: str) -> Any:
    """Value at a concrete ``path`` (no wildcard); :class:`PathError` if it does not exist."""
    return _walk(data, path, parse_path(path))


def set_path(data: Any, path: str, value: Any) -> None:
    """Replace the value at a concrete ``path`` in place; :class:`PathError` if it does not
    exist."""
    tokens = parse_path(path)
    _walk(data, path, tokens)  # the whole path must exist, its last key or index too
    parent = _walk(data, path, tokens[:-1])
    parent[tokens[-1]] = value


def _kind(node: Any) -> str:
    if isinstance(node, dict):
        return "mapping"
    if isinstance(node, list):
        return "list"
    return f"{type(node).__name__} value ({node!r})"
