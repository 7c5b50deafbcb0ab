"""The four-wheel benchmark (``benchmarks/four_wheels.py``) on a few of its quick runs, the
four-wheel built-in scenarios and the ``four-wheels`` campaign: what they compute, not how
fast."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from omnifault.campaign import load_campaign
from omnifault.cli import BENCHMARKS
from omnifault.config import load_scenario, scenario_from_dict
from omnifault.sim import Simulator

FOUR_WHEEL_SCENARIOS = {
    "omni4x-fault": ("omni4-x", [(2, "locked")]),
    "mecanum-fault": ("mecanum4", [(1, "locked")]),
    "mecanum-double-free": ("mecanum4", [(1, "free"), (4, "free")]),
    "omni4x-double-locked": ("omni4-x", [(1, "locked"), (2, "locked")]),
}


def test_quick_runs_add_up(benchmark_module, tmp_path: Path,
                           capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    fw = benchmark_module("four_wheels")
    out = tmp_path / "fw.json"
    rep = fw.main(["--quick", "--workers", "1", "--limit", "8", "--out", str(out)])
    text = capsys.readouterr().out
    assert "NMPC solve median" in text and "load average" in text
    saved = json.loads(out.read_text())
    rows = saved["runs_detail"]
    assert saved["runs"] == rep["runs"] == len(rows) == 8
    assert saved["quick"] is True and saved["seed"] == 0 and len(saved["load_average_end"]) == 3
    # the first runs of the round robin: every case, a healthy run and its omni3 twin
    cases = {(r["preset"], r["case"]) for r in rows}
    assert {("omni4-x", c) for c in fw.CASES} <= cases and ("omni3", "none") in cases
    s = saved["summary"]
    for preset in fw.PRESETS:
        n_cases = sum(s["cases"][f"{preset}/{c}"]["runs"] for c in fw.CASES)
        assert n_cases + s["healthy"][preset]["runs"] == sum(r["preset"] == preset for r in rows)
        for c in fw.CASES:
            cell = s["cases"][f"{preset}/{c}"]
            assert sum(cell["statuses"].values()) == cell["runs"] >= cell["completed"]
            assert cell["detected"] <= cell["runs"]
    assert s["solve"]["omni3"]["runs"] == sum(r["preset"] == "omni3" for r in rows)
    h = s["healthy"]["omni4-x"]
    healthy = [r for r in rows if r["preset"] == "omni4-x" and r["kind"] == "healthy"]
    assert h["simulated_h"] == pytest.approx(sum(r["simulated_s"] for r in healthy) / 3600)
    assert h["simulated_h"] == pytest.approx(len(healthy) * 60.0 / 3600)  # 60 s each, quick
    # the omni3 twin drove the same draws as its four-wheel run
    twin = next(r for r in rows if r["preset"] == "omni3")
    four = next(r for r in healthy if r["match"] == twin["match"]
                and r["mission"] == twin["mission"])  # fmt: skip
    assert (twin["seed"], twin["start"], twin["noise_seed"]) == (
        four["seed"], four["start"], four["noise_seed"])
    for r in rows:
        # each run is rebuilt from its record: same draws from its seed, a valid scenario
        cell = {k: r[k] for k in ("preset", "mission", "kind", "wheels", "kinds", "seed")}
        d = fw.draw(cell)
        if r["kind"] == "fault":
            assert d["faults"] == r["faults"]
            assert sorted(f["wheel"] for f in r["faults"]) == sorted(r["wheels"])
            assert len(r["faults"]) == 1 or r["faults"][1]["time"] - r["faults"][0]["time"] >= 3.0
        assert (d["start"], d["noise_seed"]) == (r["start"], r["noise_seed"])
        scenario_from_dict(fw.scenario_of(r))
        # a stop time exactly when the robot was stopped as uncontrollable (today at once)
        stopped = r["status"] == "uncontrollable"
        assert (r["stop_after_decision_s"] is not None) == stopped or r["stop_from_package"]


def test_cases_come_from_the_lie_analysis(benchmark_module) -> None:
    fw = benchmark_module("four_wheels")
    locked, free = {"kind": "locked"}, {"kind": "free"}
    for preset in fw.PRESETS:
        assert fw.fault_case(preset, []) == "none"
        assert fw.fault_case(preset, [{"wheel": 2, "kind": "stuck"}]) == "single"
        assert fw.fault_case(preset, [locked | {"wheel": 1}, locked | {"wheel": 3}]) == (
            "double-uncontrollable")
        assert fw.fault_case(preset, [locked | {"wheel": 1}, free | {"wheel": 2}]) == (
            "double-controllable")
        assert fw.fault_case(preset, [free | {"wheel": 3}, free | {"wheel": 4}]) == (
            "double-controllable")


def _trace(speeds: list[float], k_decision: int, dt: float = 0.1) -> SimpleNamespace:
    """A result whose robot moves at ``speeds[k]`` [m/s] along x over period ``k``."""
    x = np.concatenate([[0.0], np.cumsum(np.asarray(speeds) * dt)])
    q = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    mode = np.where(np.arange(len(speeds)) >= k_decision, -1, 1)
    return SimpleNamespace(t=np.arange(len(speeds)) * dt, q_true=q[:-1], q_end=q[-1],
                           decided_mode=mode, mission=SimpleNamespace(dt=dt))  # fmt: skip


def test_stop_time_from_the_trace(benchmark_module) -> None:
    fw = benchmark_module("four_wheels")
    # decided at t = 0.5 s, slowing down over three periods, at rest from t = 0.8 s
    assert fw.stop_after_decision(_trace([0.3] * 5 + [0.2, 0.1, 0.05] + [0.0] * 4, 5)) == (
        pytest.approx(0.3))
    assert fw.stop_after_decision(_trace([0.3] * 5 + [0.005] * 4, 5)) == 0.0  # below 0.01 m/s
    assert fw.stop_after_decision(_trace([0.3] * 9, 5)) is None  # still moving at the end
    assert fw.stop_after_decision(_trace([0.3] * 9, 99)) is None  # never decided
    # stopped at the decision, the run ending there (today's loop)
    assert fw.stop_after_decision(_trace([0.3] * 5 + [0.0], 5)) == 0.0


def test_held_kind_is_the_first_wheel_s(benchmark_module) -> None:
    fw = benchmark_module("four_wheels")
    ds = [{"wheel": 2, "kind": "locked", "event": "decided"},
          {"wheel": 2, "kind": "stuck", "event": "kind"},
          {"wheel": 1, "kind": "partial", "event": "second fault"}]  # fmt: skip
    assert fw.held_kind(ds, 2) == "stuck" and fw.held_kind([], None) is None


def test_registered_with_the_bench_launcher() -> None:
    assert BENCHMARKS["four-wheels"][0] == "four_wheels.py"


@pytest.mark.parametrize("name", sorted(FOUR_WHEEL_SCENARIOS))
def test_four_wheel_scenarios_load(name: str) -> None:
    preset, faults = FOUR_WHEEL_SCENARIOS[name]
    sc = load_scenario(name)
    assert sc.name == name and sc.description
    assert sc.robot.preset == preset and sc.robot.n_wheels == 4
    assert [(f.wheel, f.kind.value) for f in sc.faults] == faults
    assert all(a.time < b.time for a, b in zip(sc.faults, sc.faults[1:], strict=False))


def test_four_wheels_campaign_validates_and_samples() -> None:
    c = load_campaign("four-wheels")
    assert c.spec.runs >= 200 and c.spec.controllers == ["fault-aware"]
    seen = set()
    for run in range(40):
        s = c.sample(run)
        assert s.error is None, s.error
        sc = scenario_from_dict(s.scenario)
        wheels = [f.wheel for f in sc.faults]
        assert len(set(wheels)) == len(wheels) and 5.0 <= sc.faults[0].time < 20.0
        assert sc.start != [0.0, 0.0, 0.0]
        seen.add((sc.robot.preset, len(sc.faults)))
    assert seen == {(p, n) for p in ("omni4-x", "mecanum4") for n in (1, 2)}



#: The mission probe the recorded runs were recorded with (the wheel-alone wave within 5 deg):
#: a recorded run replays its input, and the probe is part of it.
RECORDED_PROBE = {"direction": "wheel", "max_heading_deg": 5.0, "half_period_steps": 2}


def _recorded_run(benchmark_module, row: dict[str, Any]) -> Any:
    fw = benchmark_module("four_wheels")
    row = {"kind": "fault", "pose_std": [0.01, 0.01, 0.01]} | row
    d = fw.scenario_of(row)
    d.setdefault("navigator", {})["mission_probe"] = RECORDED_PROBE
    return Simulator().run(scenario_from_dict(d), controller="fault-aware")


def test_two_locked_wheels_are_not_taken_for_a_pair_with_a_free_one(benchmark_module) -> None:
    """A recorded run of the benchmark: wheel 2 of omni4-x locked, wheel 3 locked 6.7 s later.
    Pushing against two locked wheels the robot hardly moves and every model with wheel 3
    failed fits it; a pair filter with the first wheel free-spinning had gained a little
    evidence when the second fault was confirmed, was taken, and the robot drove on (timeout).
    A pair now needs the decision's log-odds: the robot stops."""
    res = _recorded_run(benchmark_module, {
        "run": 44, "preset": "omni4-x", "mission": "paper",
        "faults": [{"wheel": 2, "time": 13.55, "kind": "locked"},
                   {"wheel": 3, "time": 20.21, "kind": "locked"}],
        "start": [0.1856, -0.0397, -0.1576], "noise_seed": 2105376311})  # fmt: skip
    m = res.metrics
    assert m.status == "uncontrollable" and m.fault_case == "double-uncontrollable"
    assert m.collisions == 0 and m.stop_after_decision_s is not None
    second = [e for e in m.detection.decisions if e["event"] == "second fault"]
    assert second and second[0]["wheel"] == 3 and second[0]["kind"] != "free"


def test_two_free_wheels_are_not_stopped_as_two_held_ones(benchmark_module) -> None:
    """A recorded run: wheel 4 of mecanum4 free-spinning (invisible), wheel 2 free-spinning
    6.9 s later, decided first (as stuck). Both wheels held fitted as well as the pair at the
    second decision and the robot was stopped as uncontrollable. The pair filters now start
    from the second-fault filter's pose, and the stop waits up to 1 s for the pair: two free
    wheels, the mission completed. (Without probing, or with the default corner wave, whose
    spell at 16.2-17.0 s changes what follows, this run is stopped as two stuck wheels: the
    free-first double faults the four-wheel benchmark counts among its misses.)"""
    res = _recorded_run(benchmark_module, {
        "run": 241, "preset": "mecanum4", "mission": "paper",
        "faults": [{"wheel": 4, "time": 9.09, "kind": "free"},
                   {"wheel": 2, "time": 15.96, "kind": "free"}],
        "start": [-0.0083, -0.1109, 0.171], "pose_std": [0.03, 0.03, 0.02],
        "noise_seed": 1314930991})  # fmt: skip
    m = res.metrics
    assert m.status == "completed" and m.fault_case == "double-controllable"
    events = {(e["wheel"], e["kind"], e["event"]) for e in m.detection.decisions}
    assert {(2, "free", "kind"), (4, "free", "second fault")} <= events
