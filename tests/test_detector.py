"""EKF bank with Bayesian mode probabilities and the fault decision."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from omnifault.estimation import DetectorSettings, FaultDetector, score_detection
from omnifault.estimation.detector import apply_floor
from omnifault.model import (
    Fault,
    FaultSchedule,
    RobotParams,
    calibrated_twist,
    se2_exp,
    step_exact,
    wrap_angle,
)

P3 = RobotParams()
DT = 0.1


def exciting(t: float) -> np.ndarray:
    """Wheel speeds that vary in size and sign on every wheel (rad/s)."""
    return np.array([
        4 * math.sin(0.5 * t) + 2.5,
        5 * math.cos(0.3 * t) - 1.0,
        3.5 * math.sin(0.7 * t + 1.0) + 1.5,
    ])


def constant(w: np.ndarray):
    return lambda t: np.asarray(w, dtype=float)


def run(
    command,
    duration: float,
    faults=(),
    seed: int = 0,
    settings: DetectorSettings | None = None,
    params: RobotParams = P3,
    drop=None,
):
    """Sequential plant (step_exact, onset on a sample), noisy wrapped pose, detector."""
    rng = np.random.default_rng(seed)
    sched = FaultSchedule(list(faults), n_wheels=params.n_wheels)
    det = FaultDetector(params, DT, settings or DetectorSettings())
    q = np.zeros(3)
    det.reset(q + rng.normal(0, 0.01, 3))
    outs = []
    for k in range(int(round(duration / DT))):
        t = k * DT
        w = command(t)
        g, o = sched.vectors(t)
        a = g * w + o + rng.normal(0, 0.05, params.n_wheels) * (g > 0)
        q = np.asarray(step_exact(params, q, a, DT))
        z = q + rng.normal(0, 0.01, 3)
        z[2] = float(wrap_angle(z[2]))
        if drop is not None and drop(k):
            z = None
        outs.append(det.step(w, z))
    return det, outs


@given(
    st.lists(st.floats(-50, 0), min_size=4, max_size=4),
    st.sampled_from([1e-6, 1e-4, 1e-3]),
)
@settings(max_examples=60, deadline=None)
def test_floor_keeps_a_distribution(raw, eps):
    lp = np.asarray(raw)
    lp = lp - np.log(np.sum(np.exp(lp)))
    out = np.asarray(apply_floor(lp.tolist(), math.log(eps)))
    p = np.exp(out)
    assert p.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(p >= eps * (1 - 1e-9))
    # entries above the floor keep their ratios
    hi = np.exp(lp) > eps * 10
    if hi.sum() >= 2:
        r_in = lp[hi] - lp[hi][0]
        r_out = out[hi] - out[hi][0]
        np.testing.assert_allclose(r_out, r_in, atol=1e-9)


def capped_evidence(ll: np.ndarray, cap: float) -> np.ndarray:
    """The per-sample cap against the healthy (decided) hypothesis 0: the hypotheses above it
    lowered together until the best is ``cap`` above it, none below it."""
    excess = ll.max() - ll[0] - cap
    if excess <= 0:
        return ll
    return np.where(ll <= ll[0], ll, np.maximum(ll - excess, ll[0]))


def test_log_domain_bank_equals_direct_product():
    """Without floor and freeze the probabilities are eq. 25: prior times the product of the
    filters' likelihoods, normalised (checked over a short run with a fault). The likelihood of
    a sample is the filter's, capped at ``max_sample_evidence * h`` nats above the decided
    filter's (no sample decides alone); the Huber tail is off here."""
    s = DetectorSettings(probability_floor=0.0, freeze_kl=0.0, huber_nis=None)
    det, outs = run(exciting, 3.0, [Fault(wheel=2, time=1.5)], seed=4, settings=s)
    cap = s.max_sample_evidence * det.decision_log_odds
    prior = np.array([1 - 3e-6, 1e-6, 1e-6, 1e-6])
    lik = np.ones(4)
    checked = 0
    for out in outs:
        ll = capped_evidence(out.log_likelihoods, cap)
        lik = lik * np.exp(ll)  # direct product, no logs
        direct = prior * lik / np.sum(prior * lik)
        if out.new_decision:
            # decided on what the direct product says; the bank is re-based from here on
            assert direct[2] >= s.threshold
            break
        np.testing.assert_allclose(out.probabilities, direct, rtol=1e-9, atol=1e-300)
        checked += 1
    assert checked >= 15
    assert det.decisions[0].wheel == 2


def test_markov_prior_matches_hand_computation():
    s = DetectorSettings(probability_model="markov", switch_probability=3e-3, freeze_kl=0.0,
                         huber_nis=None)
    det, outs = run(exciting, 1.0, seed=1, settings=s)
    cap = s.max_sample_evidence * det.decision_log_odds
    H = 4
    p = np.array([1 - 3 * 1e-3, 1e-3, 1e-3, 1e-3])  # initial: switch probability / (H - 1)
    Pi = np.full((H, H), 1e-3)
    np.fill_diagonal(Pi, 1 - 3e-3)
    for out in outs:
        ll = capped_evidence(out.log_likelihoods, cap)
        p = (Pi.T @ p) * np.exp(ll)
        p = p / p.sum()
        np.testing.assert_allclose(out.probabilities, p, rtol=1e-9)


@pytest.mark.parametrize("model", ["floor", "markov"])
def test_lock_in_regression_fault_after_long_healthy_run(model):
    """A fault after 60 s of healthy driving is found as fast as one after 2 s; the paper's plain
    product (no floor) locks in and misses it."""
    w = np.array([2.8, -5.4, 5.0])  # a straight line; every wheel above 2 rad/s
    s = DetectorSettings(probability_model=model)
    delays = []
    for onset in (2.0, 60.0):
        det, _ = run(constant(w), onset + 3.0, [Fault(wheel=1, time=onset)], seed=11, settings=s)
        sc = score_detection(det.decisions, [Fault(wheel=1, time=onset)])
        assert sc.detected and sc.correct_wheel and sc.false_alarms == 0
        delays.append(sc.delay_s)
    assert max(delays) <= 0.3 + 1e-9
    assert abs(delays[1] - delays[0]) <= 0.1 + 1e-9
    plain = DetectorSettings(probability_floor=0.0, estimate_gamma=False, estimate_offset=False)
    det, _ = run(constant(w), 65.0, [Fault(wheel=1, time=60.0)], seed=11, settings=plain)
    assert det.decisions == [] or det.decisions[0].time_s - 60.0 > 1.0


@pytest.mark.parametrize("model", ["floor", "markov"])
def test_no_alarm_at_rest(model):
    s = DetectorSettings(probability_model=model)
    det, outs = run(constant(np.zeros(3)), 300.0, seed=2, settings=s)
    assert det.decisions == []
    assert all(o.status == "undetermined" for o in outs)
    np.testing.assert_allclose(outs[-1].probabilities, outs[0].probabilities, rtol=1e-12)
    assert det.frozen_steps == len(outs)


def test_no_alarm_while_driving_healthy():
    det, outs = run(exciting, 120.0, seed=5)
    assert det.decisions == []
    assert outs[-1].status in ("healthy", "undetermined")
    assert outs[-1].probabilities[0] > 0.99


def test_nan_or_missing_measurement_is_skipped():
    w = np.array([2.8, -5.4, 5.0])
    det, outs = run(constant(w), 6.0, seed=3, drop=lambda k: k in (10, 11, 30))
    assert det.skipped_updates == 3
    assert [o.updated for o in outs].count(False) == 3
    assert all(np.all(np.isfinite(o.x_hat)) for o in outs)
    # a skipped step carries the prediction and leaves the probabilities unchanged
    np.testing.assert_array_equal(outs[10].probabilities, outs[9].probabilities)
    before = outs[9].x_hat
    # the prediction runs through the calibration estimate in force (1 when exact)
    cal = outs[9]
    twist = calibrated_twist(P3, w, cal.calibration_scale, 1.0 / cal.calibration_body_scale)
    expected = np.asarray(se2_exp(before, twist, DT))
    np.testing.assert_allclose(outs[10].x_hat, expected, atol=1e-12)
    out = det.step(w, np.array([np.nan, 0.0, 0.0]))
    assert not out.updated and det.skipped_updates == 4
    assert np.all(np.isfinite(out.x_hat)) and np.all(np.isfinite(out.probabilities))


def test_double_fault_reported_uncontrollable():
    faults = [Fault(wheel=1, time=5.0), Fault(wheel=3, time=12.0)]
    det, outs = run(exciting, 20.0, faults, seed=6)
    wheels = [d.wheel for d in det.decisions]
    assert wheels == [1, 3]
    first, second = det.decisions
    assert 5.0 <= first.time_s <= 6.0
    # a second fault holds the threshold for second_fault_confirm_samples (1 s), each sample
    # beyond what calibration could explain, against the estimated first fault: 1-3 s
    assert 12.0 + 0.1 * det.settings.second_fault_confirm_samples <= second.time_s <= 15.0
    assert outs[-1].status == "uncontrollable"
    assert any(o.status == "fault" for o in outs)
    np.testing.assert_allclose(outs[-1].gamma_hat, [0.0, 1.0, 0.0], atol=1e-12)
    assert "wheels 1, 3 failed" in outs[-1].hypotheses


def test_partial_fault_gamma_estimated_within_005():
    det, outs = run(exciting, 50.0, [Fault(wheel=2, time=10.0, kind="partial", gamma=0.5)],
                    seed=7)
    assert det.decisions and det.decisions[0].wheel == 2
    assert outs[-1].status == "fault" and outs[-1].kind == "partial"
    assert outs[-1].gamma_hat[1] == pytest.approx(0.5, abs=0.05)
    assert outs[-1].offset_hat[1] == pytest.approx(0.0, abs=0.3)
    np.testing.assert_array_equal(outs[-1].gamma_hat[[0, 2]], [1.0, 1.0])


def test_stuck_wheel_isolated_and_offset_estimated():
    det, outs = run(exciting, 30.0, [Fault(wheel=3, time=8.0, kind="stuck", value=-3.0)],
                    seed=8)
    assert [d.wheel for d in det.decisions] == [3]
    assert det.decisions[0].time_s - 8.0 < 0.5
    assert outs[-1].kind == "stuck"
    assert outs[-1].gamma_hat[2] == 0.0
    assert outs[-1].offset_hat[2] == pytest.approx(-3.0, abs=0.15)


def test_stuck_wheel_commanded_zero_is_still_isolated():
    """A wheel commanded 0 that runs away must not be blamed on another wheel."""
    w = np.array([0.0, 3.464, -3.464])  # straight line along the first wheel's axis
    det, _ = run(constant(w), 15.0, [Fault(wheel=1, time=5.0, kind="stuck", value=-4.0)], seed=9)
    assert [d.wheel for d in det.decisions] == [1]


def test_locked_models_only_reproduce_the_paper_bank():
    s = DetectorSettings(estimate_gamma=False, estimate_offset=False)
    det, outs = run(exciting, 12.0, [Fault(wheel=2, time=5.0)], seed=10, settings=s)
    assert det.hypotheses[2] == "wheel 2 locked"
    assert [d.wheel for d in det.decisions] == [2] and det.decisions[0].kind == "locked"
    np.testing.assert_array_equal(outs[-1].gamma_hat, [1.0, 0.0, 1.0])


def test_four_wheel_base():
    p4 = RobotParams.regular(4)

    def cmd(t):
        return np.array([3 * math.sin(0.5 * t) + 3, 4 * math.cos(0.3 * t), -3.0,
                         2 * math.sin(0.2 * t) - 3])

    det, outs = run(cmd, 15.0, [Fault(wheel=3, time=6.0)], seed=12, params=p4)
    assert len(det.hypotheses) == 5
    assert [d.wheel for d in det.decisions] == [3]
    assert det.decisions[0].time_s - 6.0 <= 0.5
    assert outs[-1].gamma_hat.shape == (4,)


def test_same_seed_same_numbers():
    a = run(exciting, 8.0, [Fault(wheel=1, time=4.0)], seed=13)[1]
    b = run(exciting, 8.0, [Fault(wheel=1, time=4.0)], seed=13)[1]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.probabilities, y.probabilities)
        np.testing.assert_array_equal(x.x_hat, y.x_hat)


def test_output_before_first_step_and_reset():
    det = FaultDetector(P3, DT)
    det.reset([1.0, 2.0, 0.3])
    out = det.output()
    assert out.t == 0.0 and out.decision is None and out.decided_mode == 0
    np.testing.assert_array_equal(out.x_hat, [1.0, 2.0, 0.3])
    np.testing.assert_array_equal(out.gamma_hat, np.ones(3))
    assert out.probabilities.sum() == pytest.approx(1.0)


def test_bad_settings_refused_with_clear_errors():
    with pytest.raises(ValidationError, match="threshold"):
        DetectorSettings(threshold=1.5)
    with pytest.raises(ValidationError, match="probability_floor"):
        DetectorSettings(probability_floor=-1e-3)
    with pytest.raises(ValidationError, match="confirm_samples"):
        DetectorSettings(confirm_samples=0)
    with pytest.raises(ValidationError, match="pose_std"):
        DetectorSettings(pose_std=[0.01, 0.01])
    with pytest.raises(ValidationError, match="'floor' or 'markov'"):
        DetectorSettings(probability_model="plain")
    with pytest.raises(ValidationError, match="extra"):
        DetectorSettings(thresold=0.9)
    with pytest.raises(ValidationError, match="restart_log_odds"):
        DetectorSettings(probability_floor=0.0, restart_log_odds=2.0)
    with pytest.raises(ValidationError, match="freeze_kl"):
        DetectorSettings(freeze_kl=float("nan"))
    # pydantic's ValidationError is a ValueError: callers can catch ValueError
    assert issubclass(ValidationError, ValueError)
    with pytest.raises(ValueError, match="dt"):
        FaultDetector(P3, -0.1)
    with pytest.raises(ValueError, match="settings"):
        FaultDetector(P3, 0.1, {"threshold": 0.9})  # type: ignore[arg-type]
    det = FaultDetector(P3, 0.1)
    with pytest.raises(ValueError, match="omega_cmd"):
        det.step(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="q0"):
        det.reset([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="true_mode"):
        det.information_bound_s(0, 1.0)


def test_settings_come_from_yaml_like_dicts():
    s = DetectorSettings.model_validate({"pose_std": [0.02, 0.02, 0.01], "confirm_samples": 2})
    det = FaultDetector(P3, 0.1, s, pose_std=(0.5, 0.5, 0.5), wheel_std=0.1)
    np.testing.assert_allclose(det.pose_std, [0.02, 0.02, 0.01])
    assert det.wheel_std == 0.1  # settings.wheel_std None: the argument is used
    assert DetectorSettings.model_validate(s.model_dump()) == s


def test_every_setting_is_documented():
    doc = DetectorSettings.__doc__ or ""
    missing = [name for name in DetectorSettings.model_fields if name not in doc]
    assert missing == []
