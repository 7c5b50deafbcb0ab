"""Self-test in place: the designed manoeuvre, the verdicts on the kinematic plant, the
navigator's and the simulator's entry points and the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pydantic import ValidationError
from typer.testing import CliRunner

from omnifault.cli import app
from omnifault.config import ProbeSettings, ScenarioError, load_scenario, scenario_from_dict
from omnifault.estimation import DetectorSettings, FaultDetector
from omnifault.estimation.blindness import fault_alternatives, forecast_divergence, rollout
from omnifault.model import FaultSchedule, RobotParams, inverse_kinematics
from omnifault.runtime import Navigator, design_probe, detector_probe
from omnifault.sim import KinematicPlant, PoseSensor, Simulator, self_test

P3 = RobotParams()
DT = 0.1
runner = CliRunner()


def _scenario(faults: list[dict[str, object]], **changes: object) -> object:
    d = load_scenario("healthy").model_dump(mode="json")
    d["faults"] = faults
    for k, v in changes.items():
        d[k] = v
    return scenario_from_dict(d)


def test_design_stays_in_its_bounds_and_comes_back() -> None:
    s = ProbeSettings()
    det = FaultDetector(P3, DT)
    d = detector_probe(det, s)
    assert d.commands.shape == (round(s.duration_s / DT), 3)
    assert d.max_displacement_m <= s.margin * s.max_displacement_m + 1e-4
    assert d.max_heading_deg <= s.margin * s.max_heading_deg + 1e-6
    assert np.hypot(*d.poses[-1, :2]) < 1e-3 and abs(d.poses[-1, 2]) < 1e-9
    # every locked wheel shows as clearly as a decision needs, with the bank's own noise
    n = det.n
    assert d.divergence[-1, :n].min() >= d.needed
    assert all(d.reach_s()[f"wheel {j}"] is not None for j in (1, 2, 3))


def test_design_beats_a_pure_rotation() -> None:
    """With the wheel noise alone (no lag allowance) the 1-s, one-period-per-leg design shows
    every locked wheel within 0.5 s and gives more than twice the evidence of the best pure
    rotation back and forth within the same heading bound (the module notes)."""
    s = ProbeSettings(duration_s=1.0, hold_steps=1)
    d = design_probe(P3, DT, [0.01] * 3, 18.41, s, detector=DetectorSettings(
        command_change_noise=0.0, speed_error_rel=0.0, calibrate=False))  # fmt: skip
    assert d.divergence[-1, :3].min() >= 3 * d.needed
    assert max(v for k, v in d.reach_s().items() if "partial" not in k) <= 0.5  # type: ignore[type-var]
    a = s.margin * math.radians(s.max_heading_deg)
    phi = a * np.array([0, 1, -1, 1, -1, 1, -1, 1, -1, 0, 0], dtype=float)
    W = np.array([inverse_kinematics(P3, 0.0, [0.0, 0.0, (phi[k + 1] - phi[k]) / DT])
                  for k in range(10)])  # fmt: skip
    G, O, _ = fault_alternatives(3)
    R = np.diag([1e-4] * 3)
    rot = forecast_divergence(P3, DT, R, R, W, rollout(P3, np.zeros(3), W, DT), G, O)
    assert d.divergence[-1, :3].min() > 2 * rot[-1].min()


@pytest.mark.parametrize(
    ("faults", "verdict", "wheel", "kind"),
    [
        ([], "healthy", None, None),
        ([{"wheel": 2, "time": 0.0, "kind": "locked"}], "fault", 2, "locked"),
        ([{"wheel": 1, "time": 0.0, "kind": "stuck", "value": 1.0}], "fault", 1, "stuck"),
    ],
)
def test_self_test_verdicts(faults: list[dict[str, object]], verdict: str, wheel: int | None,
                            kind: str | None) -> None:  # fmt: skip
    r = self_test(_scenario(faults), seed=0)
    assert (r.verdict, r.wheel, r.kind) == (verdict, wheel, kind)
    assert r.decided_s is not None and r.decided_s <= ProbeSettings().duration_s
    if verdict == "healthy":
        assert r.true_max_displacement_m is not None and r.true_max_displacement_m <= 0.03
        assert r.true_max_heading_deg is not None and r.true_max_heading_deg <= 5.0
        assert min(r.divergence.values()) >= r.needed
        assert r.resolution_gamma is not None and 0.0 < r.resolution_gamma < 0.5


def test_off_model_healthy_robot_is_no_false_alarm() -> None:
    """Radius errors of 5 % and 150 ms of motor lag: still healthy."""
    plant = {"type": "kinematic", "motor_tau": 0.15,
             "mismatch": {"wheel_radius_pct": [5.0, -5.0, 5.0], "body_radius_pct": -5.0}}
    for seed in range(3):
        assert self_test(_scenario([], plant=plant), seed=seed).verdict == "healthy"


def test_navigator_self_test_on_a_fake_robot() -> None:
    sc = load_scenario("healthy")
    nav = Navigator.from_scenario(sc)
    rng = np.random.default_rng(3)
    from omnifault.model import Fault

    plant = KinematicPlant(sc.robot_params(), FaultSchedule([Fault(wheel=3, time=0.0)]), DT, rng)
    sensor = PoseSensor([0.01, 0.01, 0.01], rng)
    plant.reset(sc.start)
    report = nav.self_test(lambda u: sensor.measure(plant.step(u, 0.0)), sensor.measure(sc.start))
    assert (report.verdict, report.wheel, report.kind) == ("fault", 3, "locked")
    # reset for the mission: no decision carried over, the detector watches again
    assert nav.detector is not None and nav.detector.decisions == []
    nav_plain = Navigator.from_scenario(sc, use_estimator=False, fault_model="true")
    with pytest.raises(ValueError, match="needs the estimator"):
        nav_plain.self_test(lambda u: None, sc.start)


def test_scenario_self_test_leaves_the_mission_as_it_was() -> None:
    d = load_scenario("partial-fault").model_dump(mode="json")
    d["duration"] = 12.0
    sim = Simulator()
    plain = sim.run(scenario_from_dict(d), seed=1).metrics.to_dict()
    d["navigator"]["self_test"] = True
    tested = sim.run(scenario_from_dict(d), seed=1).metrics.to_dict()
    st = tested["detection"].pop("self_test")
    assert plain["detection"].pop("self_test") is None
    for m in (plain, tested):
        m.pop("wall_time_s")
        for k in ("median_ms", "p95_ms", "max_ms"):
            m["solver"].pop(k)
    assert tested == plain
    # the scenario's fault comes later than t = 0: the robot is healthy before departure
    assert st["verdict"] == "healthy" and st["duration_s"] > 0


def test_cli_selftest() -> None:
    res = runner.invoke(app, ["selftest", "paper", "--fault", "2:locked", "--json"])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    assert (rep["verdict"], rep["wheel"], rep["kind"]) == ("fault", 2, "locked")
    res = runner.invoke(app, ["selftest", "paper", "--no-fault"])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    assert len(lines) <= 12 and lines[1].split() == ["verdict", "healthy"]


@pytest.mark.parametrize(
    "args",
    [["selftest", "paper", "--fault", "9:locked"], ["selftest", "paper", "--fault", "x"],
     ["selftest", "no-such-scenario"], ["selftest", "paper", "--fault", "1:bogus"]],
)
def test_cli_selftest_bad_input(args: list[str]) -> None:
    res = runner.invoke(app, args)
    assert res.exit_code == 2
    assert len(res.output.strip().splitlines()) == 1 and "error:" in res.output


def test_probe_settings_are_validated() -> None:
    with pytest.raises(ValidationError, match="hold_steps"):
        ProbeSettings(hold_steps=0)
    d = load_scenario("healthy").model_dump(mode="json")
    d["navigator"]["probe"] = {"bogus": 1}
    with pytest.raises(ScenarioError, match="navigator.probe.bogus"):
        scenario_from_dict(d)
