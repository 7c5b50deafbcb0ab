"""Reading scenarios: built-in names and YAML files, errors that name the field, overrides."""

from __future__ import annotations

import os
import tempfile
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from omnifault.config.scenario import Scenario
from omnifault.model.validation import printable

#: Largest scenario or campaign file read [bytes] (a scenario at every limit of
#: :mod:`omnifault.config.scenario` fits in far less).
MAX_FILE_BYTES = 2 * 1024 * 1024
#: Most values a YAML document may expand to (anchors and aliases counted at every use).
MAX_YAML_VALUES = 2_000_000

_Loader: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class ScenarioError(ValueError):
    """A scenario file or dict that does not validate; the message names the fields."""


def _dotted(loc: tuple[Any, ...]) -> str:
    """``("faults", 0, "time")`` -> ``faults[0].time``."""
    out = ""
    for part in loc:
        name = printable(part)
        out += f"[{name}]" if isinstance(part, int) else (f".{name}" if out else name)
    return out


def _short(value: Any, limit: int = 60) -> str:
    text = printable(repr(value))
    return text if len(text) <= limit else text[: limit - 3] + "..."


def format_validation_error(err: ValidationError, source: str = "scenario") -> str:
    """One line: the source, then each wrong field with what is allowed (and what was given)."""
    parts = []
    for e in err.errors():
        loc = _dotted(e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        inp = e.get("input")
        shown = (
            "" if isinstance(inp, dict) or _short(inp) in msg else f" (got {_short(inp)})"
        )
        # a check of the whole scenario names its fields in the message itself
        parts.append(f"{loc}: {msg}{shown}" if loc else f"{msg}")
    head = f"{source} is invalid: {parts[0]}"
    if len(parts) > 1:
        head += f" (and {len(parts) - 1} more: " + "; ".join(parts[1:4])
        head += "; ...)" if len(parts) > 4 else ")"
    return head


def scenario_from_dict(data: dict[str, Any], source: str = "scenario") -> Scenario:
    """Validate a mapping into a :class:`Scenario`; raise :class:`ScenarioError` naming fields."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source} must be a YAML mapping, got {type(data).__name__}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(format_validation_error(err, source)) from None


def _builtin_dir() -> Any:
    return resources.files("omnifault") / "scenarios"


def list_scenarios() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(
        p.name.removesuffix(".yaml") for p in _builtin_dir().iterdir() if p.name.endswith(".yaml")
    )


def read_text_file(path: Path, what: str, error: type[ValueError] = ScenarioError) -> str:
    """The UTF-8 text of a user's file, or ``error`` with the path and the reason."""
    if path.is_dir():
        raise error(f"{what} {str(path)!r} is a directory, not a YAML file")
    if not path.exists():
        raise error(f"{what} {str(path)!r} does not exist")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise error(
                f"{what} {str(path)!r} is {size / 2**20:.1f} MiB; the limit is "
                f"{MAX_FILE_BYTES / 2**20:.0f} MiB"
            )
        raw = path.read_bytes()
    except OSError as err:
        raise error(f"{what} {str(path)!r} cannot be read: {err.strerror or err}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise error(
            f"{what} {str(path)!r} is not UTF-8 text (byte 0x{raw[err.start]:02x} on line {line})"
        ) from None


def parse_yaml(text: str, source: str, error: type[ValueError] = ScenarioError) -> Any:
    """The YAML document in ``text`` (safe loader), refusing documents that expand too far."""
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as err:
        raise error(f"{source} is not valid YAML: {' '.join(str(err).split())}") from None
    except RecursionError:
        raise error(f"{source} nests too deeply") from None
    _check_expanded_size(data, source, error)
    return data


def _check_expanded_size(data: Any, source: str, error: type[ValueError]) -> None:
    """Refuse a document with more than :data:`MAX_YAML_VALUES` values once aliases are
    expanded (every later check walks the expanded document)."""
    budget = MAX_YAML_VALUES
    stack = [data]
    while stack:
        node = stack.pop()
        budget -= 1
        if budget < 0:
            raise error(
                f"{source} holds more than {MAX_YAML_VALUES} values (YAML aliases counted at "
                "every use)"
            )
        if isinstance(node, dict):
            stack.extend(node.keys())
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)


def scenario_text(name_or_path: str | Path) -> tuple[str, str]:
    """``(source label, YAML text)`` of a built-in name or a file path."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists() or "/" in str(name_or_path):
        return str(path), read_text_file(path, "scenario file")
    res = _builtin_dir() / f"{name_or_path}.yaml"
    if not res.is_file():
        raise ScenarioError(
            f"no built-in scenario {str(name_or_path)!r}; built-ins: {', '.join(list_scenarios())}"
        )
    return f"built-in scenario {name_or_path!r}", res.read_text(encoding="utf-8")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a built-in scenario (by name) or a YAML file (by path)."""
    source, text = scenario_text(name_or_path)
    return scenario_from_dict(parse_yaml(text, source), source)


def parse_fault_spec(spec: str) -> dict[str, Any]:
    """``WHEEL@TIME[:KIND[=VALUE]]`` -> a fault mapping, e.g. ``3@10``, ``1@5:partial=0.5``,
    ``2@8:stuck=3.0``."""
    try:
        head, _, kind_part = spec.partition(":")
        wheel_s, time_s = head.split("@")
        fault: dict[str, Any] = {"wheel": int(wheel_s), "time": float(time_s)}
        if kind_part:
            kind, _, val = kind_part.partition("=")
            fault["kind"] = kind
            if kind == "partial":
                fault["gamma"] = float(val)
            elif kind == "stuck":
                fault["value"] = float(val)
            elif val:
                raise ValueError
    except ValueError:
        raise ScenarioError(
            f"fault {spec!r} is not WHEEL@TIME[:KIND[=VALUE]] (e.g. 3@10, 3@10:locked, "
            "1@5:partial=0.5, 2@8:stuck=3.0)"
        ) from None
    return fault


def with_overrides(
    scenario: Scenario,
    faults: list[str] | None = None,
    no_fault: bool = False,
    seed: int | None = None,
) -> Scenario:
    """A copy of ``scenario`` with its faults replaced (``faults``), removed (``no_fault``) or
    its noise seed changed; the result is validated again."""
    data = scenario.model_dump(mode="json")
    if no_fault and faults:
        raise ScenarioError("give either --fault or --no-fault, not both")
    if no_fault:
        data["faults"] = []
    elif faults:
        data["faults"] = [parse_fault_spec(f) for f in faults]
    if seed is not None:
        data["noise"]["seed"] = seed
    return scenario_from_dict(data, f"scenario {scenario.name!r} with overrides")


def check_output_dir(path: str | Path, what: str = "--out") -> Path:
    """``path`` as a directory results can be written to, checked before any work is done and
    without writing anything (it is created later, when the results are saved).

    Raises
    ------
    ScenarioError
        ``path`` is a file, lies under a file, or its nearest existing directory cannot be
        written to.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ScenarioError(f"{what} {str(p)!r} is a file, not a directory")
    probe = p
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise ScenarioError(f"{what} {str(p)!r} lies under the file {str(probe)!r}")
    reason = None
    if not os.access(probe, os.W_OK | os.X_OK):
        reason = "permission denied"
    else:
        # access() says yes to root everywhere: try (and remove at once) a file
        try:
            fd, name = tempfile.mkstemp(dir=probe, prefix=".omnifault-probe-")
            os.close(fd)
            os.unlink(name)
        except OSError as err:
            reason = err.strerror or str(err)
    if reason is not None:
        raise ScenarioError(f"{what} {str(p)!r} cannot be written ({str(probe)!r}: {reason})")
    return p
