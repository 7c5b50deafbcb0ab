"""MuJoCo plant with explicit passive rollers (``wheel_model: rollers``), and the capsule default
left as it was."""

from __future__ import annotations

import hashlib
import math
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

import mujoco  # noqa: E402
from conftest import BENCHMARKS  # noqa: E402

sys.path.insert(0, str(BENCHMARKS))  # the validation study is a benchmark script
from mujoco_validation import steady_state_row, twist_command, validate_mujoco  # noqa: E402

from omnifault.config import ScenarioError, load_scenario, scenario_from_dict  # noqa: E402
from omnifault.model import Fault, FaultSchedule, RobotParams, body_twist  # noqa: E402
from omnifault.sim.mujoco_plant import MujocoPlant, MujocoSettings, build_mjcf  # noqa: E402

P = RobotParams()
ROLLERS = MujocoSettings(wheel_model="rollers")
MIXED = twist_command(P, (-0.2, 0.3, -1.5))


def _rel(a, b, params=P):
    w = np.array([1.0, 1.0, params.body_radius])
    return float(np.linalg.norm(w * (np.asarray(a) - b)) / np.linalg.norm(w * np.asarray(b)))


def _run(faults=(), omega=MIXED, seconds=2.0, dt=0.01, settings=ROLLERS, params=P):
    plant = MujocoPlant(params, FaultSchedule(faults, n_wheels=params.n_wheels), dt, settings)
    n = int(round(seconds / dt))
    q, w, xi, rollers = [], [], [], []
    for k in range(n):
        q.append(plant.step(omega, k * dt))
        w.append(plant.last_omega_actual.copy())
        xi.append(plant.body_velocity())
        rollers.append(plant.roller_speeds())
    tail = slice(n - int(round(0.5 / dt)), n)
    return {
        "plant": plant,
        "q": np.array(q),
        "omega": np.array(w),
        "rollers": np.array(rollers),
        "xi_ss": np.mean(xi[tail], axis=0),
        "omega_ss": np.mean(w[tail], axis=0),
    }


# --------------------------------------------------------------------------- model
@pytest.mark.parametrize("n_wheels", [3, 4])
def test_mjcf_builds_with_rollers_on_tangent_hinges(n_wheels):
    params = RobotParams.regular(n_wheels)
    plant = MujocoPlant(params, FaultSchedule(n_wheels=n_wheels), 0.1, ROLLERS)
    m, d = plant.model, plant.data
    n_r = ROLLERS.roller_count
    assert (m.nu, m.npair) == (n_wheels, n_wheels * n_r)
    assert m.njnt == 1 + n_wheels * (1 + n_r)  # free joint, wheel hinges, roller hinges
    assert m.nbody == 2 + n_wheels * (1 + n_r)  # world, chassis, wheels, rollers
    assert plant.roller_speeds().shape == (n_wheels, n_r)
    g = ROLLERS.rollers(params.wheel_radius)
    for i in range(n_wheels):
        wheel = m.body(f"wheel{i}").id
        axle = d.xaxis[m.joint(f"wheel{i}").id]
        reach = []
        for k in range(n_r):
            jnt = m.joint(f"roller{i}_{k}").id
            axis = d.xaxis[jnt]
            radius = d.xpos[m.body(f"roller{i}_{k}").id] - d.xpos[wheel]
            along = radius @ axle
            in_plane = radius - along * axle
            # hinge tangent to the wheel circle: perpendicular to the axle and to the radius
            assert abs(axis @ axle) < 1e-9 and abs(axis @ in_plane) < 1e-9
            assert math.isclose(np.linalg.norm(in_plane), g.axis_radius, rel_tol=1e-9)
            assert math.isclose(abs(along), g.row_offset, abs_tol=1e-12)
            assert m.geom(f"roller{i}_{k}").type == mujoco.mjtGeom.mjGEOM_ELLIPSOID
            reach.append(np.linalg.norm(in_plane) + g.radius)
        assert np.allclose(reach, params.wheel_radius)
        # the rows alternate sides of the mid-plane: half the rollers on each
        sides = [np.sign((d.xpos[m.body(f"roller{i}_{k}").id] - d.xpos[wheel]) @ axle)
                 for k in range(n_r)]
        assert sum(sides) == 0
    # at rest on the rollers, level; only rollers touch the floor, isotropic friction
    assert abs(d.qpos[2] - params.wheel_radius) < 1e-3
    assert n_wheels <= d.ncon <= 2 * n_wheels
    for c in d.contact[: d.ncon]:
        assert m.geom(c.geom[0]).name == "floor"
        assert m.geom(c.geom[1]).name.startswith("roller")
        assert np.allclose(c.friction[:2], ROLLERS.roller_friction)
    # wheel mass as in the capsule model: hub plus rollers
    total = sum(m.body_mass[m.body(f"wheel{i}").id] for i in range(n_wheels))
    total += n_wheels * n_r * ROLLERS.roller_mass
    assert math.isclose(total, n_wheels * ROLLERS.wheel_mass, rel_tol=1e-12)


def test_roller_spins_and_wheel_stays_when_its_axle_moves_sideways():
    # body x is wheel 1's axle (theta = 0): a pure x translation moves wheel 1 only along it
    v = 0.3
    omega = twist_command(P, (v, 0.0, 0.0))
    assert abs(omega[0]) < 1e-12
    run = _run(omega=omega, seconds=1.5)
    plant = run["plant"]
    assert np.max(np.abs(run["omega"][50:, 0])) < 0.02  # wheel 1 joint ~0 [rad/s]
    assert np.max(np.abs(run["rollers"][50:, 0, :])) > 0.8 * v / ROLLERS.rollers(0.05).radius
    # the roller touching the floor rolls on it: spin x (contact distance from its hinge) = v
    m, d = plant.model, plant.data
    contacts = [c for c in d.contact[: d.ncon] if m.geom(c.geom[1]).name.startswith("roller0_")]
    assert contacts
    c = min(contacts, key=lambda c: c.dist)
    name = m.geom(c.geom[1]).name
    k = int(name.split("_")[1])
    jnt = m.joint(name).id
    arm = c.pos - d.xanchor[jnt]
    arm = arm - (arm @ d.xaxis[jnt]) * d.xaxis[jnt]
    assert math.isclose(abs(plant.roller_speeds()[0, k]) * np.linalg.norm(arm), v, rel_tol=0.05)
    # the base did move sideways past wheel 1 (within 2 % of the command)
    assert math.isclose(run["xi_ss"][0], v, rel_tol=0.02)


# --------------------------------------------------------------------------- steady state
@pytest.mark.parametrize(
    "name, xi, slip_max, error_max, ripple",
    [
        # measured (2 s from rest, last 0.5 s): slip 0.48 / 0.50 / 0.48 %, error 1.09 / 1.18 /
        # 0.92 %, twist ripple 0.4 / 0.5 / 7.2 % (spinning: the contact alternates between the
        # rows, +-roller_radius along the axle, so the lever arm is L +- 12 mm)
        ("forward", (0.5, 0.0, 0.0), 0.8, 1.6, (0.0, 1.5)),
        ("sideways", (0.0, 0.5, 0.0), 0.8, 1.6, (0.0, 1.5)),
        ("spin", (0.0, 0.0, 2.0), 0.8, 1.6, (4.0, 11.0)),
    ],
)
def test_slip_of_pure_translation_and_rotation(name, xi, slip_max, error_max, ripple):
    row = steady_state_row(P, name, twist_command(P, xi), ROLLERS, duration=1.5)
    assert row["slip_pct"] < slip_max
    assert row["error_pct"] < error_max
    assert ripple[0] <= row["ripple_pct"] < ripple[1]
    assert np.allclose(row["twist_ss"], xi, atol=0.03)


# --------------------------------------------------------------------------- faults
def test_locked_wheel_rollers_still_turn_and_base_moves():
    run = _run([Fault(wheel=3, kind="locked")])
    assert np.max(np.abs(run["omega"][:, 2])) < 0.01 * abs(MIXED[2])  # braked
    assert np.max(np.abs(run["rollers"][20:, 2, :])) > 10.0  # its rollers roll [rad/s]
    locked = np.asarray(body_twist(P, MIXED, gamma=np.array([1.0, 1.0, 0.0])))
    # the base moves under the two driven wheels: path length close to the locked model's
    travelled = np.sum(np.linalg.norm(np.diff(run["q"][:, :2], axis=0), axis=1))
    assert travelled > 0.9 * 2.0 * np.linalg.norm(locked[:2])
    assert _rel(run["xi_ss"], locked) < 0.06  # measured 3.6 %
    assert _rel(run["xi_ss"], np.asarray(body_twist(P, MIXED))) > 0.2


def test_fault_kinds_pass_the_validation_checks():
    res = validate_mujoco(settings=ROLLERS, twists=[("fwd", (0.4, 0.1, 0.0))], duration=1.5,
                          timing=False)
    assert res["summary"]["faults_passed"], res["summary"]["fault_checks"]
    by = {r["fault"]: r for r in res["faults"]}
    assert abs(by["free"]["wheel_speed_radps"]) > 1.0  # dragged along by the base
    assert math.isclose(by["partial"]["wheel_speed_radps"], 0.5 * MIXED[2], rel_tol=0.03)
    assert math.isclose(by["stuck"]["wheel_speed_radps"], 5.0, rel_tol=0.02)


def test_stable_under_full_speed_reversals_with_stiff_servos():
    settings = MujocoSettings(wheel_model="rollers", kv=5.0, torque_limit=3.0)
    plant = MujocoPlant(P, FaultSchedule([Fault(wheel=2, time=1.0)]), 0.1, settings)
    rng = np.random.default_rng(0)
    z = []
    for k in range(30):
        if k % 5 == 0:
            cmd = rng.uniform(-1.0, 1.0, 3) * P.max_wheel_speed
        plant.step(cmd, 0.1 * k)
        z.append(plant.data.qpos[2])
    assert all(w.number == 0 for w in plant.data.warning)
    assert np.max(np.abs(np.array(z) - P.wheel_radius)) < 2.5e-3  # no hopping off the floor


# --------------------------------------------------------------------------- settings
def test_roller_settings_validated_and_unknown_ones_refused():
    s = MujocoSettings.model_validate({"wheel_model": "rollers", "roller_count": 12,
                                       "roller_radius_ratio": 0.18})
    assert s.rollers(0.05).pitch == pytest.approx(2 * math.pi / 6)
    with pytest.raises(ValueError, match="roller_cout"):
        MujocoSettings.model_validate({"wheel_model": "rollers", "roller_cout": 10})
    with pytest.raises(ValueError, match="wheel_model"):
        MujocoSettings(wheel_model="mecanum")
    rollers = {"wheel_model": "rollers"}
    with pytest.raises(ValueError, match="even"):
        MujocoSettings(**rollers, roller_count=9)
    with pytest.raises(ValueError, match="roller_rows"):
        MujocoSettings(**rollers, roller_rows=3)
    with pytest.raises(ValueError, match="overlap"):
        MujocoSettings(**rollers, roller_count=12)  # 6 a row at 0.24 r do not fit
    with pytest.raises(ValueError, match="hub"):
        MujocoSettings(**rollers, roller_mass=0.02)
    with pytest.raises(ValueError, match="roller_damping"):
        MujocoSettings(**rollers, roller_damping=-1e-5)
    with pytest.raises(ValueError, match="roller_shape"):
        MujocoSettings(**rollers, roller_shape="cylinder")
    # roller settings with the capsule model would be ignored: refused, named
    with pytest.raises(ValueError, match="roller_count, roller_mass only apply"):
        MujocoSettings(roller_count=12, roller_mass=0.005)
    assert MujocoSettings(wheel_mass=0.05).wheel_model == "capsule"  # no hub check for capsules
    doc = MujocoSettings.__doc__ or ""
    assert [k for k in MujocoSettings.model_fields if f"    {k} : " not in doc] == []
    base = load_scenario("paper").model_dump(mode="json")
    base["plant"] = {"type": "mujoco", "mujoco": {"wheel_model": "rollers"}}
    assert scenario_from_dict(base).plant.mujoco_settings().wheel_model == "rollers"
    base["plant"]["mujoco"]["roller_cout"] = 10
    with pytest.raises(ScenarioError, match=r"plant\.mujoco\.roller_cout"):
        scenario_from_dict(base)


# --------------------------------------------------------------------------- default unchanged
#: Recorded with the capsule-only plant (mujoco 4.0.1) before the roller model was added.
CAPSULE_MJCF_SHA256 = {
    3: "6dc29d2e2cd77e0058eeeb310cb1b8347505e30615ea68b206c44f2a8488df28",
    4: "86449edc23775473291873047c032480f905c0634b7d681a5bedcb87d875e30a",
}
CAPSULE_POSE_HEX = ("0x1.5a5998195294cp-4", "-0x1.02f6f82f0442dp-5", "-0x1.779f5bfc712b6p-1")
CAPSULE_OMEGA_HEX = ("-0x1.77596b2bcebe0p-9", "-0x1.61333ef643286p+2", "-0x1.3ec156ee00000p-18")


def test_capsule_default_unchanged_bit_for_bit():
    assert MujocoSettings().wheel_model == "capsule"
    for n, digest in CAPSULE_MJCF_SHA256.items():
        text = build_mjcf(RobotParams.regular(n), MujocoSettings(), 0.0025)
        assert hashlib.sha256(text.encode()).hexdigest() == digest
    plant = MujocoPlant(P, FaultSchedule([Fault(wheel=3, time=0.55)]), 0.1,
                        rng=np.random.default_rng(3), wheel_std=0.05)
    assert plant.roller_speeds().shape == (3, 0)
    plant.reset(np.array([0.1, -0.2, 0.3]))
    for k in range(10):
        q = plant.step(MIXED, 0.1 * k)
    assert tuple(float(x).hex() for x in q) == CAPSULE_POSE_HEX
    assert tuple(float(x).hex() for x in plant.last_omega_actual) == CAPSULE_OMEGA_HEX
