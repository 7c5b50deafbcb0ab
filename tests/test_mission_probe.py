"""Probing inside a mission (:mod:`omnifault.runtime.mission_probe`): the wave keeps a
healthy robot's extra motion within the bounds on every preset geometry and, in the corner
direction, turns the blind wheel faster than any other twist within them; a blind-start locked
wheel is found fast with probing and slowly without; a healthy mission with probing raises no
alarm and arrives about when it would without."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from omnifault.config import (
    MissionProbeSettings,
    ScenarioError,
    load_scenario,
    scenario_from_dict,
)
from omnifault.model import RobotParams, body_twist, step_exact
from omnifault.runtime.mission_probe import (
    CORNER_TRANSLATION_SHARE,
    half_period_excursion,
    probe_amplitude,
    probe_sequence,
    probe_vector,
)
from omnifault.sim import Simulator

PRESETS = ("omni3", "omni4-x", "mecanum4")


def _within(params: RobotParams, dt: float, s: MissionProbeSettings) -> None:
    """Every wheel's wave respects the speed limits and both bounds over a half period, one of
    the limits is reached (the wave is the largest allowed), and a corner wave turns its wheel
    at least as fast as any twist within the same bounds and limits."""
    D, H = s.margin * s.max_displacement_m, s.margin * math.radians(s.max_heading_deg)
    hold = s.half_period_steps * dt
    lim = np.asarray(params.wheel_speed_limits)
    S = np.asarray(params.S_body) / params.wheel_radius
    rng = np.random.default_rng(0)
    for j in range(1, params.n_wheels + 1):
        v = probe_vector(params, j, dt, s)
        assert v[j - 1] > 0 and (np.abs(v) <= lim + 1e-9).all()
        disp, head = half_period_excursion(params, v, dt, s.half_period_steps)
        assert disp <= D * (1 + 1e-9) and head <= H * (1 + 1e-9)
        tw = body_twist(params, v)
        # the analytic excursion |twist| h dt reaches a bound (the exact step's chord is shorter)
        tight = [math.hypot(tw[0], tw[1]) * hold / D, abs(tw[2]) * hold / H,
                 float(np.max(np.abs(v) / lim))]  # fmt: skip
        assert max(tight) == pytest.approx(1.0)
        if s.direction == "wheel":
            assert np.count_nonzero(v) == 1
            continue
        # random twists within the corner's bounds, scaled into the limits: none turns wheel j
        # faster
        xy = rng.normal(size=(200, 2))
        radius = CORNER_TRANSLATION_SHARE * D / hold * rng.uniform(0, 1, (200, 1))
        xy *= radius / np.linalg.norm(xy, axis=1)[:, None]
        t = np.column_stack([xy, rng.uniform(-H / hold, H / hold, 200)])
        w = t @ S.T
        w *= np.minimum(1.0, np.min(lim / np.maximum(np.abs(w), 1e-12), axis=1))[:, None]
        assert (w[:, j - 1] <= v[j - 1] + 1e-9).all()


@pytest.mark.parametrize("direction", ["corner", "wheel"])
@pytest.mark.parametrize("name", PRESETS)
def test_wave_respects_the_bounds_on_every_preset(name: str, direction: str) -> None:
    params = RobotParams.preset(name)
    s = MissionProbeSettings(direction=direction)
    _within(params, 0.1, s)
    # omni3, wheel alone, default bounds: the translation bound binds, margin * 3 cm / (r *
    # 2/3 * h dt); the corner adds the rotation's share and turns the other wheels too
    if name == "omni3":
        h = s.half_period_steps * 0.1
        a = s.margin * 0.03 / (0.05 * 2 / 3 * h)
        assert probe_amplitude(params, 1, 0.1) == pytest.approx(a)
        if direction == "corner":
            b = s.margin * math.radians(s.max_heading_deg) * 0.2 / (0.05 * h)
            v = probe_vector(params, 1, 0.1, s)
            assert v[0] == pytest.approx(CORNER_TRANSLATION_SHARE * a * 2 / 3 + b)
            assert v[1] == pytest.approx(v[2])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.sampled_from(PRESETS), st.sampled_from(["corner", "wheel"]),
    st.floats(0.005, 0.2), st.floats(0.5, 45.0), st.floats(0.1, 1.0),
    st.integers(1, 10), st.sampled_from([0.02, 0.05, 0.1]),
)
def test_wave_respects_the_bounds_over_random_settings(
    name: str, direction: str, disp: float, head: float, margin: float, h: int, dt: float
) -> None:
    s = MissionProbeSettings(max_displacement_m=disp, max_heading_deg=head, margin=margin,
                             half_period_steps=h, direction=direction)  # fmt: skip
    _within(RobotParams.preset(name), dt, s)


@pytest.mark.parametrize("direction", ["corner", "wheel"])
@pytest.mark.parametrize("name", PRESETS)
def test_probe_sequence_returns_a_healthy_robot_to_its_start(name: str, direction: str) -> None:
    params = RobotParams.preset(name)
    s = MissionProbeSettings(direction=direction)
    vectors = [probe_vector(params, j, 0.1, s) for j in range(1, params.n_wheels + 1)]
    h = s.half_period_steps
    U = probe_sequence(vectors, h, 4 * h * len(vectors))
    # zero mean on every wheel, and each wheel's extra angle never beyond h dt times its speed
    assert np.allclose(U.sum(axis=0), 0.0)
    for i, v in enumerate(vectors):
        angle = np.cumsum(U[4 * h * i: 4 * h * (i + 1)], axis=0) * 0.1
        assert (np.abs(angle) <= np.abs(v) * h * 0.1 + 1e-12).all()
    q = np.zeros(3)
    peak = head = 0.0
    for u in U:
        q = step_exact(params, q, u, 0.1)
        peak, head = max(peak, math.hypot(q[0], q[1])), max(head, abs(q[2]))
    assert peak <= s.margin * s.max_displacement_m * (1 + 1e-9)
    assert head <= s.margin * math.radians(s.max_heading_deg) * (1 + 1e-9)
    assert np.allclose(q, 0.0, atol=1e-12)


def test_probing_settings_are_validated() -> None:
    d = load_scenario("healthy").model_dump(mode="json")
    assert d["navigator"]["probing"] == "auto"
    for bad in ({"probing": "sometimes"}, {"mission_probe": {"max_displacement_m": -0.1}},
                {"mission_probe": {"half_period_steps": 1.5}}, {"mission_probe": {"amp": 1}},
                {"mission_probe": {"direction": "sideways"}}):
        e = dict(d, navigator=dict(d["navigator"], **bad))
        with pytest.raises(ScenarioError) as err:
            scenario_from_dict(e)
        assert "\n" not in str(err.value) and "navigator" in str(err.value)


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator()


def _blind_start(faults: list[dict[str, Any]], probing: str, **probe: Any) -> Any:
    """benchmarks/active_diagnosis.py's blind start: first leg along the body x axis, which
    wheel 1 does not turn."""
    d = load_scenario("healthy").model_dump(mode="json")
    d.update(waypoints=[[3.0, 0.0], [3.0, 2.0]], start=[0.0, 0.0, 0.0], duration=40.0,
             faults=faults)  # fmt: skip
    d["navigator"]["probing"] = probing
    d["navigator"]["mission_probe"].update(probe)
    return scenario_from_dict(d)


def test_blind_start_locked_wheel_is_found_fast_with_probing(sim: Simulator) -> None:
    f = [{"wheel": 1, "time": 0.0, "kind": "locked"}]
    on = sim.run(_blind_start(f, "auto"), seed=0).metrics.detection
    off = sim.run(_blind_start(f, "off"), seed=0).metrics.detection
    assert on.wheel == off.wheel == 1 and on.kind == off.kind == "locked"
    assert off.delay_s is not None and off.delay_s > 8.0  # found when the robot turns
    assert on.delay_s is not None and on.delay_s <= 1.5 and on.delay_s < off.delay_s / 4
    assert off.probing_s == 0.0 and 0 < (on.probing_s or 0.0) <= on.delay_s
    # the extra commands as sent: the analytic bound (margin * 3 cm) up to the motion they
    # are added to
    assert on.probe_excursion_m is not None and on.probe_excursion_m <= 0.03


def test_the_corner_wave_finds_a_blind_locked_wheel_sooner_than_the_wheel_alone(
    sim: Simulator,
) -> None:
    f = [{"wheel": 1, "time": 0.0, "kind": "locked"}]
    delay = {d: [sim.run(_blind_start(f, "auto", direction=d), seed=s).metrics.detection.delay_s
                 for s in range(3)] for d in ("corner", "wheel")}  # fmt: skip
    assert all(x is not None for v in delay.values() for x in v)
    assert max(delay["corner"]) < min(delay["wheel"])  # type: ignore[type-var]


def test_the_identified_motor_lag_finds_a_blind_partial_wheel_sooner(sim: Simulator) -> None:
    """Wheel 1 at half its command from t = 0 on its blind leg, motors lagging 120 ms: with
    the lag identified (from the departure and the wave's own jumps) the spell's steps are
    judged without the full allowance, and the wheel is named sooner than with the allowance
    alone; the run reports the lag it found."""
    f = [{"wheel": 1, "time": 0.0, "kind": "partial", "gamma": 0.5}]
    delays, lags = {}, {}
    for identify in (True, False):
        sc = _blind_start(f, "auto").model_dump(mode="json")
        sc["plant"] = {"type": "kinematic", "motor_tau": 0.12}
        sc["estimator"]["identify_motor_lag"] = identify
        det = sim.run(scenario_from_dict(sc), seed=2).metrics.detection
        assert det.wheel == 1 and det.kind == "partial" and det.false_alarms == 0
        delays[identify] = det.delay_s
        assert det.calibration is not None
        lags[identify] = det.calibration["motor_lag_s"]
    assert lags[False] is None and lags[True] is not None and abs(lags[True] - 0.12) <= 0.03
    assert delays[True] is not None and delays[False] is not None
    assert delays[True] < delays[False] / 2


def test_healthy_mission_with_probing_no_alarm_small_delay(sim: Simulator) -> None:
    on = sim.run(_blind_start([], "auto"), seed=1)
    off = sim.run(_blind_start([], "off"), seed=1)
    mo, mf = on.metrics, off.metrics
    assert mo.completed and mf.completed
    assert mo.detection.false_alarms == 0 and mo.detection.detected is False
    assert (mo.detection.probing_s or 0.0) > 0.5  # it did probe the blind first leg
    assert mo.time_to_goal_s is not None and mf.time_to_goal_s is not None
    assert mo.time_to_goal_s <= 1.03 * mf.time_to_goal_s
    # the probing run's true path stays within 3 cm of the passive run's
    assert _path_gap(on.q_true[:, :2], off.q_true[:, :2]) <= 0.03


def _path_gap(q: np.ndarray, ref: np.ndarray) -> float:
    """Largest distance [m] from the points ``q`` (K, 2) to the polyline ``ref`` (M, 2)."""
    a, ab = ref[:-1], np.diff(ref, axis=0)
    L2 = np.maximum((ab**2).sum(axis=1), 1e-12)
    t = np.clip(((q[:, None, :] - a[None]) * ab[None]).sum(axis=2) / L2[None], 0.0, 1.0)
    near = a[None] + t[..., None] * ab[None]
    return float(np.sqrt(((q[:, None, :] - near) ** 2).sum(axis=2)).min(axis=1).max())


def test_probing_is_traced_and_drawn(sim: Simulator) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from omnifault.viz import plot_trajectory

    res = sim.run(_blind_start([{"wheel": 1, "time": 0.0, "kind": "locked"}], "auto"), seed=0)
    assert res.probing is not None and res.probing.any()
    assert res.probing.sum() * res.dt == pytest.approx(res.metrics.detection.probing_s)
    assert res.to_pandas()["probing"].sum() == res.probing.sum()
    # the probe stops at the decision and does not come back (a decision is in force)
    t_det = res.metrics.detection.time_s
    assert t_det is not None and not res.probing[res.t >= t_det].any()
    ax = plot_trajectory(res)
    assert "probing" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_no_probing_near_an_obstacle(sim: Simulator) -> None:
    # an obstacle beside the first leg whose inflated boundary (0.2 + 0.25 + 0.05 m) the
    # planner passes 13-15 cm off; spells as long as the leg stays blind
    def run(excursions: float) -> Any:
        d = _blind_start([], "auto", clearance_excursions=excursions, max_spell_s=20.0,
                         resolution_gamma=0.9).model_dump(mode="json")  # fmt: skip
        d["obstacles"] = [{"x": 1.5, "y": 0.65, "radius": 0.2}]
        res = sim.run(scenario_from_dict(d), seed=0)
        gap = np.hypot(res.q_est[:, 0] - 1.5, res.q_est[:, 1] - 0.65) - 0.5
        assert res.metrics.collisions == 0 and res.probing is not None
        return res.probing, gap < 0.3

    # no gate: it probes beside the obstacle; kept 10 excursions (30 cm) off: never there
    probing, near = run(0.0)
    assert (probing & near).sum() > 10
    probing, near = run(10.0)
    assert near.any() and probing.any() and not (probing & near).any()
