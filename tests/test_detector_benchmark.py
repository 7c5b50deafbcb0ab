"""The FDI benchmark (``benchmarks/fdi.py``): its scripted controller in the simulator's loop,
its runs and its report (the figures themselves are measured, not tested)."""

from __future__ import annotations

import json
from types import ModuleType

import numpy as np
import pytest

from omnifault.config import scenario_from_dict
from omnifault.estimation import DetectorSettings
from omnifault.model import Fault, RobotParams, step_exact
from omnifault.sim import Simulator

P3 = RobotParams()


@pytest.fixture(scope="module")
def fdi(benchmark_module) -> ModuleType:
    return benchmark_module("fdi")


@pytest.fixture(scope="module")
def scripted(benchmark_module) -> ModuleType:
    return benchmark_module("scripted")


@pytest.mark.parametrize(
    "fault",
    [None, Fault(wheel=2, time=1.03), Fault(wheel=3, time=1.0, kind="stuck", value=-2.5),
     Fault(wheel=1, time=0.47, kind="partial", gamma=0.4)],
)
def test_scripted_commands_drive_the_plant_period_by_period(scripted, fault):
    """Command k is held over [k dt, (k+1) dt), the fault acts from its onset: without noise the
    simulator's poses are the exact steps of the script."""
    K, dt = 30, 0.1
    table = np.random.default_rng(0).uniform(-6, 6, (K, 3))
    ctrl = scripted.ScriptedController(lambda t: table[: t.size])
    faults = [] if fault is None else [{"wheel": fault.wheel, "time": fault.time,
                                        "kind": fault.kind.value, "value": fault.value,
                                        "gamma": fault.gamma}]
    sc = scenario_from_dict({
        "name": "scripted", "duration": K * dt, "start": [0.5, -1.0, 3.0],
        "waypoints": [[0.0, 0.0]], "faults": faults,
        "noise": {"pose_std": [0.0, 0.0, 0.0], "wheel_std": 0.0},
    })
    res = Simulator().run(sc, controller=ctrl, stop_at_goal=False)
    np.testing.assert_array_equal(res.omega_cmd, table)
    x = np.array([0.5, -1.0, 3.0])
    q = [x]
    for k in range(K):
        t0, t1 = k * dt, (k + 1) * dt
        g, o = np.ones(3), np.zeros(3)
        if fault is not None:
            g[fault.index], o[fault.index] = fault.effectiveness, fault.offset
        if fault is not None and t0 < fault.time < t1 - 1e-12:
            x = np.asarray(step_exact(P3, x, table[k], fault.time - t0))
            x = np.asarray(step_exact(P3, x, table[k], t1 - fault.time, g, o))
        elif fault is not None and t0 >= fault.time - 1e-12:
            x = np.asarray(step_exact(P3, x, table[k], dt, g, o))
        else:
            x = np.asarray(step_exact(P3, x, table[k], dt))
        q.append(x)
    np.testing.assert_allclose(np.vstack([res.q_true, res.q_end]), np.array(q), atol=1e-12)
    # the detector saw every period: K updates, each after its period's command
    assert len(ctrl.step_s) == K
    assert res.metrics.solver.steps == 0  # scripted steps are not solves


def test_rest_is_counted_and_never_alarms(fdi, scripted):
    still = next(t for t in scripted.default_trajectories() if t.name == "standing still")
    r = fdi.run_once("omni3", still, 60.0, None, 4, DetectorSettings())
    assert r.steps == 600 and r.rest_steps == 600 and r.rest_undetermined == 600
    assert r.false_alarms == 0 and r.decisions == []
    assert r.step_us > 0


def test_runs_are_scored_and_reported(fdi, scripted):
    trajs = {t.name: t for t in scripted.default_trajectories()}
    s = DetectorSettings()
    line = trajs["line 45 deg 0.5 m/s"]
    locked = [fdi.run_once("omni3", line, 14.0, Fault(wheel=w, time=4.0 + 0.03 * w), 10 + w, s)
              for w in (1, 2, 3)]
    for r, w in zip(locked, (1, 2, 3), strict=True):
        assert r.wheel == w and r.false_alarms == 0
        assert 0 < r.delay_s < 1.0 and r.bound_s is not None and r.bound_s > 0
        assert r.decisions[0]["time_s"] == pytest.approx(4.0 + 0.03 * w + r.delay_s)
        assert r.onset_wheel_speed == pytest.approx(abs(line.commands(P3, np.zeros(1))[0, w - 1]))
    stuck = [fdi.run_once("omni3", trajs["figure-eight"], 20.0,
                          Fault(wheel=2, time=5.0, kind="stuck", value=3.0), 3, s, bound=False)]
    assert stuck[0].wheel == 2 and stuck[0].bound_s is None
    assert stuck[0].offset_hat == pytest.approx(3.0, abs=0.2)
    free = [fdi.run_once("omni3", trajs["standing still"], 60.0, None, 4, s)]
    cost = {"hypotheses": 4, "steps": 10, "step_median_us": 50.0, "step_p95_us": 80.0}
    rep = fdi.summarise(locked, stuck, [(locked[0], locked[1])], [], free, cost, 0.1)
    assert rep["locked"]["confusion_true_x_decided"] == [[0, 1, 0, 0], [0, 0, 1, 0],
                                                         [0, 0, 0, 1]]
    assert rep["locked"]["isolation_rate"] == 1.0
    assert rep["fault_free"]["hours"] == pytest.approx(60.0 / 3600)
    # ten fault-free hours are required for that target: a minute is not enough
    assert rep["targets"]["zero_false_alarms_fault_free"] is False
    assert rep["targets"]["bank_update_le_0.2ms"] is True
    assert rep["stuck"]["isolated_correctly"] == 1
    rep["wall_time_s"] = 1.0
    text = fdi.format_report(rep)
    assert "NOT MET" in text and "delay median" in text


def test_bank_update_is_timed_on_the_public_step(fdi):
    cost = fdi.time_bank_update(DetectorSettings(), 50)
    assert cost["hypotheses"] == 4 and cost["steps"] == 50
    assert 0 < cost["step_median_us"] <= cost["step_p95_us"]


def test_mission_carries_the_preset_robot(fdi):
    sc = fdi.fdi_scenario(10, Fault(wheel=4, time=0.5), 1, DetectorSettings(), preset="mecanum4")
    assert sc.robot_params() == RobotParams.preset("mecanum4")
    assert sc.robot_params().n_wheels == 4 and sc.fault_list()[0].wheel == 4
    # omni3 is the default robot: the three-wheel missions are the ones they always were
    assert fdi.fdi_scenario(10, None, 1, DetectorSettings()).robot_params() == P3
    assert fdi.default_out("omni3") == "benchmarks/results/fdi.json"
    assert fdi.default_out("mecanum4") == "benchmarks/results/fdi-mecanum4.json"
    with pytest.raises(ValueError, match="preset must be one of"):
        fdi.run_fdi_benchmark(quick=True, preset="omni5")


def test_quick_path_on_mecanum4_covers_its_four_wheels(fdi, scripted, monkeypatch, tmp_path):
    """``--quick --preset mecanum4`` through ``main`` on four trajectories, with the variants and
    the mismatch sweep stubbed out (they only take the preset on) and a short cost timing."""
    keep = ("line 45 deg 0.5 m/s", "rotate -1 rad/s", "figure-eight", "standing still")
    trajs = [t for t in scripted.default_trajectories() if t.name in keep]
    monkeypatch.setattr(fdi, "default_trajectories", lambda: trajs)
    seen: dict[str, str] = {}

    def variants(quick: bool, seed: int, preset: str) -> list:
        seen["variants"] = preset
        return []

    def sweep(settings: DetectorSettings, quick: bool, seed: int, preset: str) -> list:
        seen["mismatch"] = preset
        return []

    monkeypatch.setattr(fdi, "variant_comparison", variants)
    monkeypatch.setattr(fdi, "mismatch_sweep", sweep)
    timer = fdi.time_bank_update
    monkeypatch.setattr(fdi, "time_bank_update", lambda s, steps, preset: timer(s, 50, preset))
    out = tmp_path / "fdi-mecanum4.json"
    assert fdi.main(["--quick", "--preset", "mecanum4", "--out", str(out)]) == 0
    assert seen == {"variants": "mecanum4", "mismatch": "mecanum4"}
    rep = json.loads(out.read_text())
    assert rep["preset"] == "mecanum4" and rep["n_wheels"] == 4 and rep["quick"] is True
    # healthy + one hypothesis per wheel; the bank adds the free-spinning, the latched and two
    # pair filters per other wheel (the first wheel free with that one free or held)
    B = rep["bank_update"]
    assert (B["preset"], B["hypotheses"], B["filters"], B["steps"]) == ("mecanum4", 5, 13, 50)
    runs = rep["runs"]
    assert len(runs["locked"]) == 24 and len(runs["stuck_partial"]) == 12
    assert sorted({r["fault"]["wheel"] for r in runs["locked"]}) == [1, 2, 3, 4]
    assert sorted({r["fault"]["wheel"] for r in runs["stuck_partial"]}) == [1, 2, 3, 4]
    # each trajectory with every wheel in turn
    assert [r["fault"]["wheel"] for r in runs["locked"][:8]] == [1, 2, 3, 4, 1, 2, 3, 4]
    assert [r["trajectory"] for r in runs["locked"][:8]] == [trajs[0].name] * 4 + [
        trajs[1].name] * 4
    conf = np.array(rep["locked"]["confusion_true_x_decided"])
    assert conf.shape == (4, 5) and conf.sum(axis=1).tolist() == [6, 6, 6, 6]
    # every decided wheel is one of the robot's
    for r in runs["locked"] + runs["stuck_partial"]:
        assert r["wheel"] is None or 1 <= r["wheel"] <= 4
    assert rep["fault_free"]["hours"] == pytest.approx(len(trajs) * 3.0 / 60.0)
    assert set(rep["targets"]) >= {"delay_median_le_0.3s", "isolation_ge_99pct"}
    text = fdi.format_report(rep)
    assert "robot mecanum4 (4 wheels); bank: 5 hypotheses, 13 filters" in text
    assert "rows true wheel 1-4; cols none, 1, 2, 3, 4" in text
