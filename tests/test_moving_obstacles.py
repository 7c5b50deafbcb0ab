"""Moving obstacles: true motion, sensing and tracking, per-stage NMPC parameters, slot
selection and shaping over the horizon, truth-based clearance and contacts, the closed loop."""

from __future__ import annotations

import hashlib
import math
from functools import partial
from typing import Any

import numpy as np
import pytest

from omnifault.config import ScenarioError, load_scenario, scenario_from_dict
from omnifault.control import NMPC, NMPCSettings
from omnifault.control.reference import shape_around_obstacles
from omnifault.estimation import ObstacleTracker
from omnifault.model import (
    Fault,
    FaultSchedule,
    Obstacle,
    ObstacleForecast,
    RobotParams,
    clearance_at,
    mode_gamma,
    step_exact,
)
from omnifault.sim import ControlStep, KinematicPlant, Mission, Simulator
from omnifault.sim.encounters import EncounterMonitor, escape_speed
from omnifault.sim.result import without_timings

P = RobotParams()
FP = 0.25


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator()


def mission_dict(**over: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"name": "m", "dt": 0.1, "duration": 5.0, "start": [0.0, 0.0, 0.0],
                         "waypoints": [[2.0, 0.0]], "noise": {"seed": 0}}  # fmt: skip
    d.update(over)
    return d


# --------------------------------------------------------------------------- true motion
def test_constant_velocity_and_path_motion() -> None:
    o = Obstacle(1.0, 2.0, 0.3, vx=0.5, vy=-0.25, at_time=2.0)
    np.testing.assert_allclose(o.positions([0.0, 2.0, 6.0]), [[0.0, 2.5], [1.0, 2.0], [3.0, 1.0]])
    np.testing.assert_allclose(o.velocities([0.0, 9.0]), [[0.5, -0.25], [0.5, -0.25]])
    p = Obstacle.along_path(0.2, [(1.0, 0.0, 0.0), (3.0, 2.0, 0.0), (4.0, 2.0, 1.0)])
    assert (p.x, p.y) == (0.0, 0.0) and p.moving
    np.testing.assert_allclose(p.positions([0.0, 2.0, 3.5, 10.0]),
                               [[0.0, 0.0], [1.0, 0.0], [2.0, 0.5], [2.0, 1.0]])  # fmt: skip
    np.testing.assert_allclose(p.velocities([0.5, 1.0, 3.0, 5.0]),
                               [[0, 0], [1, 0], [0, 1], [0, 0]])  # fmt: skip
    assert not Obstacle(1.0, 2.0, 0.3).moving
    assert Obstacle(1.0, 2.0, 0.3, vx=0.0).moving  # a mover standing still is still tracked
    c = clearance_at([[0.0, 2.5], [0.0, 0.0]], [0.0, 0.0], [o, p], FP)
    np.testing.assert_allclose(c, [[-0.55, 2.5 - 0.45], [2.5 - 0.55, -0.45]])


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"x": 0, "y": 0, "radius": 0.2, "vx": math.inf}, "vx"),
        ({"x": 0, "y": 0, "radius": 0.2, "at_time": math.nan}, "at_time"),
        ({"x": 0, "y": 0, "radius": 0.2, "vx": 1.0, "path": ((0, 0, 0), (1, 1, 1))}, "not both"),
        ({"x": 0, "y": 0, "radius": 0.2, "path": ((0, 0, 0),)}, "two knots"),
        ({"x": 0, "y": 0, "radius": 0.2, "path": ((1, 0, 0), (1, 1, 1))}, "increase"),
    ],
)
def test_bad_obstacle_motion_refused(kwargs: dict[str, Any], needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        Obstacle(**kwargs)


# --------------------------------------------------------------------------- scenario format
def test_scenario_forms_and_dump() -> None:
    sc = scenario_from_dict(mission_dict(obstacles=[
        {"x": 1.0, "y": 1.5, "radius": 0.2},
        {"x": 1.0, "y": -1.5, "radius": 0.2, "vx": 0.1, "vy": 0.2},
        {"x": 3.0, "y": 0.0, "radius": 0.2, "vy": 0.5, "at_time": 4.0},
        {"radius": 0.3, "path": [[0, 5, 5], [2, 6, 5]]},
    ]))  # fmt: skip
    dumped = sc.model_dump(mode="json")["obstacles"]
    assert dumped[0] == {"x": 1.0, "y": 1.5, "radius": 0.2}  # static: as before
    assert dumped[2] == {"x": 3.0, "y": 0.0, "radius": 0.2, "vy": 0.5, "at_time": 4.0}
    assert dumped[3] == {"radius": 0.3, "path": [[0.0, 5.0, 5.0], [2.0, 6.0, 5.0]]}
    obs = sc.obstacle_list()
    assert [o.moving for o in obs] == [False, True, True, True]
    assert obs[2].position(0.0).tolist() == [3.0, -2.0]
    assert scenario_from_dict(sc.model_dump(mode="json")).obstacle_list() == obs
    assert sc.noise.obstacle_std == 0.05
    m = Mission.from_scenario(sc)
    assert len(m.static_obstacles) == 1 and len(m.moving_obstacles) == 3


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"obstacles": [{"x": 1.0, "y": 1.0, "radius": 0.2, "vx": True}]}, "obstacles[0].vx"),
        ({"obstacles": [{"x": 1.0, "y": 1.0, "radius": 0.2, "vy": 1e3}]}, "obstacles[0].vy"),
        ({"obstacles": [{"x": 1.0, "y": 1.0, "radius": 0.2, "at_time": 2.0}]}, "at_time goes"),
        ({"obstacles": [{"x": 1.0, "radius": 0.2, "vx": 0.1}]}, "obstacle needs y"),
        ({"obstacles": [{"radius": 0.2, "path": [[0, 1, 1]]}]}, "obstacles[0].path"),
        ({"obstacles": [{"radius": 0.2, "path": [[0, 1, 1], [0, 2, 2]]}]}, "increase strictly"),
        ({"obstacles": [{"radius": 0.2, "path": [[0, 1], [1, 2, 2]]}]}, "must be [t, x, y]"),
        ({"obstacles": [{"radius": 0.2, "x": 1.0, "path": [[0, 1, 1], [1, 2, 2]]}]},
         "takes only radius and path, not x"),
        ({"obstacles": [{"x": 0.1, "y": 0.1, "radius": 0.2, "vx": 1.0}]},
         "inside the moving obstacles[0] at t = 0"),
        ({"obstacles": [{"radius": 0.2, "path": [[0, 0.2, 0], [1, 5, 5]]}]},
         "inside the moving obstacles[0] at t = 0"),
        ({"noise": {"obstacle_std": -0.1}}, "noise.obstacle_std"),
        ({"controller": {"obstacle_prediction": "kalman"}}, "controller.obstacle_prediction"),
        ({"controller": {"obstacle_accel_noise": 0.0}}, "controller.obstacle_accel_noise"),
        ({"controller": {"obstacle_uncertainty_scale": -1.0}},
         "controller.obstacle_uncertainty_scale"),
        ({"controller": {"obstacle_growth_max": -0.1}}, "controller.obstacle_growth_max"),
    ],
)
def test_each_new_field_validated(change: dict[str, Any], needle: str) -> None:
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(mission_dict(**change))
    assert needle in str(err.value), str(err.value)


def test_only_static_obstacles_are_refused_on_waypoints() -> None:
    """A waypoint a mover passes over later, or the start it will cross later, is fine."""
    scenario_from_dict(mission_dict(obstacles=[
        {"x": 2.0, "y": 0.0, "radius": 0.3, "vy": 0.5, "at_time": 3.0},   # on the waypoint at 3 s
        {"x": 0.0, "y": 0.0, "radius": 0.3, "vy": 0.5, "at_time": 2.0},   # on the start at 2 s
    ]))  # fmt: skip
    with pytest.raises(ScenarioError, match="waypoints"):
        scenario_from_dict(mission_dict(obstacles=[{"x": 2.0, "y": 0.1, "radius": 0.3}]))


# --------------------------------------------------------------------------- tracking
def test_tracker_converges_on_a_constant_velocity_mover() -> None:
    """Noisy samples of a mover at (0.4, -0.3) m/s: position and velocity converge, the
    innovations are consistent with their covariance, and the forecast one horizon ahead is
    within three of its standard deviations of the truth."""
    o = Obstacle(1.0, 2.0, 0.3, vx=0.4, vy=-0.3)
    std = 0.05
    rng = np.random.default_rng(3)
    z = o.positions(0.1 * np.arange(150)) + rng.normal(0.0, std, (150, 2))
    truth = np.concatenate([o.position(14.9), o.velocity])
    # nearly the true model (small acceleration noise): converges tightly
    tight = ObstacleTracker([o.radius], dt=0.1, position_std=std, accel_noise=0.02)
    for k in range(150):
        tight.step(z[k : k + 1])
    assert np.abs(tight.x[0] - truth).max() < 0.02
    # the default model: consistent (errors within 3 sigma, NIS of mean 2)
    trk = ObstacleTracker([o.radius], dt=0.1, position_std=std, accel_noise=0.3)
    nis = []
    for k in range(150):
        trk.step(z[k : k + 1])
        if k >= 10:
            nis.append(float(trk.nis[0]))
    err = trk.x[0] - truth
    sd = np.sqrt(np.diag(trk.P[0]))
    assert np.all(np.abs(err) < 3.0 * sd), (err, sd)
    assert np.abs(err[:2]).max() < 0.05 and np.abs(err[2:]).max() < 0.2
    assert 1.5 < np.mean(nis) < 2.6  # chi-square with 2 degrees of freedom: mean 2
    f = trk.forecast(30)
    ahead = o.positions(14.9 + 0.1 * np.arange(31))
    miss = np.hypot(*(f.centres[0] - ahead).T)
    assert np.all(miss < 3.0 * f.sigma[0])
    assert np.all(np.diff(f.sigma[0]) > 0)  # the uncertainty grows along the horizon
    flat = trk.forecast(30, "none")
    assert np.all(flat.centres[0] == trk.x[0, :2]) and np.ptp(flat.sigma[0]) == 0.0
    with pytest.raises(ValueError, match="mode"):
        trk.forecast(30, "kalman")


def test_tracker_skips_missing_samples_and_starts_late_tracks() -> None:
    trk = ObstacleTracker([0.3, 0.4], dt=0.1, position_std=0.01, accel_noise=0.3)
    trk.step([[0.0, 0.0], [np.nan, np.nan]])
    assert trk.started.tolist() == [True, False]
    trk.step([[0.05, 0.0], [1.0, 1.0]])
    assert trk.started.tolist() == [True, True] and math.isnan(trk.nis[1])
    p_before = trk.P[0].copy()
    trk.step([[np.nan, np.nan], [1.0, 1.0]])  # obstacle 0 predicted only: more uncertain
    assert math.isnan(trk.y[0, 0]) and trk.P[0, 0, 0] > p_before[0, 0]
    assert trk.forecast(5).count == 2
    with pytest.raises(ValueError, match="radii"):
        ObstacleTracker([0.0], 0.1, 0.05, 0.3)


# --------------------------------------------------------------------------- NMPC parameters
def forecast_line(N: int, start: tuple[float, float], v: tuple[float, float], dt: float = 0.1,
                  sigma: float = 0.0, radius: float = 0.2) -> ObstacleForecast:  # fmt: skip
    tau = dt * np.arange(N + 1)
    c = np.array(start)[None, :] + tau[:, None] * np.array(v)[None, :]
    return ObstacleForecast(c[None], np.full((1, N + 1), sigma), np.array([radius]))


def test_forecast_reaches_every_stage_with_grown_radii() -> None:
    """Stage k of the compiled problem holds the forecast's centre at k and the radius
    r + footprint + margin + min(scale sigma_k, growth_max); the constraint values of a
    plan, evaluated by the compiled model and by the CasADi functions, are those by hand;
    the Ipopt back-end gets the same parameters."""
    N = 10
    s = NMPCSettings(horizon=N, obstacle_uncertainty_scale=2.0, obstacle_growth_max=0.25)
    mpc = NMPC(P, s, FP)
    mpc.set_obstacles([Obstacle(-3.0, 3.0, 0.3)])
    U = np.tile([3.0, -3.0, 0.0], (N, 1))
    X = np.zeros((N + 1, 3))
    for k in range(N):
        X[k + 1] = step_exact(P, X[k], U[k], 0.1)
    # a mover 0.4 m to the side of the plan at each of its stages
    f = ObstacleForecast((X[:, :2] + [0.4, -0.1])[None],
                         np.array([0.01 * np.arange(N + 1) ** 1.5]), np.array([0.2]))
    mpc.set_obstacle_forecast(f)
    mpc.make_step(np.zeros(3), np.array([1.0, 0.0, 0.0]), mode_gamma(0))  # fills the slots
    ev = mpc.evaluate(np.zeros(3), U, np.zeros(3), mode_gamma(0), compiled=True)
    ev_py = mpc.evaluate(np.zeros(3), U, np.zeros(3), mode_gamma(0))
    b = mpc.backend.buffers
    slot = 1  # the static obstacle has slot 0 for good, the mover the next free one
    R = 0.2 + FP + s.obstacle_margin + np.minimum(2.0 * f.sigma[0], 0.25)
    np.testing.assert_allclose(b.obs[:, slot, :2], f.centres[0])
    np.testing.assert_allclose(b.obs[:, slot, 2], R)
    np.testing.assert_allclose(b.obs[:, 0], np.tile([-3.0, 3.0, 0.3 + FP + 0.05], (N + 1, 1)))
    assert b.obs_on[:2].tolist() == [1, 1]
    h = np.hypot(X[:, 0] - f.centres[0, :, 0], X[:, 1] - f.centres[0, :, 1]) - R
    assert ev["max_violation_m"] == pytest.approx(max(0.0, float(-h[1:].min())), abs=1e-9)
    assert ev["max_violation_m"] > 0.05  # the plan meets the mover: the check is sharp
    assert ev_py["max_violation_m"] == pytest.approx(ev["max_violation_m"], abs=1e-9)
    assert ev_py["cost"] == pytest.approx(ev["cost"], rel=1e-9)
    ip = NMPC(P, s.model_copy(update={"solver": s.solver.model_copy(update={"method": "ipopt"})}),
              FP)  # fmt: skip
    ip.set_obstacles([Obstacle(-3.0, 3.0, 0.3)])
    ip.set_obstacle_forecast(f)
    ip.make_step(np.zeros(3), np.array([1.0, 0.0, 0.0]), mode_gamma(0))
    params = ip.backend._params()  # type: ignore[attr-defined]
    start = 3 + P.n_wheels + 6 * (N + 1) + 2 * P.n_wheels
    M = s.max_obstacles
    np.testing.assert_array_equal(params[start : start + 3 * M * (N + 1)],
                                  ip.backend.buffers.obs[:, :M].ravel())  # fmt: skip
    np.testing.assert_allclose(ip.backend.buffers.obs[:, slot, 2], R)


def test_bad_forecasts_and_moving_obstacles_in_the_map_refused() -> None:
    mpc = NMPC(P, NMPCSettings(horizon=5), FP)
    with pytest.raises(ValueError, match="set_obstacle_forecast"):
        mpc.set_obstacles([Obstacle(1.0, 1.0, 0.2, vx=0.1)])
    with pytest.raises(ValueError, match="N \\+ 1 = 6"):
        mpc.set_obstacle_forecast(forecast_line(7, (1.0, 1.0), (0.0, 0.0)))
    with pytest.raises(ValueError, match="ObstacleForecast"):
        mpc.set_obstacle_forecast(np.zeros((1, 6, 2)))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="centres"):
        ObstacleForecast(np.zeros((1, 6, 3)), np.zeros((1, 6)), np.ones(1))
    with pytest.raises(ValueError, match="finite"):
        ObstacleForecast(np.full((1, 6, 2), np.nan), np.zeros((1, 6)), np.ones(1))


def test_slot_goes_to_the_mover_that_will_be_near() -> None:
    """One slot. A static obstacle 2.6 m ahead, a mover 8 m away now but coming at 3 m/s:
    within the horizon the mover will be closer, so it takes the slot (by where it is now,
    the static one would)."""
    N = 30
    mpc = NMPC(P, NMPCSettings(horizon=N, max_obstacles=1), FP)
    mpc.set_obstacles([Obstacle(0.0, 3.0, 0.2)])
    mpc.set_obstacle_forecast(forecast_line(N, (8.0, 0.0), (-3.0, 0.0)))
    _, info = mpc.make_step(np.zeros(3), np.array([0.5, 0.0, 0.0]), mode_gamma(0))
    assert (info.obstacles_considered, info.obstacles_dropped) == (1, 1)
    b = mpc.backend.buffers
    assert b.obs[0, 0, 0] == 8.0 and b.obs[N, 0, 0] == pytest.approx(8.0 - 3.0 * 3.0)
    # moving away fast: out of reach at every stage, the static one is kept
    mpc.set_obstacle_forecast(forecast_line(N, (5.0, 0.0), (3.0, 0.0)))
    _, info = mpc.make_step(np.zeros(3), np.array([0.5, 0.0, 0.0]), mode_gamma(0))
    assert (info.obstacles_considered, info.obstacles_dropped) == (1, 0)
    assert b.obs[0, 0, :2].tolist() == [0.0, 3.0]


def test_shaping_keeps_each_point_clear_of_the_mover_at_its_time() -> None:
    """A mover crossing the path where the reference gets at 1.5 s, 0.75 m below it now: only
    the reference points whose time meets it move, onto its circle at their own time and
    behind it; shaping around where it is now would move nothing."""
    K = 11
    ref = np.zeros((K, 3))
    ref[:, 0] = np.linspace(0.0, 3.0, K)
    tau = np.arange(K) * 0.3
    c = np.column_stack([1.5 + 0 * tau, 0.5 * (tau - 1.5)])[None]  # (1, K, 2)
    r = np.full((1, K), 0.5)
    sides = np.zeros(1, dtype=np.int8)
    out = shape_around_obstacles(ref, c, r, sides, np.zeros(2), velocities=np.array([[0, 0.5]]))
    d_before = np.hypot(*(ref[:, :2] - c[0]).T)
    d_after = np.hypot(*(out[:, :2] - c[0]).T)
    moved = np.any(out != ref, axis=1)
    assert np.flatnonzero(moved).tolist() == [4, 5, 6]
    np.testing.assert_array_equal(moved, d_before < 0.5)
    np.testing.assert_allclose(d_after[moved], 0.5, atol=1e-12)
    assert sides[0] == -1 and np.all(out[moved, 1] < c[0, moved, 1])  # behind it
    now = shape_around_obstacles(ref, c[:, 0], r[:, 0], np.zeros(1, dtype=np.int8), np.zeros(2))
    assert now is ref  # nothing near where it is now
    # per-point circles that stand still give the static shaping exactly
    at = c[:, 5]
    fixed = shape_around_obstacles(ref, at, r[:, 0], np.zeros(1, dtype=np.int8), np.zeros(2))
    same = shape_around_obstacles(ref, np.repeat(at[:, None], K, 1), r,
                                  np.zeros(1, dtype=np.int8), np.zeros(2))  # fmt: skip
    np.testing.assert_array_equal(same, fixed)


# --------------------------------------------------------------------------- truth checks
def test_plant_samples_the_exact_motion_within_a_period() -> None:
    """The kinematic plant's samples lie on the exact motion (a fault in mid-period
    included), the last one is the pose it returns, and sampling changes nothing."""
    faults = FaultSchedule([Fault(3, 0.25)], n_wheels=3)
    u = np.array([6.0, -4.0, 2.0])
    a = KinematicPlant(P, faults, 0.1, np.random.default_rng(0), wheel_std=0.05)
    b = KinematicPlant(P, faults, 0.1, np.random.default_rng(0), wheel_std=0.05)
    a.path_samples = 4
    for plant in (a, b):
        plant.reset(np.zeros(3))
    for k in range(4):
        qa, qb = a.step(u, 0.1 * k), b.step(u, 0.1 * k)
        np.testing.assert_array_equal(qa, qb)
        np.testing.assert_allclose(a.last_path[:, 0], 0.1 * k + np.array([0.025, 0.05, 0.075, 0.1]))
        np.testing.assert_array_equal(a.last_path[-1, 1:], qa)
    assert b.last_path.size == 0
    exact = KinematicPlant(P, faults, 0.1, np.random.default_rng(0))
    exact.path_samples = 4
    exact.reset(np.zeros(3))
    exact.step(u, 0.0)
    q1 = exact.step(u, 0.1)
    exact.step(u, 0.2)  # wheel 3 locks at 0.25 s, half-way through
    at_onset = step_exact(P, q1, u, 0.05)
    np.testing.assert_allclose(exact.last_path[0, 1:], step_exact(P, q1, u, 0.025), atol=1e-14)
    np.testing.assert_allclose(exact.last_path[1, 1:], at_onset, atol=1e-14)
    np.testing.assert_allclose(exact.last_path[2, 1:],
                               step_exact(P, at_onset, u, 0.025, mode_gamma(3)), atol=1e-14)


def test_monitor_finds_a_contact_between_control_steps() -> None:
    """A mover at 5 m/s crosses a robot at rest within one period: the control steps see a
    clear robot, the samples within the period the contact; it is unavoidable (faster than
    the robot can move away) and the period is counted."""
    o = Obstacle(0.0, -0.5, 0.2, vy=5.0)  # through (0, 0) at t = 0.1 s
    m = Mission("x", P, 0.1, 10, np.zeros(3), np.array([[1.0, 0.0]]), obstacles=(o,),
                footprint_radius=FP)  # fmt: skip
    still = EncounterMonitor(m)
    still.period(0.0, np.zeros(3))
    still.period(0.2, np.zeros(3))
    assert still.clearance.min() > 0 and not still.contacts
    mon = EncounterMonitor(m)
    samples = np.array([[0.0 + 0.02 * i, 0.0, 0.0, 0.0] for i in range(1, 11)])
    mon.period(0.0, np.zeros(3), samples)
    assert mon.clearance[0] == pytest.approx(-0.45)
    (c,) = mon.contacts
    assert c.obstacle == 0 and 0.0 < c.time_s < 0.1
    assert c.closing_speed_mps > escape_speed(P, 0.0, [0.0, -1.0]) and c.unavoidable
    assert mon.unavoidable_periods.tolist() == [True]


def test_escape_speed_cornered() -> None:
    free = escape_speed(P, 0.0, [1.0, 0.0])
    wall = escape_speed(P, 0.0, [1.0, 0.0], blocked=[[-1.0, 0.0]])
    side = escape_speed(P, 0.0, [1.0, 0.0], blocked=[[0.0, 1.0]])
    assert wall == pytest.approx(0.0, abs=1e-12) and 0.0 < side <= free
    along_y = escape_speed(P, 0.0, [0.0, 1.0])
    locked = escape_speed(P, 0.0, [0.0, 1.0], gamma=mode_gamma(1))  # wheel 1 drives along y
    assert 0.0 < locked < along_y


# --------------------------------------------------------------------------- closed loop
#: ``paper-obstacles`` (fault-aware) and ``narrow-passage`` (oracle), seed 0, recorded on the
#: code just before moving obstacles existed (with the calibration-aware detector): metrics.json
#: without the timings, and sums of the true poses and of |omega_cmd| over the run. Bit identity
#: is a property of one machine (numpy's and the compiler's vector kernels differ in the last bit
#: between CPUs), so the run is repeated bit for bit here and compared with the record to 1e-9.
STATIC_REFERENCE = {
    ("paper-obstacles", "fault-aware"): {
        "min_clearance_m": 0.15740647439780797, "tracking_rmse_m": 0.3592817155197803,
        "time_to_goal_s": 38.400000000000006, "steps": 384,
        "q_true_sum": 1882.055518803441, "omega_abs_sum": 4956.501510842399,
    },
    ("narrow-passage", "oracle"): {
        "min_clearance_m": 0.11647509841907089, "tracking_rmse_m": 0.00867807839329144,
        "time_to_goal_s": 21.1, "steps": 211,
        "q_true_sum": 567.6258395693696, "omega_abs_sum": 2194.030211726364,
    },
}  # fmt: skip


def _digest(res: Any) -> str:
    h = hashlib.sha256()
    for a in (res.q_true, res.q_est, res.omega_cmd, res.predicted, res.clearance):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("key", list(STATIC_REFERENCE))
def test_static_scenario_is_unchanged(sim: Simulator, key: tuple[str, str]) -> None:
    """Passive missions (``navigator.probing: off``: probing where the plan is blind changes the
    commands by design, tests/test_mission_probe.py)."""
    ref = STATIC_REFERENCE[key]
    data = load_scenario(key[0]).model_dump(mode="json")
    data["navigator"] = {**(data.get("navigator") or {}), "probing": "off"}
    sc = scenario_from_dict(data)
    res = sim.run(sc, controller=key[1], seed=0, bound=True)
    again = sim.run(sc, controller=key[1], seed=0, bound=True)
    assert _digest(res) == _digest(again)  # bit for bit on this machine
    m = without_timings(res.metrics)
    close = partial(pytest.approx, rel=1e-9, abs=1e-12)
    assert m["min_clearance_m"] == close(ref["min_clearance_m"])
    assert m["tracking_rmse_m"] == close(ref["tracking_rmse_m"])
    assert m["time_to_goal_s"] == close(ref["time_to_goal_s"])
    assert float(np.sum(res.q_true)) == close(ref["q_true_sum"])
    assert float(np.sum(np.abs(res.omega_cmd))) == close(ref["omega_abs_sum"])
    assert m["solver"]["steps"] == ref["steps"]
    assert m["collisions_unavoidable"] == 0 and m["encounters"]["moving_obstacles"] == 0
    assert res.obstacle_forecast.shape[1:] == (0, 0, 2) and res.contacts == []


def test_crossing_with_a_fault_completes_without_collision(sim: Simulator) -> None:
    """``crossing-fault``: wheel 3 locks 2.5 s before a person crosses; the robot, slowed and
    non-holonomic, still keeps clear of the person's true position at every sample within
    every period, and the forecast it planned with is logged."""
    res = sim.run("crossing-fault", controller="fault-aware")
    m = res.metrics
    assert m.status == "completed" and m.collisions == 0 and not res.contacts
    assert m.detection.detected and m.detection.wheel == 3
    person = res.moving_obstacles[0]
    step_clear = clearance_at(res.q_true, res.t, [person], FP)[:, 0]
    assert m.min_clearance_m > 0.05
    assert m.min_clearance_m <= step_clear.min()  # the samples within periods are checked
    assert m.encounters.min_clearance_moving_m == m.min_clearance_m
    assert m.encounters.moving_obstacles == 1
    fc = res.obstacle_forecast
    assert fc.shape == (res.n_steps, 1, 31, 2)
    est = fc[:, 0, 0]
    truth = person.positions(res.t)
    assert np.abs(est[20:] - truth[20:]).max() < 0.1  # the tracker follows the person
    df = res.to_pandas()
    assert {"obstacle0_x", "obstacle0_y_est"} <= set(df.columns)


def test_reactive_baseline_is_measurably_worse_on_a_designed_crossing(sim: Simulator) -> None:
    """The same crossing with a locked wheel, the same noise: with the prediction the robot
    passes with about 0.1 m to spare; using only where the person is now, it touches her."""
    d = load_scenario("crossing-fault").model_dump(mode="json")
    out = {}
    for pred in ("constant-velocity", "none"):
        d["controller"]["obstacle_prediction"] = pred
        out[pred] = sim.run(scenario_from_dict(d), controller="fault-aware").metrics
    cv, rx = out["constant-velocity"], out["none"]
    assert cv.collisions == 0 and rx.collisions > 0
    assert rx.collisions_unavoidable == 0  # the planner's failure, not physics
    assert cv.min_clearance_m - rx.min_clearance_m > 0.08


def test_unavoidable_contact_classified(sim: Simulator) -> None:
    """A robot in a pocket of static obstacles, a mover slower than itself coming in: the
    contact is unavoidable (it cannot back away); counted, and reported as such."""
    pocket = [{"x": -0.75, "y": 0.0, "radius": 0.4}, {"x": -0.25, "y": 0.78, "radius": 0.4},
              {"x": -0.25, "y": -0.78, "radius": 0.4}]  # fmt: skip
    sc = scenario_from_dict(mission_dict(
        waypoints=[[4.0, 0.0]], duration=4.0,
        obstacles=[*pocket, {"x": 1.0, "y": 0.0, "radius": 0.35, "vx": -0.4, "vy": 0.0}]))
    res = sim.run(sc, controller="fault-aware")
    m = res.metrics
    assert m.status == "collision" and m.collisions > 0
    assert m.collisions_unavoidable == m.collisions
    assert m.encounters.contacts == m.encounters.contacts_unavoidable >= 1
    c = res.contacts[0]
    assert c.obstacle == 3 and c.closing_speed_mps < 0.41 and c.unavoidable


def test_obstacle_noise_has_its_own_stream(sim: Simulator) -> None:
    """A scripted controller (no planner): with or without a distant mover, the plant and
    the pose sensor draw the same noise."""

    class Scripted:
        name = "scripted"
        hypotheses = ()
        detector = None
        scores_detection = False
        waypoints_reached = 0

        def reset(self, mission: Mission, z0: Any) -> None:
            self.z: list[Any] = []

        def step(self, t: float, z: Any, plan: bool = True) -> ControlStep:
            self.z.append(None if z is None else np.array(z))
            return ControlStep(u=np.array([2.0, -1.0, 0.5]), status="scripted", solve_ms=0.0,
                               x_hat=np.zeros(3), gamma=np.ones(3),
                               probabilities=np.zeros(0))  # fmt: skip

    runs = []
    for obstacles in ([], [{"x": 50.0, "y": 50.0, "radius": 0.3, "vx": 0.1, "vy": 0.0}]):
        ctrl = Scripted()
        res = sim.run(scenario_from_dict(mission_dict(obstacles=obstacles)), controller=ctrl)
        runs.append((res.q_true, np.array(ctrl.z)))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
