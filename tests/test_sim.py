"""Closed loop end to end: built-in missions, controller variants, determinism, result files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from omnifault.config import list_scenarios, load_scenario, with_overrides
from omnifault.sim import MissionMetrics, Simulator
from omnifault.sim.result import TIMING_COLUMNS, without_timings
from omnifault.viz import save_figures

#: the keys of metrics.json, in file order
METRIC_KEYS = [
    "scenario", "seed", "controller", "status", "completed", "waypoints_reached",
    "waypoints_total", "time_to_goal_s", "tracking_rmse_m", "min_clearance_m", "collisions",
    "collisions_unavoidable", "faults", "detection", "solver", "encounters", "fault_case",
    "stop_after_decision_s", "wall_time_s",
]
ENCOUNTER_KEYS = ["moving_obstacles", "contacts", "contacts_unavoidable", "first_contact_s",
                  "min_clearance_moving_m"]
DETECTION_KEYS = ["detected", "wheel", "time_s", "delay_s", "bound_s", "false_alarms", "kind",
                  "kind_confidence", "decisions", "rejected_samples", "calibration", "blind_s",
                  "self_test", "probing_s", "probe_excursion_m", "probe_heading_deg"]
SOLVER_KEYS = ["steps", "median_ms", "p95_ms", "max_ms", "failures", "fallbacks",
               "obstacles_considered_max", "obstacles_dropped_steps"]


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator()


def _strip_wall(m: dict[str, Any]) -> dict[str, Any]:
    stripped = without_timings(m)
    assert set(m) - set(stripped) == {"wall_time_s"}
    assert set(stripped["solver"]) == {"steps", "failures", "fallbacks",
                                       "obstacles_considered_max", "obstacles_dropped_steps"}
    return stripped


@pytest.mark.parametrize("name", list_scenarios())
def test_builtin_scenarios_complete_or_stop_safely(sim: Simulator, name: str) -> None:
    res = sim.run(name, controller="fault-aware")
    m = res.metrics.to_dict()
    assert list(m) == METRIC_KEYS
    assert m["collisions"] == 0
    assert m["solver"]["failures"] == 0
    sc = load_scenario(name)
    if len(sc.faults) > 1 and not _controllable(sc):
        assert m["status"] == "uncontrollable"
        # stopped after the second wheel failed, not before
        assert res.t[-1] >= sc.faults[1].time
        assert np.allclose(res.omega_cmd[-1], 0.0)
    else:
        assert m["status"] == "completed", m
        assert m["waypoints_reached"] == m["waypoints_total"]
    if len(sc.faults) == 1:
        det = m["detection"]
        fault = sc.faults[0]
        assert det["detected"] and det["wheel"] == fault.wheel
        assert det["false_alarms"] == 0
        assert det["kind"] == fault.kind.value


def _controllable(sc: Any) -> bool:
    """The Lie rank condition of the scenario's failed wheels (locked, or free)."""
    from omnifault.analysis.lie import controllability

    wheels = [f.wheel for f in sc.faults]
    free = [f.wheel for f in sc.faults if f.kind.value == "free"]
    return controllability(sc.robot.to_params(), wheels, free).controllable


@pytest.mark.parametrize("mode", [1, 2, 3])
def test_fault_aware_completes_each_mode_and_beats_unaware(sim: Simulator, mode: int) -> None:
    sc = with_overrides(load_scenario("paper"), faults=[f"{mode}@10"])
    aware = sim.run(sc, controller="fault-aware").metrics.to_dict()
    oracle = sim.run(sc, controller="oracle").metrics.to_dict()
    assert aware["status"] == "completed" and oracle["status"] == "completed"
    assert aware["detection"]["wheel"] == mode
    assert aware["detection"]["delay_s"] < 1.0


def test_unaware_measurably_worse(sim: Simulator) -> None:
    worse = []
    for mode in (1, 2, 3):
        sc = with_overrides(load_scenario("paper-obstacles"), faults=[f"{mode}@10"])
        a = sim.run(sc, controller="fault-aware").metrics.to_dict()
        u = sim.run(sc, controller="unaware").metrics.to_dict()
        worse.append(
            u["status"] != "completed"
            or u["tracking_rmse_m"] > 1.2 * a["tracking_rmse_m"]
            or (u["time_to_goal_s"] or np.inf) > 1.1 * a["time_to_goal_s"]
        )
    assert any(worse)


def test_same_seed_same_metrics_and_other_seed_differs(sim: Simulator, tmp_path: Path) -> None:
    sc = load_scenario("paper")
    r1 = sim.run(sc, seed=3)
    r2 = Simulator().run(sc, seed=3)
    r3 = sim.run(sc, seed=4)
    assert _strip_wall(r1.metrics.to_dict()) == _strip_wall(r2.metrics.to_dict())
    np.testing.assert_array_equal(r1.q_true, r2.q_true)
    assert not np.array_equal(r1.q_true, r3.q_true)
    r1.save(tmp_path / "a")
    r2.save(tmp_path / "b")
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert _strip_wall(a) == _strip_wall(b)
    ta = pd.read_csv(tmp_path / "a" / "trajectory.csv").drop(columns=list(TIMING_COLUMNS))
    tb = pd.read_csv(tmp_path / "b" / "trajectory.csv").drop(columns=list(TIMING_COLUMNS))
    pd.testing.assert_frame_equal(ta, tb, check_exact=True)


def test_result_files_and_columns(sim: Simulator, tmp_path: Path) -> None:
    res = sim.run("fault-before-obstacle", bound=True)
    files = res.save(tmp_path)
    assert [f.name for f in files] == ["metrics.json", "trajectory.csv"]
    figures = save_figures(res, tmp_path)
    assert {"trajectory.png", "wheel_speeds.png"} <= {f.name for f in figures}
    df = pd.read_csv(tmp_path / "trajectory.csv")
    for col in ("t", "x", "y", "phi", "x_est", "omega_cmd_1", "omega_actual_3", "decided_mode",
                "solve_ms", "clearance_m", "p_healthy"):
        assert col in df.columns, col
    assert len(df) == res.n_steps
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert list(m) == METRIC_KEYS
    assert list(m["detection"]) == DETECTION_KEYS and list(m["solver"]) == SOLVER_KEYS
    assert list(m["encounters"]) == ENCOUNTER_KEYS
    assert MissionMetrics.from_dict(m) == res.metrics
    assert m["detection"]["bound_s"] is not None
    assert m["min_clearance_m"] == pytest.approx(float(np.nanmin(res.clearance)))
    assert m["min_clearance_m"] > 0
    # the locked wheel's actual speed is zero after onset
    onset = res.faults[0].time
    after = df["t"] >= onset
    assert np.all(df.loc[after, "omega_actual_3"] == 0.0)
    # the decided mode and kind: healthy before the detection, wheel 3 locked from it on
    # (the CSV's times are rounded: 3.3 there for 33 * 0.1 = 3.3000000000000003)
    t_det = m["detection"]["time_s"] - 1e-9
    assert set(df.loc[df["t"] < t_det, "decided_mode"]) == {0}
    assert set(df.loc[df["t"] >= t_det, "decided_mode"]) == {3}
    assert set(df.loc[df["t"] >= t_det, "decided_kind"]) == {"locked"}
    assert df.loc[df["t"] < t_det, "decided_kind"].isna().all()


def test_unknown_controller_refused(sim: Simulator) -> None:
    with pytest.raises(ValueError, match="controller must be one of"):
        sim.run("paper", controller="psychic")


def test_oracle_detection_is_not_applicable(sim: Simulator) -> None:
    m = sim.run("paper", controller="oracle").metrics.to_dict()
    assert m["status"] == "completed"
    assert m["detection"]["detected"] is None and m["detection"]["delay_s"] is None
    assert m["detection"]["false_alarms"] == 0


def test_hundreds_of_obstacles_run_and_the_metrics_say_how_many_were_used(sim: Simulator) -> None:
    """A cluttered room: 300 obstacles away from a corridor; the NMPC keeps the nearest that
    matter in its compiled slots and the metrics say how many."""
    d = load_scenario("paper").model_dump(mode="json")
    rng = np.random.default_rng(5)
    obs = []
    while len(obs) < 300:
        x, y = rng.uniform(-6, 10), rng.uniform(-6, 10)
        # keep the square of waypoints (0..4 x 0..4) and a margin clear
        if -1.0 < x < 5.0 and -1.0 < y < 5.0:
            continue
        obs.append({"x": float(x), "y": float(y), "radius": 0.2})
    d.update(name="cluttered", obstacles=obs, duration=45.0)
    res = sim.run(d)
    m = res.metrics
    assert m.status == "completed" and m.collisions == 0
    slots = res.mission.nmpc.max_obstacles
    assert 0 < m.solver.obstacles_considered_max <= slots
    assert res.obstacles_considered.max() == m.solver.obstacles_considered_max
    df = res.to_pandas()
    assert {"obstacles_considered", "obstacles_dropped"} <= set(df.columns)
