"""The detector off its model: calibration, outliers, skids, second faults, recovery, fault kind.

Detector-level runs drive the exact kinematics with the plant's errors (per-wheel radius, body
radius) and feed the detector the noisy poses; closed-loop runs use the one Simulator.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError
from test_detector import exciting  # wheel speeds that vary in size and sign on every wheel

from omnifault.config import load_scenario
from omnifault.estimation import DetectorSettings, FaultDetector
from omnifault.estimation.kind import KindTracker, kind_posterior
from omnifault.estimation.recovery import RecoveryWatch
from omnifault.estimation.robust import capped, huber_log_likelihoods
from omnifault.model import RobotParams, calibrated_twist, se2_exp, wrap_angle
from omnifault.sim import Simulator

P3 = RobotParams()
DT = 0.1


def drive(
    duration: float,
    *,
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
    body: float = 1.0,
    locked: dict[int, tuple[float, float]] | None = None,
    glitch_at: tuple[int, ...] = (),
    seed: int = 0,
    settings: DetectorSettings | None = None,
) -> tuple[FaultDetector, list[Any]]:
    """Run the detector on a robot with wheel radii ``scale`` and body radius ``body`` (true
    over nominal); ``locked[wheel] = (from, to)`` locks a wheel (1-based) over ``[from, to)``;
    ``glitch_at`` steps get a 10 cm, 0.1 rad pose glitch."""
    rng = np.random.default_rng(seed)
    det = FaultDetector(P3, DT, settings or DetectorSettings())
    q = np.zeros(3)
    det.reset(q + rng.normal(0, 0.01, 3))
    k_true = np.asarray(scale)
    outs = []
    for k in range(int(round(duration / DT))):
        t = k * DT
        w = exciting(t)
        a = w + rng.normal(0, 0.05, 3)
        for wheel, (t0, t1) in (locked or {}).items():
            if t0 <= t < t1:
                a[wheel - 1] = 0.0
        q = np.asarray(se2_exp(q, calibrated_twist(P3, a, k_true, 1.0 / body), DT))
        z = q + rng.normal(0, 0.01, 3)
        if k in glitch_at:
            ang = rng.uniform(-np.pi, np.pi)
            z = z + np.array([0.1 * math.cos(ang), 0.1 * math.sin(ang), 0.1])
        z[2] = float(wrap_angle(z[2]))
        outs.append(det.step(w, z))
    return det, outs


# ------------------------------------------------------------------------------ calibration
def test_calibration_converges_on_a_miscalibrated_robot_without_an_alarm() -> None:
    scale, body = (1.04, 0.97, 1.02), 1.03
    det, outs = drive(120.0, scale=scale, body=body, seed=1)
    assert det.decisions == []
    last = outs[-1]
    np.testing.assert_allclose(last.calibration_scale, scale, atol=0.01)
    assert last.calibration_body_scale == pytest.approx(body, abs=0.015)
    # the reported uncertainty covers the error
    err = np.abs(last.calibration_scale - scale)
    assert np.all(err <= 3 * last.calibration_std[:3] + 1e-3)


def test_without_calibration_the_same_robot_raises_false_alarms() -> None:
    """The reference the calibration is measured against: the same errors read as faults."""
    off = DetectorSettings(calibrate=False, speed_error_rel=0.02)
    det, _ = drive(120.0, scale=(1.05, 0.95, 1.05), body=1.05, seed=1, settings=off)
    assert det.decisions != []


def test_calibration_stays_within_bounds_and_frozen_for_the_failed_wheel() -> None:
    det, outs = drive(60.0, scale=(1.04, 0.97, 1.02), body=1.03, locked={2: (30.0, 1e9)}, seed=2)
    assert [d.wheel for d in det.decisions] == [2]
    t_dec = det.decisions[0].time_s
    assert 30.0 <= t_dec <= 31.0
    rho = det.settings.calibration_range
    k_at = next(o for o in outs if o.t >= t_dec).calibration_scale
    for o in outs:
        assert np.all(np.abs(o.calibration_scale - 1.0) <= rho + 1e-12)
        assert abs(o.calibration_body_scale - 1.0) <= rho / (1 - rho) + 1e-12
        if o.t >= t_dec:
            # the locked wheel is not "a smaller radius": its scale is frozen at the decision
            assert o.calibration_scale[1] == pytest.approx(k_at[1], abs=1e-12)


def test_no_false_alarm_on_the_issue_robot_over_five_minutes() -> None:
    """Wheel radius 4 % off, body radius 3 % off, 80 ms motor lag, fault-free: the closed
    loop used to stop as uncontrollable after two false alarms."""
    sc = load_scenario("paper").model_dump(mode="json")
    sc.update(
        name="issue-robot", duration=300.0, faults=[],
        waypoints=[[2, 0], [4, 2], [2, 4], [0, 4], [0, 2], [0, 0]] * 8,
        plant={"mismatch": {"wheel_radius_pct": 4.0, "body_radius_pct": 3.0},
               "motor_tau": 0.08},
    )  # fmt: skip
    res = Simulator().run(sc, seed=3)
    m = res.metrics
    assert m.detection.false_alarms == 0 and m.detection.decisions == []
    assert m.status == "timeout" and m.waypoints_reached > 10
    cal = m.detection.calibration
    assert cal is not None
    np.testing.assert_allclose(cal["wheel_scale"], 1.04, atol=0.015)
    # the mission hardly turns the base: the body radius (a yaw-rate scale) is barely observable
    # and stays near its prior, within its reported uncertainty
    assert abs(cal["body_scale"] - 1.03) <= 3 * cal["body_scale_std"]


# --------------------------------------------------------------------------- robust evidence
@pytest.mark.parametrize("step", [20, 57, 123, 181, 240])
def test_a_single_pose_glitch_never_decides_and_is_counted(step: int) -> None:
    det, outs = drive(30.0, glitch_at=(step,), seed=step)
    assert det.decisions == []
    assert det.rejected_samples == 1 and outs[step].rejected
    assert not outs[step - 1].rejected and not outs[step + 1].rejected


def test_a_run_of_rejections_relocalises_at_the_measured_pose() -> None:
    rng = np.random.default_rng(0)
    det = FaultDetector(P3, DT)
    det.reset(np.zeros(3))
    w = np.array([2.0, -1.0, 1.5])
    q = np.zeros(3)
    outs = []
    for k in range(40):
        q = np.asarray(se2_exp(q, calibrated_twist(P3, w, np.ones(3), 1.0), DT))
        if k == 20:
            q = q + np.array([0.15, 0.0, 0.0])  # the robot is kicked 15 cm
        outs.append(det.step(w, q + rng.normal(0, 0.01, 3)))
    n = det.settings.relocalise_after
    assert [o.rejected for o in outs[20:20 + n]] == [True] * n
    assert outs[-1].relocalisations == 1 and det.decisions == []
    assert np.linalg.norm(outs[-1].x_hat[:2] - q[:2]) < 0.03


@pytest.mark.parametrize("wheel", [1, 2, 3])
@pytest.mark.parametrize("t", [12.05, 23.35, 31.75])
def test_a_one_step_skid_never_decides(wheel: int, t: float) -> None:
    """One wheel stops rolling for one period (a skid); the next samples reverse the evidence."""
    det, _ = drive(t + 5.0, locked={wheel: (t, t + 0.1)}, seed=wheel)
    assert det.decisions == []


def test_no_single_sample_decides_even_a_real_lock() -> None:
    det, outs = drive(8.0, locked={1: (5.0, 1e9)}, seed=4)
    k = next(i for i, o in enumerate(outs) if o.new_decision)
    # the sample before the decision already favoured wheel 1, by no more than the cap
    assert outs[k - 1].probabilities[1] < det.settings.threshold
    assert det.decisions[0].time_s - 5.0 >= 2 * DT - 1e-9


def test_cap_keeps_isolation_and_huber_softens_the_tail() -> None:
    # two hypotheses far above the decided one: the best gains `cap`, the other keeps its gap
    out = capped([0.0, 50.0, 40.0, -3.0], 0, 10.0)
    assert out == [0.0, 10.0, 0.0, -3.0]
    assert capped([0.0, 5.0, 1.0], 0, 10.0) == [0.0, 5.0, 1.0]
    ll = [-0.5 * 100.0, -0.5 * 4.0]
    hub = huber_log_likelihoods(ll, [100.0, 4.0], 9.0)
    assert hub[1] == ll[1]
    assert hub[0] == pytest.approx(-(3.0 * 10.0 - 4.5))


# ------------------------------------------------------------------------------ second fault
def test_second_fault_needs_sustained_evidence() -> None:
    """A second wheel blocked for half a second is not a second fault; one blocked for good is,
    after second_fault_confirm_samples."""
    det, outs = drive(20.0, locked={1: (5.0, 1e9), 3: (12.0, 12.5)}, seed=6)
    assert [d.wheel for d in det.decisions] == [1]
    assert outs[-1].status == "fault"
    det, outs = drive(20.0, locked={1: (5.0, 1e9), 3: (12.0, 1e9)}, seed=6)
    assert [d.wheel for d in det.decisions] == [1, 3]
    need = det.settings.second_fault_confirm_samples
    assert det.decisions[1].time_s >= 12.0 + need * DT
    assert [e.event for e in det.events][-1] == "second fault"


# ------------------------------------------------------------------------------ recovery
def test_transient_jam_is_recovered_and_the_history_kept() -> None:
    """Closed loop: wheel 2 blocks for 1 s; the probe shows it turning again; the decision is
    withdrawn within 1 s of the release and the healthy model is back."""
    sc = load_scenario("paper").model_dump(mode="json")
    sc["faults"] = [{"wheel": 2, "time": 12.0, "kind": "locked", "until": 13.0}]
    res = Simulator().run(sc, seed=1)
    ev = res.metrics.detection.decisions
    assert [e["event"] for e in ev][0] == "decided" and ev[-1]["event"] == "recovered"
    assert all(e["wheel"] == 2 for e in ev)
    t_rec = ev[-1]["time_s"]
    assert 13.0 < t_rec <= 14.0
    after = res.t > t_rec + 0.05
    np.testing.assert_array_equal(res.model_gamma[after], 1.0)
    assert res.metrics.status == "completed"
    assert res.metrics.detection.detected  # the decision is still the detection of the jam


def test_permanent_lock_is_not_recovered_despite_the_probe() -> None:
    sc = load_scenario("paper").model_dump(mode="json")
    sc["faults"] = [{"wheel": 2, "time": 12.0, "kind": "locked"}]
    res = Simulator().run(sc, seed=1)
    ev = res.metrics.detection.decisions
    assert [e["event"] for e in ev if e["event"] != "kind"] == ["decided"]
    assert res.metrics.detection.kind == "locked" and res.metrics.status == "completed"
    # the probe ran on the locked wheel after the decision, and moved nothing
    k = np.searchsorted(res.t, ev[0]["time_s"]) + 5
    assert np.max(np.abs(res.omega_cmd[k:k + 20, 1])) > 1.0
    np.testing.assert_array_equal(res.omega_actual[k:k + 20, 1], 0.0)


def test_probe_waveform_and_acceleration_limit() -> None:
    s = DetectorSettings(recovery_probe=4.0, recovery_probe_period_s=4.0)
    watch = RecoveryWatch(s, 3, DT, max_wheel_accel=None)
    watch.start(10.0, 1)
    g0 = np.array([1.0, 0.0, 1.0])
    assert watch.probe(10.0, g0)[1] == 0.0
    assert watch.probe(11.0, g0).tolist() == [0.0, 4.0, 0.0]  # flat top
    assert watch.probe(13.0, g0)[1] == -4.0
    assert watch.probe(11.0, np.ones(3)).tolist() == [0.0, 0.0, 0.0]  # the wheel drives
    assert watch.probe(10.0 + s.recovery_window_s + 0.1, g0)[1] == 0.0
    slow = RecoveryWatch(s, 3, DT, max_wheel_accel=2.0)
    assert slow.amplitude == pytest.approx(2.0 * 4.0 / (4.0 * math.pi))


# ------------------------------------------------------------------------------ fault kind
def test_kind_posterior_prefers_the_simplest_model_until_the_evidence_is_clear() -> None:
    P = np.zeros((5, 5))
    sg2, so2 = 0.25, 4.0
    P[3, 3], P[4, 4] = 0.2**2, 0.5**2
    locked = kind_posterior(np.array([0, 0, 0, 0.05, 0.1]), P, sg2, so2, 2.0)
    assert locked[0] > 0.9
    P[3, 3], P[4, 4] = 0.02**2, 0.05**2
    stuck = kind_posterior(np.array([0, 0, 0, 0.0, 2.0]), P, sg2, so2, 2.0)
    partial = kind_posterior(np.array([0, 0, 0, 0.5, 0.0]), P, sg2, so2, 2.0)
    assert stuck[1] > 0.99 and partial[2] > 0.99
    tr = KindTracker(0.9)
    tr.observe((0.5, 0.3, 0.2))
    assert tr.kind == "locked"
    assert not tr.observe((0.2, 0.7, 0.1)) and tr.kind == "locked"  # below the switch level
    assert tr.observe((0.02, 0.95, 0.03)) and tr.kind == "stuck"
    assert not tr.observe((0.0, 0.0, 1.0), hold=True) and tr.kind == "stuck"
    # steady commands: locked clearly wrong, stuck and partial tied -> the more probable one
    ridge = KindTracker(0.9)
    ridge.observe((0.01, 0.44, 0.55))
    assert ridge.kind == "partial"
    assert ridge.observe((0.01, 0.6, 0.39)) is False and ridge.kind == "partial"


@pytest.mark.parametrize(
    ("kind", "extra"), [("stuck", {"value": 3.0}), ("partial", {"gamma": 0.4})]
)
def test_kind_of_a_stuck_and_a_partial_wheel_with_confidence(kind: str, extra: dict) -> None:
    sc = load_scenario("paper").model_dump(mode="json")
    sc["faults"] = [{"wheel": 1, "time": 12.0, "kind": kind, **extra}]
    res = Simulator().run(sc, seed=2)
    det = res.metrics.detection
    assert det.detected and det.wheel == 1 and det.kind == kind
    assert det.kind_confidence is not None and det.kind_confidence >= 0.9


# ------------------------------------------------------------------------------ settings
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("calibration_range", 0.0), ("calibration_range", 0.5),
        ("calibration_prior_std", 0.0), ("calibration_walk_std", -1e-3),
        ("calibration_quiet_log_odds", 0.0), ("calibration_hold_s", -1.0),
        ("command_change_noise", -0.1), ("motor_lag_s", 3.0),
        ("outlier_gate", 2.0), ("relocalise_after", 0), ("huber_nis", 0.0),
        ("max_sample_evidence", 1.0), ("max_sample_evidence", 0.0),
        ("second_fault_confirm_samples", 0), ("recovery_confirm_samples", 0),
        ("recovery_probe", -1.0), ("recovery_probe_period_s", 0.1),
        ("recovery_window_s", -1.0), ("recovery_min_command_change", -1.0),
        ("kind_simplicity_log_odds", -1.0), ("kind_switch_probability", 1.0),
        ("confirm_samples", 1.5), ("calibrate", "yes"), ("threshold", "0.99"),
    ],
)
def test_new_settings_are_validated(field: str, value: object) -> None:
    with pytest.raises(ValidationError, match=field):
        DetectorSettings(**{field: value})


def test_gate_and_huber_can_be_switched_off() -> None:
    s = DetectorSettings(outlier_gate=None, huber_nis=None)
    det, outs = drive(10.0, glitch_at=(50,), settings=s)
    assert det.rejected_samples == 0 and not outs[50].rejected
