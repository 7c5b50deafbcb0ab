"""Blindness: the divergence forecast over planned commands against the bound's recursion over
the same commands once executed, blindness to an unused wheel, and the closed-loop record."""

from __future__ import annotations

import numpy as np
from _drive import simulate

from omnifault.config import NavigatorSettings, load_scenario, scenario_from_dict
from omnifault.estimation import DetectorSettings, FaultDetector, divergence_curves
from omnifault.estimation.blindness import (
    bank_wheel_variances,
    detector_forecast,
    fault_alternatives,
    forecast_divergence,
    rollout,
)
from omnifault.estimation.robust import CommandChangeNoise
from omnifault.model import RobotParams, mode_gamma
from omnifault.sim import Simulator

P3 = RobotParams()
DT = 0.1
K = 40
#: scripted open-loop commands: every wheel turns, at changing speeds [rad/s]
OMEGA = np.array([[3 * np.sin(0.3 * k), 2 * np.cos(0.2 * k), 1.0 + 0.5 * np.sin(k)]
                  for k in range(K)])


def _scripted(seed: int = 0, pose_std: float = 0.01) -> FaultDetector:
    _, z = simulate(P3, OMEGA, DT, None, np.random.default_rng(seed), np.full(3, pose_std), 0.05)
    det = FaultDetector(P3, DT, DetectorSettings())
    det.reset(z[0])
    for k in range(K):
        det.step(OMEGA[k], z[k + 1])
    return det


def test_forecast_equals_the_realised_divergence_of_the_bound() -> None:
    """Forward from the reset over the commands that were then executed, the forecast is the
    bound's cumulative divergence of the healthy robot from each locked wheel: exactly with the
    recorded poses, within 1e-3 (relative) with the poses rolled out from the start."""
    det = _scripted()
    hist = det._history.view()
    R = np.diag(det.pose_std**2)
    _, realised, alts = divergence_curves(P3, DT, R, hist, 0, 0.0)
    G = np.array([mode_gamma(m) for m in alts])
    forecast = forecast_divergence(P3, DT, R, hist.P0, OMEGA, hist.q_prev, G)
    np.testing.assert_allclose(forecast, realised, rtol=1e-12, atol=1e-12)
    assert realised[-1].min() > 100.0  # a number that could be wrong: tens of nats per wheel
    planned = rollout(P3, hist.q_prev[0], OMEGA, DT)
    ahead = forecast_divergence(P3, DT, R, hist.P0, OMEGA, planned, G)
    np.testing.assert_allclose(ahead, realised, rtol=1e-3, atol=1e-6)


def test_offsets_and_partial_alternatives() -> None:
    """A wheel at half its speed shows about a quarter of a locked wheel's divergence (the
    prediction differences halve, the divergence is quadratic in them); one stuck at the
    speed it is commanded shows nothing."""
    R = np.diag([1e-4] * 3)
    W = np.tile([2.0, -1.0, 1.5], (12, 1))
    q = rollout(P3, np.zeros(3), W, DT)
    G, O, labels = fault_alternatives(3, (("locked", 0.0), ("partial", 0.5), ("stuck", 2.0)))
    assert labels[:4] == ("wheel 1", "wheel 2", "wheel 3", "wheel 1 partial")
    cum = forecast_divergence(P3, DT, R, R, W, q, G, O)
    # to first order: the exact steps are not linear in the wheel speed
    np.testing.assert_allclose(cum[:, 3:6], cum[:, :3] / 4, rtol=1e-4)
    np.testing.assert_allclose(cum[:, 6], 0.0, atol=1e-12)  # wheel 1 stuck at its command
    assert cum[-1, 7] > 0 and cum[-1, 8] > 0


def test_a_plan_that_does_not_turn_wheel_j_is_blind_to_it() -> None:
    """Translation along the body x axis does not turn wheel 1 (at 0 deg, driving along y):
    the forecast is blind to wheel 1 and to no other wheel."""
    det = FaultDetector(P3, DT)
    det.reset(np.zeros(3))
    v = 0.3
    u = np.array([-np.sin(t) * v / P3.wheel_radius for t in P3.wheel_angles])
    W = np.tile(u, (20, 1))
    assert abs(W[0, 0]) < 1e-12 and np.all(np.abs(W[0, 1:]) > 4.0)
    fc = detector_forecast(det, W)
    assert fc.labels == ("wheel 1", "wheel 2", "wheel 3")
    assert fc.blind(2.0).tolist() == [True, False, False]
    assert fc.total[0] == 0.0 and fc.reach_s()[0] == np.inf
    assert 0 < fc.reach_s()[1] <= 2.0
    # at rest: blind to everything; a plan shorter than the window is extended at its rate
    assert detector_forecast(det, np.zeros((20, 3))).blind(2.0).all()
    short = detector_forecast(det, W[:5])
    assert short.blind(2.0).tolist() == [True, False, False]


def test_bank_variances_forecast_the_command_change_noise() -> None:
    """The vectorised forecast of the command-change noise is the step-by-step one."""
    s = DetectorSettings()
    rng = np.random.default_rng(0)
    W = rng.normal(0, 3, (20, 3))
    a = CommandChangeNoise(3, DT, 0.05, s)
    a.reset(W[0] * 0.5)
    stepped = np.array([a.step(w) for w in W])
    b = CommandChangeNoise(3, DT, 0.05, s)
    b.reset(W[0] * 0.5)
    np.testing.assert_allclose(b.over(W), stepped, rtol=1e-12)
    var = bank_wheel_variances(s, DT, 0.05, W, W[0] * 0.5, np.zeros(3))
    np.testing.assert_allclose(var, stepped + s.speed_error_rel**2 * W**2, rtol=1e-12)


def test_closed_loop_records_blind_time() -> None:
    """On a mission whose first leg runs along body x, wheel 1 is counted blind for most of
    that leg and the other wheels hardly; ``blind_every: 1`` and the default agree to within
    the forecast period. Without probing: a probe's rotation makes the planner turn back,
    which turns wheel 1 (the plan is then not blind while it does)."""
    d = load_scenario("healthy").model_dump(mode="json")
    d.update(waypoints=[[3.0, 0.0]], start=[0.0, 0.0, 0.0], duration=20.0)
    d["navigator"]["probing"] = "off"
    sim = Simulator()
    m = sim.run(scenario_from_dict(d)).metrics
    blind = m.detection.blind_s
    assert blind is not None and set(blind) == {"wheel 1", "wheel 2", "wheel 3"}
    assert blind["wheel 1"] >= 0.8 * m.time_to_goal_s
    assert blind["wheel 2"] <= 1.0 and blind["wheel 3"] <= 1.0
    d["navigator"]["blind_every"] = 1
    every = sim.run(scenario_from_dict(d)).metrics.detection.blind_s
    period_s = NavigatorSettings().blind_every * d["dt"]
    assert every is not None and abs(every["wheel 1"] - blind["wheel 1"]) <= period_s
