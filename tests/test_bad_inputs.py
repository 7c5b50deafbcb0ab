"""Bad scenario files and arguments are refused cleanly: exit code 2, one line naming the field or
the file, no traceback, nothing written."""

from __future__ import annotations

import copy
import os
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from omnifault.cli import app
from omnifault.config import (
    MAX_FILE_BYTES,
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_from_dict,
)
from omnifault.config.scenario import MAX_STEPS

runner = CliRunner()


def small() -> dict[str, Any]:
    """A short valid mission (2 s, one waypoint, one obstacle, one fault)."""
    return {
        "name": "small", "dt": 0.1, "duration": 2.0, "start": [0.0, 0.0, 0.0],
        "waypoints": [[0.4, 0.0]], "obstacles": [{"x": 0.0, "y": 1.5, "radius": 0.2}],
        "faults": [{"wheel": 3, "time": 1.0, "kind": "locked"}],
        "controller": {"horizon": 10},
    }


def _write(tmp_path: Path, data: Any, name: str = "s.yaml") -> Path:
    f = tmp_path / name
    f.write_text(yaml.safe_dump(data, sort_keys=False))
    return f


def refused(args: list[str], *expect: str) -> str:
    """Run the CLI; assert a clean refusal whose one line holds every ``expect``."""
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1, res.output
    assert lines[0].startswith("error: ")
    for e in expect:
        assert e in lines[0], (e, lines[0])
    return lines[0]


@pytest.mark.parametrize(
    ("change", "expect"),
    [
        ({"duration": 1.0e9}, ["duration / dt", str(MAX_STEPS)]),
        ({"robot": {"wheel_radius": 1.0e308}}, ["robot.wheel_radius", "less than or equal"]),
        ({"robot": {"body_radius": 1e-300}}, ["robot.body_radius"]),
        ({"plant": {"type": "mujoco", "mujoco": {"bogus_key": 1}}}, ["plant.mujoco.bogus_key"]),
        ({"plant": {"type": "kinematic", "mujoco": {"timestep": 0.002}}}, ["plant.mujoco"]),
        ({"faults": [{"wheel": 3, "time": 5.0}]}, ["faults[0].time", "end of the mission"]),
        ({"duration": 0.05}, ["duration", "shorter than one control period"]),
        ({"dt": True}, ["dt", "valid number"]),
        ({"controller": {"horizon": 10.5}}, ["controller.horizon"]),
        ({"controller": {"horizon": 10.0}}, ["controller.horizon", "valid integer"]),
        ({"controller": {"obstacle_margin": True}}, ["controller.obstacle_margin"]),
        ({"controller": {"solver": {"max_iter": "20"}}}, ["controller.solver.max_iter"]),
        ({"faults": [{"wheel": 1, "time": 1.0, "kind": "stuck", "value": 25.0}]},
         ["faults[0].value", "max_wheel_speed"]),
        ({"noise": {"pose_std": [0.01, 0.01]}}, ["noise.pose_std"]),
        ({"waypoints": [[0.0, 1.5]]}, ["waypoints[0]", "inside obstacles[0]"]),
        ({"obstacles": [{"x": 1e9, "y": 0.0, "radius": 1.0}]}, ["obstacles[0].x"]),
        ({"bogus": 1}, ["bogus", "Extra inputs"]),
        ({"obstacles": [{"x": 0.1, "y": 0.0, "radius": 0.2, "vx": 0.5}]},
         ["start", "inside the moving obstacles[0] at t = 0"]),
        ({"obstacles": [{"radius": 0.2, "path": [[0.0, 1.0, 1.0]]}]}, ["obstacles[0].path"]),
        ({"obstacles": [{"x": 1.0, "y": 1.0, "radius": 0.2, "vx": "fast"}]}, ["obstacles[0].vx"]),
        ({"noise": {"obstacle_std": -1.0}}, ["noise.obstacle_std"]),
        ({"controller": {"obstacle_prediction": "oracle"}}, ["controller.obstacle_prediction"]),
    ],
)
def test_bad_field_refused_naming_it(
    tmp_path: Path, change: dict[str, Any], expect: list[str]
) -> None:
    data = small()
    for k, v in change.items():
        data[k] = ({**data[k], **v} if isinstance(v, dict) and isinstance(data.get(k), dict)
                   else v)  # fmt: skip
    f = _write(tmp_path, data)
    out = tmp_path / "out"
    line = refused(["run", str(f), "--out", str(out)], str(f), *expect)
    assert not out.exists(), line


def test_pose_std_error_prints_the_value_once(tmp_path: Path) -> None:
    data = small()
    data["noise"] = {"pose_std": [0.01, -1.0, 0.01]}
    line = refused(["run", str(_write(tmp_path, data))], "noise.pose_std")
    assert line.count("-1.0") == 1, line


def test_non_utf8_file_named(tmp_path: Path) -> None:
    f = tmp_path / "latin1.yaml"
    f.write_bytes(yaml.safe_dump(small()).encode() + b"description: caf\xe9\n")
    for args in (["run", str(f)], ["scenario", "show", str(f)]):
        refused(args, str(f), "not UTF-8", "0xe9", "line")


def test_directory_as_scenario_named(tmp_path: Path) -> None:
    refused(["run", str(tmp_path)], str(tmp_path), "is a directory")


def test_missing_file_named(tmp_path: Path) -> None:
    refused(["run", str(tmp_path / "nope.yaml")], "nope.yaml", "does not exist")


def test_big_file_refused_before_parsing(tmp_path: Path) -> None:
    f = tmp_path / "big.yaml"
    rows = "".join(f"  - [{i % 97}.5, {i % 89}.25]\n" for i in range(550_000))
    f.write_text("name: big\nwaypoints:\n" + rows)
    assert f.stat().st_size > MAX_FILE_BYTES
    t0 = time.perf_counter()
    refused(["run", str(f)], str(f), "MiB", "limit")
    assert time.perf_counter() - t0 < 10.0  # no parse of 10 MB; the loose bound only catches one


def test_many_waypoints_in_a_small_file_refused(tmp_path: Path) -> None:
    data = small()
    data["waypoints"] = [[1.0, 0.0]] * 20_001
    refused(["run", str(_write(tmp_path, data))], "waypoints", "at most 10000")


def test_yaml_alias_bomb_refused(tmp_path: Path) -> None:
    text = "a: &a [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]\n"
    for i in range(1, 8):
        text += f"{chr(97 + i)}: &{chr(97 + i)} [" + ", ".join([f"*{chr(96 + i)}"] * 10) + "]\n"
    f = tmp_path / "bomb.yaml"
    f.write_text(text + "name: x\nwaypoints: [[1, 0]]\n")
    refused(["run", str(f)], str(f), "more than")


@pytest.mark.parametrize("where", ["file", "under-file", "unwritable"])
def test_out_refused_before_the_mission_runs(tmp_path: Path, where: str) -> None:
    f = _write(tmp_path, small())
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    out = {
        "file": blocker,
        "under-file": blocker / "sub",
        "unwritable": Path("/proc/omnifault-test/out"),
    }[where]
    t0 = time.perf_counter()
    line = refused(["run", str(f), "--out", str(out)], str(out))
    # refused before the mission ran (the mission alone takes longer than a refusal)
    assert time.perf_counter() - t0 < 5.0, line
    assert blocker.read_text() == "x"
    refused(["reproduce-paper", "--out", str(out), "--no-plots"], str(out))


def test_units_in_brackets_are_printed(tmp_path: Path) -> None:
    res = runner.invoke(app, ["run", str(_write(tmp_path, small()))])
    assert res.exit_code == 0, res.output
    for label in ("time to goal [s]", "delay / bound [s]", "solve median/p95/max [ms]",
                  "tracking RMSE [m]"):  # fmt: skip
        assert label in res.output
    res = runner.invoke(app, ["lie", "--help"])
    assert "Wheel radius r [m]" in res.output


# ------------------------------------------------------------------------ property tests

_LEAVES = st.one_of(
    st.none(), st.booleans(), st.integers(-10**12, 10**12),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(-5, 5), max_size=4), st.just({}), st.just({"x": 1}),
)


def _paths(d: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(d, dict):
        for k, v in d.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out += _paths(v, (*prefix, i))
    return out


def _mutate(data: dict[str, Any], path: tuple[Any, ...], op: str, value: Any) -> dict[str, Any]:
    d = copy.deepcopy(data)
    node = d
    for key in path[:-1]:
        node = node[key]
    last = path[-1]
    if op == "delete" and isinstance(node, dict):
        node.pop(last, None)
    elif op == "extra" and isinstance(node, dict):
        node[f"extra_{last}"] = value
    else:
        node[last] = value
    return d


def _full() -> dict[str, Any]:
    d = load_scenario("paper-obstacles").model_dump(mode="json")
    d["faults"] = [{"wheel": 2, "time": 3.0, "kind": "stuck", "value": 2.0}]
    return d


_FULL = _full()
_FULL_PATHS = _paths(_FULL)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.sampled_from(_FULL_PATHS), st.sampled_from(["set", "delete", "extra"]), _LEAVES,
)
def test_mutated_scenarios_load_or_are_refused(path: tuple[Any, ...], op: str, value: Any) -> None:
    data = _mutate(_FULL, path, op, value)
    try:
        sc = scenario_from_dict(data)
    except ScenarioError as err:
        assert "\n" not in str(err) and str(err).startswith("scenario is invalid: ")
    else:
        assert isinstance(sc, Scenario)


_RUNNABLE = small()
_RUN_PATHS = [p for p in _paths(_RUNNABLE) if p[0] not in ("controller", "robot")]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.sampled_from(_RUN_PATHS), st.sampled_from(["set", "delete", "extra"]), _LEAVES)
def test_mutated_scenarios_run_or_are_refused_by_the_cli(
    tmp_path: Path, path: tuple[Any, ...], op: str, value: Any
) -> None:
    data = _mutate(_RUNNABLE, path, op, value)
    if isinstance(data.get("duration"), int | float) and not isinstance(data["duration"], bool):
        # a valid run stays short: the limit on steps is tested above
        data["duration"] = min(abs(float(data["duration"])), 3.0) or 1.0
    f = tmp_path / f"m{os.getpid()}-{abs(hash((path, op, repr(value))))}.yaml"
    f.write_text(yaml.safe_dump(data, sort_keys=False))
    res = runner.invoke(app, ["run", str(f)])
    assert "Traceback" not in res.output
    if res.exit_code != 0:
        assert res.exit_code == 2, res.output
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    else:
        assert "omnifault run:" in res.output
