"""MuJoCo plant on four wheels: omni4-x, omni4-plus, mecanum4 and wheel lists (capsule model;
explicit rollers for omni wheels only)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from omnifault.config import ScenarioError, scenario_from_dict  # noqa: E402
from omnifault.model import (  # noqa: E402
    Fault,
    FaultSchedule,
    RobotParams,
    Wheel,
    body_twist,
    fault_twist_map,
    inverse_kinematics,
)
from omnifault.sim import Simulator  # noqa: E402
from omnifault.sim.mujoco_plant import (  # noqa: E402
    MujocoPlant,
    MujocoSettings,
    build_mjcf,
    wheel_mounts,
)

MECANUM = RobotParams.preset("mecanum4")
OMNI4X = RobotParams.preset("omni4-x")

# Open-loop tolerances. Measured at 0.5 m/s and 2 rad/s from rest (benchmarks/
# mujoco_validation.py --preset mecanum4 / omni4-x): speed 0.32-0.42 % short of the kinematics
# (servo droop under the rollers' friction plus 0.1 % slip), direction 0.00 deg. 1.5 % and
# 0.5 deg leave over three times the worst speed figure and room for another MuJoCo build.
SPEED_TOL_PCT = 1.5
DIRECTION_TOL_DEG = 0.5


def _omega(params: RobotParams, xi) -> np.ndarray:
    return np.asarray(inverse_kinematics(params, 0.0, np.asarray(xi, dtype=float)), dtype=float)


def _steady(params, omega, faults=(), seconds=1.5, dt=0.05, **kw):
    """Mean body twist and wheel speeds over the last 0.3 s of a constant command from rest."""
    plant = MujocoPlant(params, FaultSchedule(faults, n_wheels=params.n_wheels), dt, **kw)
    xis, ws = [], []
    n = int(round(seconds / dt))
    for k in range(n):
        plant.step(omega, k * dt)
        xis.append(plant.body_velocity())
        ws.append(plant.last_omega_actual.copy())
    tail = int(round(0.3 / dt))
    return np.mean(xis[-tail:], axis=0), np.mean(ws[-tail:], axis=0), plant


def _rim(params: RobotParams, xi) -> np.ndarray:
    """Twist in rim-speed units [vx, vy, L w] [m/s]."""
    return np.asarray(xi, dtype=float) * [1.0, 1.0, params.body_radius]


def _rel(params, a, b) -> float:
    return float(np.linalg.norm(_rim(params, a) - _rim(params, b))
                 / np.linalg.norm(_rim(params, b)))


@pytest.mark.parametrize("params", [MECANUM, OMNI4X], ids=["mecanum4", "omni4-x"])
@pytest.mark.parametrize("xi", [(0.5, 0.0, 0.0), (0.0, 0.5, 0.0), (0.0, 0.0, 2.0)],
                         ids=["x", "y", "spin"])
def test_pure_motions_follow_the_kinematics(params, xi):
    omega = _omega(params, xi)
    xi_ss, w_ss, _ = _steady(params, omega)
    u, v = _rim(params, xi_ss), _rim(params, xi)
    speed_err = 100.0 * abs(np.linalg.norm(u) / np.linalg.norm(v) - 1.0)
    direction = math.degrees(math.acos(min(1.0, u @ v / (np.linalg.norm(u) * np.linalg.norm(v)))))
    assert speed_err < SPEED_TOL_PCT, (xi_ss, speed_err)
    assert direction < DIRECTION_TOL_DEG, (xi_ss, direction)
    # the plant reports wheel speeds, not its internal joint speeds (gear 1 / sin alpha)
    assert np.allclose(w_ss, omega, rtol=0.01, atol=0.02)


def test_mecanum_capsule_is_free_across_the_roller_axis():
    plant = MujocoPlant(MECANUM, FaultSchedule(n_wheels=4), 0.1)
    m, d = plant.model, plant.data
    assert (m.nu, m.npair) == (4, 4)
    assert np.allclose(m.actuator_gear[:, 0], math.sqrt(2.0))
    for k in range(d.ncon):
        c = d.contact[k]
        i = int(m.geom(c.geom[1]).name.removeprefix("wheel"))
        w = MECANUM.wheels[i]
        n_axis = np.array([math.sin(w.drive_angle + w.roller_angle),
                           -math.cos(w.drive_angle + w.roller_angle), 0.0])
        frame = c.frame.reshape(3, 3)
        # the low-friction first tangent lies across the roller axis, the grip along it
        assert abs(frame[1] @ n_axis) < 1e-9
        assert abs(abs(frame[2] @ n_axis) - 1.0) < 1e-9
        assert np.allclose(c.friction[:2], [0.01, 1.0])
        assert math.isclose(c.pos[0], w.x, abs_tol=2e-4)
        assert math.isclose(c.pos[1], w.y, abs_tol=2e-4)


def test_wheel_mounts_of_the_radial_form_are_the_omni_axles():
    for mount, th in zip(wheel_mounts(RobotParams()), RobotParams().wheel_angles, strict=True):
        assert mount.gear == 1.0
        assert np.allclose(mount.hinge_axis, [-math.cos(th), -math.sin(th), 0.0])
    # a mecanum wheel: hinge z x n, joint turning at omega sin(45 deg)
    fl = wheel_mounts(MECANUM)[0]
    assert np.allclose(fl.hinge_axis, [math.sqrt(0.5), math.sqrt(0.5), 0.0])
    assert math.isclose(fl.gear, math.sqrt(2.0))


@pytest.mark.parametrize(
    "params, worst_pct", [(MECANUM, 15.0), (OMNI4X, 10.0)], ids=["mecanum4", "omni4-x"]
)
def test_locked_wheel_slows_and_deflects_towards_its_constraint(params, worst_pct):
    """Forward 0.3 m/s with wheel 1 locked: measured 9 % (mecanum4) and 4 % (omni4-x) from the
    locked-constraint model (the three servos and the braked wheel's friction share the
    mismatch, so the braked wheel skids a little), 46 % and 51 % from the healthy motion."""
    omega = _omega(params, (0.3, 0.0, 0.0))
    xi_ss, w_ss, _ = _steady(params, omega, [Fault(wheel=1, kind="locked")])
    model = fault_twist_map(params, locked=(1,)) @ omega
    assert abs(w_ss[0]) < 1e-3
    assert xi_ss[0] < 0.75 * 0.3  # slows
    assert np.sign(xi_ss[1]) == np.sign(model[1]) and abs(xi_ss[1]) > 0.5 * abs(model[1])
    assert np.sign(xi_ss[2]) == np.sign(model[2]) and abs(xi_ss[2]) > 0.5 * abs(model[2])
    assert _rel(params, xi_ss, model) < worst_pct / 100.0
    assert _rel(params, xi_ss, np.asarray(body_twist(params, omega))) > 0.35
    # the braked wheel's contact runs far slower along its rolling direction than healthy
    assert abs(params.J[0] @ xi_ss) < 0.3 * abs(omega[0])


def test_free_stuck_and_partial_on_mecanum():
    omega = _omega(MECANUM, (0.3, 0.0, 0.0))
    free, w_free, _ = _steady(MECANUM, omega, [Fault(wheel=2, kind="free")])
    # three wheels still fix the twist; the dead wheel is dragged round at its rolling speed
    assert _rel(MECANUM, free, fault_twist_map(MECANUM, free=(2,)) @ omega) < 0.02
    assert w_free[1] == pytest.approx(omega[1], rel=0.05)
    _, w_stuck, _ = _steady(MECANUM, omega, [Fault(wheel=2, kind="stuck", value=-3.0)])
    assert w_stuck[1] == pytest.approx(-3.0, rel=0.25)  # its servo fights the other three
    _, w_part, _ = _steady(MECANUM, omega, [Fault(wheel=2, kind="partial", gamma=0.5)])
    assert 0.5 * omega[1] < w_part[1] < omega[1]


def test_wheel_list_with_unequal_radii_builds_both_wheel_models():
    # omni wheels at different distances from the centre, one of them larger
    wheels = (Wheel(0.25, 0.0, math.pi / 2), Wheel(0.0, 0.18, math.pi),
              Wheel(-0.22, 0.0, -math.pi / 2, radius=0.06), Wheel(0.0, -0.18, 0.0))
    params = RobotParams.from_wheels(wheels)
    xi = (0.2, -0.1, 0.8)
    xi_ss, _, _ = _steady(params, _omega(params, xi))
    assert _rel(params, xi_ss, xi) < 0.03
    rollers = MujocoSettings(wheel_model="rollers")
    xi_r, _, plant = _steady(params, _omega(params, xi), settings=rollers, seconds=1.0)
    assert plant.roller_speeds().shape == (4, rollers.roller_count)
    assert _rel(params, xi_r, xi) < 0.05


def test_rollers_refuse_mecanum_wheels_by_name():
    with pytest.raises(ValueError, match="wheel_model = rollers .* wheel 1 has a 45 deg"):
        build_mjcf(MECANUM, MujocoSettings(wheel_model="rollers"), 0.0025)
    base = {"name": "m", "robot": {"preset": "mecanum4"}, "waypoints": [[1, 0]], "duration": 5.0}
    sc = scenario_from_dict({**base, "plant": {"type": "mujoco"}})
    assert sc.plant.type == "mujoco" and sc.robot_params().wheels is not None
    with pytest.raises(ScenarioError, match=r"plant.mujoco.wheel_model .* 45 deg"):
        scenario_from_dict({**base, "plant": {"type": "mujoco",
                                              "mujoco": {"wheel_model": "rollers"}}})
    omni = scenario_from_dict({**base, "robot": {"preset": "omni4-plus"}, "plant": {
        "type": "mujoco", "mujoco": {"wheel_model": "rollers"}}})
    assert omni.robot.n_wheels == 4


def test_short_mecanum_mission_completes_on_mujoco():
    sc = {"name": "mecanum-short", "robot": {"preset": "mecanum4"}, "dt": 0.1, "duration": 8.0,
          "start": [0.0, 0.0, 0.0], "waypoints": [[0.8, 0.0], [0.8, 0.6]], "obstacles": [],
          "faults": []}
    sim = Simulator()
    mj = sim.run({**sc, "plant": {"type": "mujoco"}}, seed=0).metrics
    kin = sim.run({**sc, "plant": "kinematic"}, seed=0).metrics
    # measured: both 4.7 s to the goal, tracking RMSE 11 mm on either plant
    assert mj.completed and mj.waypoints_reached == 2 and mj.collisions == 0
    assert mj.time_to_goal_s == pytest.approx(kin.time_to_goal_s, abs=0.5)
    assert mj.tracking_rmse_m < 0.05


def test_radial_form_and_its_wheel_list_build_the_same_base():
    """The radial form and its wheel list written out build the same physics (floats of the
    written-out wheels may differ in the last digit, so compare the compiled geometry)."""
    import mujoco

    radial = RobotParams()
    listed = RobotParams.from_wheels(radial.as_wheels())
    s = MujocoSettings()
    a = mujoco.MjModel.from_xml_string(build_mjcf(radial, s, 0.0025))
    b = mujoco.MjModel.from_xml_string(build_mjcf(listed, s, 0.0025))
    assert np.allclose(a.body_pos, b.body_pos, atol=1e-12)
    assert np.allclose(a.body_quat, b.body_quat, atol=1e-12)
    assert np.array_equal(a.actuator_gear, b.actuator_gear)
