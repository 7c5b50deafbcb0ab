"""The runtime Navigator driven like a robot drives it: irregular sample times, lost and late
poses, a compute deadline, a watchdog stop, a locked wheel."""

from __future__ import annotations

import numpy as np
import pytest

from omnifault.config import NavigatorSettings, load_scenario, with_overrides
from omnifault.model import Fault, FaultSchedule, Obstacle
from omnifault.runtime import Navigator
from omnifault.sim import KinematicPlant, PoseSensor


class FakeRobot:
    """The simulator's plant and pose sensor, stepped by elapsed time."""

    def __init__(self, nav: Navigator, faults: list[Fault], seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.params = nav.params
        self.faults = FaultSchedule(faults, nav.params.n_wheels)
        self.rng = rng
        self.q = np.zeros(3)
        self.sensor = PoseSensor([0.01, 0.01, 0.01], rng)

    def drive(self, u: np.ndarray, t: float, h: float) -> None:
        plant = KinematicPlant(self.params, self.faults, h, self.rng, wheel_std=0.05)
        plant.reset(self.q)
        self.q = plant.step(u, t)

    def pose(self) -> np.ndarray | None:
        return self.sensor.measure(self.q)


def _navigator(**kw) -> Navigator:
    sc = with_overrides(load_scenario("paper"), no_fault=True)
    return Navigator.from_scenario(sc, **kw)


def _run(nav: Navigator, robot: FakeRobot, times: np.ndarray, drop=lambda k: False,
         deadline=lambda k: None):  # fmt: skip
    cmds = []
    u = np.zeros(robot.params.n_wheels)
    for k, t in enumerate(times):
        if k:
            robot.drive(u, times[k - 1], t - times[k - 1])
        z = None if drop(k) else robot.pose()
        cmd = nav.step(float(t), z, deadline_s=deadline(k))
        cmds.append(cmd)
        u = cmd.wheel_speeds
        if cmd.done or cmd.status == "uncontrollable":
            break
    return cmds


def test_a_locked_wheel_on_a_fake_robot_with_irregular_times_and_lost_poses() -> None:
    nav = _navigator()
    robot = FakeRobot(nav, [Fault(wheel=3, time=10.0)])
    rng = np.random.default_rng(4)
    times = np.cumsum(np.concatenate([[0.0], rng.uniform(0.08, 0.12, 700)]))
    cmds = _run(nav, robot, times, drop=lambda k: k % 17 == 5)
    assert cmds[-1].done, [c.status for c in cmds[-5:]]
    decided = [c for c in cmds if c.decision is not None]
    assert decided and decided[0].decision.wheel == 3
    assert decided[0].decision.time_s >= 10.0 - 1e-9
    assert decided[0].status == "degraded"
    assert all(np.all(np.isfinite(c.wheel_speeds)) for c in cmds)


def test_a_compute_deadline_miss_sends_the_shifted_previous_plan() -> None:
    nav = _navigator()
    robot = FakeRobot(nav, [])
    times = np.arange(40) * 0.1
    cmds = _run(nav, robot, times, deadline=lambda k: 1e-9 if k == 20 else None)
    assert [k for k, c in enumerate(cmds) if c.deadline_missed] == [20]
    st = nav.state()
    assert st.deadline_misses == 1


def test_the_watchdog_ramps_to_a_stop_and_resumes() -> None:
    nav = _navigator(settings=NavigatorSettings(watchdog_s=0.35, stop_decel=20.0))
    robot = FakeRobot(nav, [])
    times = np.arange(80) * 0.1
    cmds = _run(nav, robot, times, drop=lambda k: 30 <= k < 50)
    statuses = [c.status for c in cmds]
    # the last pose at 2.9 s: more than 0.35 s without one from the 4th lost sample (3.3 s) on,
    # back to ok with the next pose
    assert statuses[32] == "ok" and statuses[33] == "stopped"
    assert set(statuses[33:50]) == {"stopped"} and statuses[50] == "ok"
    speeds = np.array([np.abs(c.wheel_speeds).max() for c in cmds[32:50]])
    assert np.all(np.diff(speeds) <= 1e-12)  # ramping down
    assert np.all(speeds[0] - speeds[1:4] <= 20.0 * 0.1 * np.arange(1, 4) + 1e-9)
    assert speeds[-1] == 0.0
    assert nav.state().watchdog_stops == 1


def test_time_must_not_go_back_and_obstacles_and_goals_change_between_steps() -> None:
    nav = _navigator()
    nav.step(0.0, np.zeros(3))
    with pytest.raises(ValueError, match="must not go back"):
        nav.step(-0.1, np.zeros(3))
    nav.set_obstacles([Obstacle(0.6, 0.0, 0.1)])
    assert nav.planner.obstacles == [Obstacle(0.6, 0.0, 0.1)]  # type: ignore[attr-defined]
    nav.set_goal([[0.0, 1.0]])
    assert nav.reference.n_waypoints == 1
    with pytest.raises(ValueError, match="obstacles\\[0\\]"):
        nav.set_obstacles([(1.0, 2.0, 0.3)])  # type: ignore[list-item]


def test_the_detector_predicts_over_the_real_elapsed_time() -> None:
    """Intervals of 0.05 and 0.15 s in turn: told the real interval the detector tracks the robot
    and decides nothing; assuming 0.1 s it is off by the speed times 0.05 s every other step."""
    from omnifault.estimation import FaultDetector
    from omnifault.model import RobotParams, step_exact

    p = RobotParams()
    u = np.array([6.0, -6.0, 0.0])  # about 0.35 m/s sideways
    rng = np.random.default_rng(2)
    told, assumed = FaultDetector(p, 0.1), FaultDetector(p, 0.1)
    for det in (told, assumed):
        det.reset(np.zeros(3))
    q = np.zeros(3)
    err_told, err_assumed = [], []
    for k in range(200):
        h = 0.05 if k % 2 else 0.15
        q = step_exact(p, q, u, h)
        z = q + rng.normal(0.0, 0.01, 3)
        a = told.step(u, z, dt=h)
        b = assumed.step(u, z)
        err_told.append(np.hypot(*(a.x_hat[:2] - q[:2])))
        err_assumed.append(np.hypot(*(b.x_hat[:2] - q[:2])))
    assert not told.decisions and np.median(err_told) < 0.01
    assert np.median(err_assumed) > 1.5 * np.median(err_told)
    assert told.information_bound_s(1, 5.0) is None  # the bound assumes the nominal interval
