"""The moving-obstacle benchmark (``benchmarks/moving_obstacles.py``), its campaign, the figures
and the MuJoCo plant's samples within a period. Timings are printed, never asserted."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from matplotlib.patches import Circle

from omnifault.campaign import load_campaign
from omnifault.config import scenario_from_dict
from omnifault.model import FaultSchedule, RobotParams
from omnifault.sim import SimResult, Simulator
from omnifault.viz import FrameRenderer, plot_trajectory


@pytest.fixture(scope="module")
def bench(benchmark_module) -> ModuleType:
    return benchmark_module("moving_obstacles")


@pytest.fixture(scope="module")
def crossing() -> SimResult:
    return Simulator().run("crossing-fault", controller="fault-aware")


def test_builtin_campaign_draws_movers_up_to_0_6_m_s() -> None:
    """300 runs; every draw's mover at most 0.6 m/s, headings all round, faults at 6-14 s
    (some within 2 s before the mover passes)."""
    c = load_campaign("moving-obstacles")
    assert c.spec.runs >= 300 and c.spec.controllers == ["fault-aware"]
    draws = [c.sample(i) for i in range(60)]
    v = np.array([[d.params["obstacles[0].vx"], d.params["obstacles[0].vy"]] for d in draws])
    speed = np.hypot(v[:, 0], v[:, 1])
    assert speed.max() <= 0.6 and speed.max() > 0.45 and speed.min() < 0.15
    heading = np.arctan2(v[:, 1], v[:, 0])
    assert np.histogram(heading, bins=4, range=(-np.pi, np.pi))[0].min() > 0
    onset = np.array([d.params["faults[0].time"] - d.params["obstacles[0].at_time"]
                      for d in draws])  # fmt: skip
    assert ((onset > -2.0) & (onset < 0.0)).sum() >= 5
    for d in draws[:5]:
        assert scenario_from_dict(d.scenario).obstacle_list()[0].moving


def test_campaign_part_runs_both_predictions_on_the_same_draws(bench, tmp_path: Path) -> None:
    lines: list[str] = []
    r = bench.run_campaigns(3, 0, tmp_path, log=lines.append)
    assert r["paired"]["same_draws"] and r["paired"]["runs"] == 3
    for p in bench.PREDICTIONS:
        s = r[p]
        assert s["runs"] == 3 and s["errors"] == 0
        assert s["collision_runs"] == s["collision_runs_avoidable"] + s[
            "collision_runs_unavoidable"]
        assert sum(b["runs"] for b in s["by_mover_speed"].values()) == 3
    assert r["constant-velocity"]["collision_runs"] == 0
    text = "\n".join(lines)
    assert "targets (prediction)" in text and "MISSED" in text  # 3 runs are not 300


def test_solve_time_scenarios_and_report(bench) -> None:
    moving = bench.solve_time_scenario(1, "moving")
    obs = moving.obstacle_list()
    assert len(obs) == 8 and all(o.moving for o in obs) and moving.faults[0].wheel == 1
    frozen = bench.solve_time_scenario(0, "frozen").obstacle_list()
    np.testing.assert_allclose([[o.x, o.y] for o in frozen],
                               [o.position(0.0) for o in obs])  # fmt: skip
    with pytest.raises(ValueError, match="kind"):
        bench.solve_time_scenario(0, "dancing")
    row = {"median_ms": 0.5, "p95_ms": 1.0, "p99_ms": 2.0, "max_ms": 3.0, "iterations_mean": 3.0,
           "failed_steps": 0, "collisions": 0, "min_clearance_m": 0.1}
    text = bench.format_solve_time({"repeats": 1, "movers": 8, "static": row, "moving": row,
                                    "frozen": row, "ratio_moving_static": 1.0,
                                    "ratio_moving_frozen": 1.0, "tracker_us_per_step": 90.0})
    assert "targets: met" in text
    assert bench.tracker_cost_us(count=2, steps=20) > 0


def test_unavoidable_part_classifies_the_designed_encounters(bench) -> None:
    lines: list[str] = []
    r = bench.run_unavoidable(log=lines.append)
    for name in ("cornered", "outrun"):
        row = r[f"{name}/constant-velocity"]
        assert row["collisions"] > 0 and row["collisions"] == row["collisions_unavoidable"]
        assert all(c["unavoidable"] for c in row["contacts"])
    chased = r["chased/constant-velocity"]
    assert chased["status"] == "completed" and chased["collisions"] == 0
    reactive = r["chased/none"]
    assert reactive["collisions"] > 0 and reactive["collisions_unavoidable"] == 0


def test_cbf_nlp_with_decay_one_is_the_distance_form(bench) -> None:
    """The CBF rows with ``decay = 1`` are the package's obstacle rows (same values)."""
    import casadi as ca

    from omnifault.control.problem import build_nlp, ocp_functions

    fns = ocp_functions(RobotParams(), 2)
    N = 4
    nlp, _, _, _ = build_nlp(fns, N)
    cbf = bench.cbf_nlp(fns, N, 1.0)
    rng = np.random.default_rng(0)
    w = rng.normal(size=nlp["x"].shape[0])
    p = rng.normal(size=nlp["p"].shape[0])
    g0 = ca.Function("g0", [nlp["x"], nlp["p"]], [nlp["g"]])(w, p)
    g1 = ca.Function("g1", [cbf["x"], cbf["p"]], [cbf["g"]])(w, p)
    np.testing.assert_allclose(np.asarray(g1).ravel(), np.asarray(g0).ravel(), atol=1e-12)
    h = bench.cbf_nlp(fns, N, 0.5)
    half = ca.Function("g", [h["x"], h["p"]], [h["g"]])(w, p)
    assert not np.allclose(np.asarray(half), np.asarray(g0))


def test_cli_bench_moving_obstacles_launches_the_script() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "omnifault.cli", "bench", "moving-obstacles", "--help"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "--skip-solve-time" in res.stdout and "--cbf" in res.stdout


# --------------------------------------------------------------------------- figures
def test_map_draws_the_mover_over_time(crossing: SimResult) -> None:
    ax = plot_trajectory(crossing)
    labels = [t.get_text() for t in ax.texts]
    assert any(t.startswith("closest: ") for t in labels)
    assert sum(t.endswith(" s") for t in labels) >= 10  # snapshot times: mover and robot
    person = crossing.moving_obstacles[0]
    centres = {tuple(np.round(p.center, 6)) for p in ax.patches if isinstance(p, Circle)}
    start = tuple(np.round(person.position(0.0), 6))
    assert start in centres  # where it was at the start, not only where it ended
    handles, texts = ax.get_legend_handles_labels()
    assert "moving obstacle: track" in texts


def test_animation_moves_the_mover_and_draws_its_forecast(crossing: SimResult) -> None:
    fr = FrameRenderer(crossing, 320, 352)
    k = 100
    fr.render(k)
    m = fr.movers
    np.testing.assert_allclose(m.discs[0].center, crossing.moving_obstacles[0].position(
        float(crossing.t[k])))  # fmt: skip
    x, y = m.forecasts[0].get_data()
    np.testing.assert_allclose(np.column_stack([x, y]), crossing.obstacle_forecast[k, 0])
    tx, _ = m.trails[0].get_data()
    assert len(tx) == 31  # the last 3 s
    frame = fr.render(k)
    row, col = fr.data_to_pixel(m.discs[0].center)[0]
    assert not np.all(frame[row, col] == 255)  # something is drawn where the mover is


# --------------------------------------------------------------------------- MuJoCo
def test_mujoco_samples_within_a_period_leave_the_physics_alone() -> None:
    pytest.importorskip("mujoco")
    from omnifault.sim.mujoco_plant import MujocoPlant

    P = RobotParams()
    u = np.array([5.0, -3.0, 1.0])
    plants = [MujocoPlant(P, FaultSchedule([], n_wheels=3), 0.1) for _ in range(2)]
    plants[0].path_samples = 8
    for p in plants:
        p.reset(np.zeros(3))
    for k in range(3):
        qa, qb = (p.step(u, 0.1 * k) for p in plants)
        np.testing.assert_array_equal(qa, qb)
        path = plants[0].last_path
        assert path.shape == (8, 4)
        np.testing.assert_allclose(path[-1], [0.1 * (k + 1), *qa], atol=1e-12)
        assert np.all(np.diff(path[:, 0]) > 0)


def test_result_file_columns(crossing: SimResult, tmp_path: Path) -> None:
    crossing.save(tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["encounters"]["moving_obstacles"] == 1 and m["collisions_unavoidable"] == 0
