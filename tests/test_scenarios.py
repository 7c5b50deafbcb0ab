"""Scenario files: built-ins load, bad input is refused with the field named."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from omnifault.config import (
    ScenarioError,
    list_scenarios,
    load_scenario,
    parse_fault_spec,
    scenario_from_dict,
    with_overrides,
)

REQUIRED_BUILTINS = {
    "paper", "paper-obstacles", "healthy", "narrow-passage", "fault-while-turning",
    "fault-before-obstacle", "partial-fault", "double-fault", "omni4x-fault", "mecanum-fault",
    "mecanum-double-free", "omni4x-double-locked",
}


def base() -> dict[str, Any]:
    return load_scenario("paper").model_dump(mode="json")


def test_builtins_listed_and_valid() -> None:
    names = set(list_scenarios())
    assert REQUIRED_BUILTINS <= names
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name
        assert sc.controller.dt == sc.dt


def test_paper_matches_public_format() -> None:
    sc = load_scenario("paper")
    assert sc.waypoints == [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2]]
    assert [(f.wheel, f.time, f.kind.value) for f in sc.faults] == [(3, 10.0, "locked")]
    assert sc.robot.wheel_angles_deg == [0, 120, 240]
    assert sc.noise.pose_std == [0.01, 0.01, 0.01]


def test_yaml_round_trip(tmp_path: Path) -> None:
    sc = load_scenario("paper-obstacles")
    f = tmp_path / "s.yaml"
    f.write_text(sc.to_yaml())
    assert load_scenario(f) == sc


def _mutate(path: str, value: Any) -> dict[str, Any]:
    d = base()
    keys = path.split(".")
    cur: Any = d
    for k in keys[:-1]:
        cur = cur[int(k)] if k.isdigit() else cur[k]
    last = keys[-1]
    if last.isdigit():
        cur[int(last)] = value
    else:
        cur[last] = value
    return d


@pytest.mark.parametrize(
    ("path", "value", "expect"),
    [
        ("dt", 0.0, "dt"),
        ("dt", -0.1, "dt"),
        ("duration", float("nan"), "duration"),
        ("start", [0.0, float("inf"), 0.0], "start"),
        ("start", [0.0, 0.0], "start"),
        ("faults.0.wheel", 4, "out of range"),
        ("faults.0.wheel", 0, "faults[0].wheel"),
        ("faults.0.kind", "melted", "faults[0].kind"),
        ("faults.0.time", -1.0, "faults[0].time"),
        ("robot.wheel_radius", -0.05, "robot.wheel_radius"),
        ("robot.wheel_angles_deg", [0, 0, 0], "rank-deficient"),
        ("noise.pose_std", [0.01, 0.01], "pose_std"),
        ("waypoint_tolerance", 0.0, "waypoint_tolerance"),
        ("waypoints", [], "waypoints"),
        ("waypoints", [[1.0, 2.0, 3.0, 4.0]], "waypoint 0"),
        ("controller.horizon", 0, "controller.horizon"),
        ("unknown_key", 1, "unknown_key"),
        ("robot.colour", "red", "robot.colour"),
    ],
)
def test_invalid_field_refused_with_name(path: str, value: Any, expect: str) -> None:
    with pytest.raises(ScenarioError, match=re.escape(expect)):
        scenario_from_dict(_mutate(path, value))


def test_start_inside_obstacle_refused() -> None:
    d = base()
    d["obstacles"] = [{"x": 0.1, "y": 0.0, "radius": 0.1}]
    with pytest.raises(ScenarioError, match=r"start .* inside obstacles\[0\]"):
        scenario_from_dict(d)


def test_waypoint_inside_inflated_obstacle_refused() -> None:
    d = base()
    # 0.3 m from waypoint 1: outside the circle, inside circle + footprint (0.25 m)
    d["obstacles"] = [{"x": 4.0, "y": 2.3, "radius": 0.1}]
    with pytest.raises(ScenarioError, match=r"waypoints\[1\].*footprint"):
        scenario_from_dict(d)


def test_duplicate_wheel_fault_refused() -> None:
    d = base()
    d["faults"] = [{"wheel": 1, "time": 1.0}, {"wheel": 1, "time": 2.0}]
    with pytest.raises(ScenarioError, match="wheel twice"):
        scenario_from_dict(d)


def test_missing_file_and_unknown_builtin(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "nope.yaml")
    with pytest.raises(ScenarioError, match="built-ins: .*paper"):
        load_scenario("no-such-scenario")


def test_bad_yaml_reported(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(f)
    f.write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(ScenarioError, match="mapping"):
        load_scenario(f)


def test_fault_spec_parsing_and_overrides() -> None:
    assert parse_fault_spec("3@10") == {"wheel": 3, "time": 10.0}
    assert parse_fault_spec("1@5:partial=0.5") == {
        "wheel": 1, "time": 5.0, "kind": "partial", "gamma": 0.5}
    assert parse_fault_spec("2@8:stuck=3") == {"wheel": 2, "time": 8.0, "kind": "stuck",
                                               "value": 3.0}
    with pytest.raises(ScenarioError, match="WHEEL@TIME"):
        parse_fault_spec("three at ten")
    sc = load_scenario("paper")
    assert with_overrides(sc, no_fault=True).faults == []
    assert with_overrides(sc, faults=["1@2"]).faults[0].wheel == 1
    assert with_overrides(sc, seed=7).noise.seed == 7
    with pytest.raises(ScenarioError, match="out of range"):
        with_overrides(sc, faults=["5@2"])
