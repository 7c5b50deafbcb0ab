"""MuJoCo plant: model, pose against the kinematics, faults in physics, determinism (the
validation study is ``benchmarks/mujoco_validation.py``, tested in test_mujoco_validation.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from omnifault.model import (  # noqa: E402
    Fault,
    FaultSchedule,
    RobotParams,
    body_twist,
    inverse_kinematics,
    step_exact,
)
from omnifault.sim.mujoco_plant import MujocoPlant, MujocoSettings, build_mjcf  # noqa: E402

P = RobotParams()


def twist_command(params: RobotParams, xi) -> np.ndarray:
    """Wheel speeds [rad/s] of the body twist ``xi = [vx, vy, w]``."""
    return np.asarray(inverse_kinematics(params, 0.0, np.asarray(xi, dtype=float)), dtype=float)


MIXED = twist_command(P, (-0.2, 0.3, -1.5))  # every wheel turns


def _run(faults=(), omega=MIXED, seconds=2.0, dt=0.01, params=P, **kw):
    plant = MujocoPlant(params, FaultSchedule(faults, n_wheels=params.n_wheels), dt, **kw)
    plant.reset(np.zeros(3))
    n = int(round(seconds / dt))
    qs, ws, xis = [], [], []
    for k in range(n):
        qs.append(plant.step(omega, k * dt))
        ws.append(plant.last_omega_actual.copy())
        xis.append(plant.body_velocity())
    tail = slice(n - int(round(0.5 / dt)), n)
    return {
        "plant": plant,
        "q": np.array(qs),
        "omega": np.array(ws),
        "xi_ss": np.mean(xis[tail], axis=0),
        "omega_ss": np.mean(ws[tail], axis=0),
    }


def _rel(a, b, params=P):
    w = np.array([1.0, 1.0, params.body_radius])
    return float(np.linalg.norm(w * (np.asarray(a) - b)) / np.linalg.norm(w * np.asarray(b)))


def test_model_builds_headless_with_oriented_omni_contacts():
    plant = MujocoPlant(P, FaultSchedule(), 0.1)
    m, d = plant.model, plant.data
    assert (m.nu, m.njnt, m.npair) == (3, 4, 3)  # 3 motors, free joint + 3 hinges, 3 pairs
    assert plant.substeps == 40 and math.isclose(m.opt.timestep, 0.0025)
    assert d.ncon == 6  # two (nearly coincident) contacts per capsule wheel
    for k in range(d.ncon):
        c = d.contact[k]
        assert m.geom(c.geom[0]).name == "floor"
        i = int(m.geom(c.geom[1]).name.removeprefix("wheel"))
        th = P.wheel_angles[i]
        frame = c.frame.reshape(3, 3)
        # normal up, first tangent along the axle -> friction[0] is the roller (lateral) one
        assert np.allclose(frame[0], [0, 0, 1], atol=1e-9)
        assert abs(abs(frame[1] @ [math.cos(th), math.sin(th), 0.0]) - 1.0) < 1e-9
        assert np.allclose(c.friction[:2], [0.01, 1.0])
        # contact at distance L from the centre, under the wheel
        assert math.isclose(math.hypot(*c.pos[:2]), P.body_radius, abs_tol=2e-4)
    # at rest on the floor, level
    assert abs(d.qpos[2] - P.wheel_radius) < 1e-3
    assert np.allclose(plant.pose, [0, 0, 0], atol=1e-9)


def test_pose_follows_exact_kinematics_four_wheels():
    p4 = RobotParams.regular(4)
    omega = twist_command(p4, (0.3, -0.2, 0.8))
    run = _run(omega=omega, seconds=3.0, dt=0.1, params=p4)
    q_kin = np.zeros(3)
    for _ in range(30):
        q_kin = step_exact(p4, q_kin, omega, 0.1)
    travelled = 3.0 * math.hypot(0.3, -0.2)
    assert np.linalg.norm(run["q"][-1, :2] - q_kin[:2]) < 0.05 * travelled
    assert abs(run["q"][-1, 2] - q_kin[2]) < 0.05 * abs(q_kin[2])


def test_phi_is_continuous_beyond_pi():
    run = _run(omega=twist_command(P, (0.0, 0.0, 3.0)), seconds=4.0, dt=0.1)
    phi = run["q"][:, 2]
    assert phi[-1] > 3 * math.pi  # ~12 rad: not wrapped
    assert np.all(np.diff(phi) > 0)


def test_locked_wheel_holds_and_body_obeys_v3_zero():
    run = _run([Fault(wheel=3, kind="locked")])
    xi = run["xi_ss"]
    # the brake is a stiff constraint: the wheel creeps by well under a milliradian per step
    assert np.max(np.abs(run["omega"][:, 2])) < 0.01 * abs(MIXED[2])
    assert abs(run["omega_ss"][2]) < 1e-3
    rim = P.S_body @ xi
    body_scale = np.max(np.abs(P.S_body @ np.asarray(body_twist(P, MIXED))))
    assert abs(rim[2]) < 0.01 * body_scale  # wheel 3 rim speed ~0: v_3 = 0
    locked_model = np.asarray(body_twist(P, MIXED, gamma=np.array([1.0, 1.0, 0.0])))
    assert _rel(xi, locked_model) < 0.05
    # and this is not the healthy motion
    assert _rel(xi, np.asarray(body_twist(P, MIXED))) > 0.2


def test_free_wheel_spins_and_motion_differs_from_locked():
    free = _run([Fault(wheel=3, kind="free")])
    locked = _run([Fault(wheel=3, kind="locked")])
    # the dead wheel is turned by the floor: its rim follows the body, v_3 = r * omega_3
    w3 = free["omega_ss"][2]
    assert abs(w3) > 1.0
    rim = P.S_body @ free["xi_ss"]
    assert abs(rim[2] - P.wheel_radius * w3) < 0.02 * abs(rim[2])
    # the healthy wheels still impose their rim speeds
    assert np.allclose(rim[:2], P.wheel_radius * free["omega_ss"][:2], rtol=0.03, atol=2e-3)
    locked_model = np.asarray(body_twist(P, MIXED, gamma=np.array([1.0, 1.0, 0.0])))
    assert _rel(free["xi_ss"], locked_model) > 0.2
    assert np.linalg.norm(free["q"][-1, :2] - locked["q"][-1, :2]) > 0.05


def test_partial_and_stuck_faults():
    part = _run([Fault(wheel=3, kind="partial", gamma=0.5)])
    assert math.isclose(part["omega_ss"][2], 0.5 * MIXED[2], rel_tol=0.03)
    model = np.asarray(body_twist(P, MIXED, gamma=np.array([1.0, 1.0, 0.5])))
    assert _rel(part["xi_ss"], model) < 0.05
    stuck = _run([Fault(wheel=3, kind="stuck", value=4.0)])
    assert math.isclose(stuck["omega_ss"][2], 4.0, rel_tol=0.02)
    model = np.asarray(
        body_twist(P, MIXED, gamma=np.array([1.0, 1.0, 0.0]), offset=np.array([0.0, 0.0, 4.0]))
    )
    assert _rel(stuck["xi_ss"], model) < 0.05


def test_fault_onset_and_reset_release_the_brake():
    run = _run([Fault(wheel=3, time=1.0, kind="locked")], seconds=2.0, dt=0.1)
    w3 = run["omega"][:, 2]
    assert abs(w3[8]) > 0.5 * abs(MIXED[2])  # healthy before the onset
    assert np.all(np.abs(w3[10:]) < 1e-3 * abs(MIXED[2]))  # held from the onset step
    plant = run["plant"]
    plant.reset(np.array([1.0, -1.0, 0.5]))
    assert np.allclose(plant.pose, [1.0, -1.0, 0.5])
    plant.step(MIXED, 0.0)  # before the onset again: the brake is released
    assert abs(plant.last_omega_actual[2]) > 0.2 * abs(MIXED[2])


def test_same_seed_same_trajectory_and_noise_matters():
    def traj(seed):
        plant = MujocoPlant(P, FaultSchedule([Fault(wheel=2, time=0.5)]), 0.1,
                            rng=np.random.default_rng(seed), wheel_std=0.3)
        plant.reset(np.array([0.5, 0.5, 0.1]))
        return np.array([plant.step(MIXED, 0.1 * k) for k in range(15)])

    a, b, c = traj(7), traj(7), traj(8)
    assert np.array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1e-4


def test_commands_are_clipped_like_the_kinematic_plant():
    run = _run(omega=np.array([100.0, -100.0, 0.0]), seconds=1.5, dt=0.1)
    assert np.max(np.abs(run["omega"][-1])) < P.max_wheel_speed * 1.01


def test_settings_from_scenario_dict_and_bad_settings_refused():
    s = MujocoSettings.model_validate({"timestep": 0.001, "noslip_iterations": 5})
    assert s.timestep == 0.001 and s.noslip_iterations == 5
    with pytest.raises(ValueError, match="kv"):
        MujocoSettings(kv=-1.0)
    with pytest.raises(ValueError, match="wheel_massss"):
        MujocoSettings.model_validate({"wheel_massss": 1.0})
    with pytest.raises(ValueError, match="friction_lateral"):
        MujocoSettings(friction_lateral=2.0)
    with pytest.raises(ValueError, match="cone"):
        MujocoSettings(cone="round")
    with pytest.raises(ValueError, match="timestep"):
        MujocoSettings(timestep=0.05)
    with pytest.raises(ValueError, match="solimp"):
        MujocoSettings(solimp=(0.9, 1.5, 0.001, 0.5, 2.0))
    with pytest.raises(ValueError, match="solref timeconst"):
        MujocoPlant(P, FaultSchedule(), 0.1, MujocoSettings(timestep=0.02, solref=(0.02, 1.0)))
    with pytest.raises(ValueError, match="dt"):
        MujocoPlant(P, FaultSchedule(), 0.0)
    with pytest.raises(ValueError, match="rng"):
        MujocoPlant(P, FaultSchedule(), 0.1, wheel_std=0.1)
    with pytest.raises(ValueError, match="4 wheels"):
        MujocoPlant(P, FaultSchedule(n_wheels=4), 0.1)
    plant = MujocoPlant(P, FaultSchedule(), 0.1)
    with pytest.raises(ValueError, match="omega_cmd"):
        plant.step(np.array([1.0, 2.0]), 0.0)
    with pytest.raises(ValueError, match="omega_cmd"):
        plant.step(np.array([1.0, np.nan, 0.0]), 0.0)
    with pytest.raises(ValueError, match="q0"):
        plant.reset(np.array([0.0, np.inf, 0.0]))


def test_per_wheel_radii_and_the_motor_acceleration_limit() -> None:
    """Each wheel built with its own radius (axles at their heights) and the servo reference
    ramped at the acceleration limit."""
    from omnifault.model import body_twist

    p = RobotParams()
    radii = [0.052, 0.0485, 0.051]
    plant = MujocoPlant(p, FaultSchedule([], 3), 0.1, wheel_radii=radii, max_wheel_accel=20.0)
    xml = build_mjcf(p, MujocoSettings(), plant.dt / plant.substeps, radii)
    for r in radii:
        assert f"{r!r}" in xml
    plant.reset(np.zeros(3))
    u = np.array([8.0, -8.0, 0.0])
    speeds = []
    for k in range(20):
        plant.step(u, k * 0.1)
        speeds.append(plant.last_omega_actual.copy())
    du = np.abs(np.diff(np.vstack([np.zeros(3), speeds]), axis=0))
    assert du.max() <= 20.0 * 0.1 + 0.15  # the ramp (and the servo's small lag behind it)
    assert np.allclose(speeds[-1], u, atol=0.3)
    # the base moves with the true radii (each wheel's rim speed r_i omega_i)
    v_true = body_twist(p.scaled(1.0, 1.0), np.asarray(radii) / p.wheel_radius * u)
    v = plant.body_velocity()
    assert np.hypot(*(v[:2] - v_true[:2])) < 0.05 * np.hypot(*v_true[:2])
    with pytest.raises(ValueError, match="wheel_radii"):
        build_mjcf(p, MujocoSettings(), 0.0025, [0.05, 0.05])
    with pytest.raises(ValueError, match="max_wheel_accel"):
        MujocoPlant(p, FaultSchedule([], 3), 0.1, max_wheel_accel=-1.0)
