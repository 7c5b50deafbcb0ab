"""General wheel geometry: the wheel row, presets, rolling constraints of failed wheels, the
plant on N wheels, the scenario's robot section and the Lie analysis of locked and free wheels."""

from __future__ import annotations

import json
import math
import re
from typing import Any

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from typer.testing import CliRunner

from omnifault.analysis import analyse_modes, controllability, numeric_check, symbolic_fields
from omnifault.analysis.lie import constrained_fields
from omnifault.cli import app
from omnifault.config import ScenarioError, load_scenario, scenario_from_dict
from omnifault.model import (
    Fault,
    FaultSchedule,
    RobotParams,
    Wheel,
    constraint_projection,
    fault_twist_map,
    feasible_twists,
    radial_omni_wheels,
    wheel_row,
)
from omnifault.model.kinematics import se2_coefficients
from omnifault.sim.plant import KinematicPlant

runner = CliRunner()


def _textbook_mecanum(lx: float, ly: float, r: float) -> np.ndarray:
    s = lx + ly
    return np.array([[1, -1, -s], [1, 1, s], [1, 1, -s], [1, -1, s]]) / r


# ------------------------------------------------------------------------------------------
# the wheel row


@pytest.mark.parametrize(("lx", "ly", "r"), [(0.2, 0.15, 0.05), (0.3, 0.3, 0.1), (0.1, 0.4, 0.03)])
def test_mecanum_matrix_is_the_textbook_one(lx: float, ly: float, r: float) -> None:
    """Order front-left, front-right, rear-left, rear-right; positive speed rolls forward."""
    p = RobotParams.preset("mecanum4", lx=lx, ly=ly, wheel_radius=r)
    np.testing.assert_allclose(p.J, _textbook_mecanum(lx, ly, r), rtol=1e-14, atol=1e-12)


def test_radial_omni_wheel_rows_are_the_paper_matrix() -> None:
    legacy = RobotParams.regular(5, wheel_radius=0.07, body_radius=0.3)
    general = RobotParams.from_wheels(
        radial_omni_wheels(legacy.wheel_angles, 0.3, 0.07, legacy.max_wheel_speed)
    )
    np.testing.assert_allclose(general.S_body, legacy.S_body, atol=1e-15)
    assert general.wheel_radius == 0.07 and general.body_radius == pytest.approx(0.3, abs=1e-15)


def test_omni3_preset_is_the_default_robot_bit_for_bit() -> None:
    p = RobotParams.preset("omni3")
    assert p == RobotParams() and p.wheels is None
    assert p.S_body.tobytes() == RobotParams().S_body.tobytes()
    assert p.S_body_pinv.tobytes() == RobotParams().S_body_pinv.tobytes()
    assert RobotParams.preset("omni4-x").wheel_angles_deg == (45.0, 135.0, 225.0, 315.0)
    assert RobotParams.preset("omni4-plus") == RobotParams.regular(4)


def test_wheel_row_is_one_definition_for_numpy_casadi_sympy() -> None:
    args = (0.2, -0.15, 0.3, 3 * math.pi / 4, 0.05)
    num = np.array(wheel_row(*args, lib=np))
    x = ca.SX.sym("x", 5)
    f = ca.Function("row", [x], [ca.vertcat(*wheel_row(*[x[i] for i in range(5)], lib=ca))])
    np.testing.assert_allclose(np.array(f(args)).ravel(), num, rtol=1e-15)
    syms = sp.symbols("x y d a r")
    expr = wheel_row(*syms, lib=sp)
    sub = [float(e.subs(dict(zip(syms, args, strict=True)))) for e in expr]
    np.testing.assert_allclose(sub, num, rtol=1e-14)


def test_per_wheel_radius_and_limit() -> None:
    wheels = list(RobotParams.preset("mecanum4").wheels or ())
    wheels[2] = Wheel(wheels[2].x, wheels[2].y, 0.0, wheels[2].roller_angle, 0.06, 15.0)
    p = RobotParams.from_wheels(wheels)
    np.testing.assert_allclose(p.J[2], _textbook_mecanum(0.2, 0.15, 0.06)[2], rtol=1e-14)
    assert p.max_wheel_speed == 15.0 and p.wheel_speed_limits.tolist() == [20, 20, 15, 20]
    assert p.scaled(1.1, 0.9).wheels[0].x == pytest.approx(0.18)  # type: ignore[index]


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Wheel(0.2, 0.1, 0.0, 0.0).check("wheels[0]"), r"wheels\[0\].roller_angle"),
        (lambda: Wheel(0.2, 0.1, 0.0, radius=-0.05).check("wheels[1]"), r"wheels\[1\].radius"),
        (lambda: RobotParams.from_wheels([Wheel(0.2, 0.1, 0.0)] * 2), "at least 3 wheels"),
        # every wheel driving forward on omni rollers: nothing turns the base sideways
        (lambda: RobotParams.from_wheels([Wheel(0.2, y, 0.0) for y in (-0.1, 0.0, 0.1)]),
         "rank-deficient"),
        # the mirrored ("O") mecanum assembly on a square layout cannot turn
        (lambda: RobotParams.from_wheels(_o_assembly(0.2, 0.2)), "rank-deficient"),
        (lambda: RobotParams(wheels=RobotParams.preset("mecanum4").wheels, body_radius=0.5),
         "body_radius"),
        (lambda: RobotParams.preset("mecanum4", body_radius=0.3), "body_radius"),
        (lambda: RobotParams.preset("mecanum4", lx=-0.1), "lx"),
        (lambda: RobotParams.preset("omni5"), "preset must be one of"),
    ],
)
def test_bad_geometry_refused_naming_the_field(make: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


def _o_assembly(lx: float, ly: float) -> list[Wheel]:
    """Mecanum wheels with the rollers mirrored (135 deg front-left and rear-right)."""
    q = math.pi / 4
    return [Wheel(x, y, 0.0, a) for x, y, a in
            ((lx, ly, 3 * q), (lx, -ly, q), (-lx, ly, q), (-lx, -ly, 3 * q))]  # fmt: skip


# ------------------------------------------------------------------------------------------
# rolling constraints of failed wheels


def _random_geometry(n: int, rng: np.random.Generator) -> RobotParams:
    while True:
        wheels = [Wheel(*rng.uniform(-0.3, 0.3, 2), rng.uniform(-np.pi, np.pi),
                        rng.choice([np.pi / 4, np.pi / 2, 3 * np.pi / 4]), rng.uniform(0.03, 0.08))
                  for _ in range(n)]  # fmt: skip
        try:
            p = RobotParams.from_wheels(wheels)
        except ValueError:
            continue
        sv = np.linalg.svd(p.J, compute_uv=False)
        if sv[-1] > 0.05 * sv[0]:
            return p


@pytest.mark.parametrize("n", [3, 4, 5])
def test_locked_wheel_constraint_holds_exactly(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(20):
        p = _random_geometry(n, rng)
        locked = tuple(sorted(rng.choice(np.arange(1, n + 1), size=1 + (n > 3), replace=False)))
        M = fault_twist_map(p, locked)
        xi = M @ rng.uniform(-20, 20, n)
        assert np.abs(p.J[[w - 1 for w in locked]] @ xi).max() < 1e-12
        B = feasible_twists(p, locked)
        assert B.shape == (3, 3 - len(locked))
        np.testing.assert_allclose(B.T @ B, np.eye(B.shape[1]), atol=1e-12)
        P = constraint_projection(p, locked)
        np.testing.assert_allclose(P @ xi, xi, atol=1e-12)  # the twist is feasible
        np.testing.assert_allclose(P @ P, P, atol=1e-12)


def test_three_wheels_one_locked_is_the_paper_model() -> None:
    """Two working wheels and the constraint: square, so ``M`` is ``r S_b^-1`` without the
    locked column, and a free wheel of three is held by its drag as if locked."""
    p = RobotParams()
    for j in (1, 2, 3):
        ref = p.wheel_radius * p.S_body_pinv.copy()
        ref[:, j - 1] = 0.0
        np.testing.assert_allclose(fault_twist_map(p, [j]), ref, atol=1e-15)
        np.testing.assert_allclose(fault_twist_map(p, [], [j]), ref, atol=1e-15)


def test_working_wheels_least_squares_and_free_wheels() -> None:
    p = RobotParams.preset("omni4-x")
    rng = np.random.default_rng(1)
    w = rng.uniform(-10, 10, 4)
    # nothing failed: least squares over the four wheels = the paper's pseudo-inverse
    np.testing.assert_allclose(fault_twist_map(p) @ w, p.wheel_radius * p.S_body_pinv @ w,
                               atol=1e-14)  # fmt: skip
    # one free wheel: the three others fix the twist exactly
    xi = fault_twist_map(p, [], [2]) @ w
    np.testing.assert_allclose(p.J[[0, 2, 3]] @ xi, w[[0, 2, 3]], atol=1e-12)
    with pytest.raises(ValueError, match="locked and free"):
        fault_twist_map(p, [1], [1])


# ------------------------------------------------------------------------------------------
# the plant on N wheels


def _twist_of_step(q0: np.ndarray, q1: np.ndarray, dt: float) -> np.ndarray:
    """Invert the SE(2) exponential of one step with a constant body twist."""
    theta = q1[2] - q0[2]
    a, b = se2_coefficients(theta)
    c, s = math.cos(q0[2]), math.sin(q0[2])
    dx, dy = q1[0] - q0[0], q1[1] - q0[1]
    dxb, dyb = c * dx + s * dy, -s * dx + c * dy
    vx, vy = np.linalg.solve([[a, -b], [b, a]], [dxb, dyb]) / dt
    return np.array([vx, vy, theta / dt])


@pytest.mark.parametrize("preset", ["mecanum4", "omni4-x"])
def test_plant_locked_wheel_is_a_rolling_constraint(preset: str) -> None:
    p = RobotParams.preset(preset)
    plant = KinematicPlant(p, FaultSchedule([Fault(1, 0.0)], n_wheels=4), 0.1,
                           np.random.default_rng(0))  # fmt: skip
    plant.reset([0.5, -0.2, 0.4])
    cmd = np.array([5.0, -3.0, 7.0, 2.0])
    q0 = plant.q.copy()
    q1 = plant.step(cmd, 0.0)
    xi = _twist_of_step(q0, q1, 0.1)
    assert abs(p.J[0] @ xi) < 1e-9 * np.abs(p.J @ xi).max()
    # the three working wheels cannot all be met: the mismatch is the slip, reported
    np.testing.assert_allclose(plant.last_contact_slip, p.wheel_radius * (p.J @ xi - [0, *cmd[1:]]),
                               atol=1e-9)  # fmt: skip
    assert plant.last_slip_speed == pytest.approx(np.linalg.norm(plant.last_contact_slip))
    assert plant.last_slip_speed > 1e-3 and plant.last_contact_slip[0] == pytest.approx(0.0)


def test_plant_free_wheel_drives_nothing_and_turns_with_the_ground() -> None:
    p = RobotParams.preset("mecanum4")
    plant = KinematicPlant(p, FaultSchedule([Fault(2, 0.0, "free")], n_wheels=4), 0.1,
                           np.random.default_rng(0))  # fmt: skip
    plant.reset(np.zeros(3))
    cmd = np.array([5.0, -3.0, 7.0, 2.0])
    q1 = plant.step(cmd, 0.0)
    xi = _twist_of_step(np.zeros(3), q1, 0.1)
    np.testing.assert_allclose(p.J[[0, 2, 3]] @ xi, cmd[[0, 2, 3]], atol=1e-9)
    assert plant.last_omega_actual[1] == pytest.approx(p.J[1] @ xi)
    assert plant.last_slip_speed < 1e-9


def test_plant_three_wheels_keeps_the_paper_model() -> None:
    """Three wheels: a free wheel is held by its drag, its speed reads zero (as before)."""
    p = RobotParams()
    for kind in ("locked", "free"):
        plant = KinematicPlant(p, FaultSchedule([Fault(3, 0.0, kind)]), 0.1,
                               np.random.default_rng(0))  # fmt: skip
        plant.reset(np.zeros(3))
        plant.step(np.array([4.0, -2.0, 6.0]), 0.0)
        assert plant.last_omega_actual[2] == 0.0 and plant.last_slip_speed < 1e-12


# ------------------------------------------------------------------------------------------
# the scenario's robot section


def _scenario(robot: dict[str, Any]) -> dict[str, Any]:
    data = load_scenario("paper").model_dump(mode="json")
    data["robot"] = robot
    data["faults"] = []
    return data


def test_robot_preset_with_overrides_and_wheel_list() -> None:
    sc = scenario_from_dict(_scenario({"preset": "mecanum4", "lx": 0.25}))
    assert sc.robot_params() == RobotParams.preset("mecanum4", lx=0.25)
    assert sc.robot.n_wheels == 4 and sc.fault_schedule().n_wheels == 4
    again = scenario_from_dict(sc.model_dump(mode="json"))
    assert again.robot_params() == sc.robot_params()
    wheels = [{"x": w.x, "y": w.y, "drive_angle_deg": 0.0,
               "roller_angle_deg": math.degrees(w.roller_angle)}
              for w in RobotParams.preset("mecanum4").wheels or ()]  # fmt: skip
    sc2 = scenario_from_dict(_scenario({"wheels": wheels, "wheel_radius": 0.05}))
    np.testing.assert_allclose(sc2.robot_params().J, RobotParams.preset("mecanum4").J, atol=1e-12)
    assert scenario_from_dict(sc2.model_dump(mode="json")).robot_params() == sc2.robot_params()


def test_todays_robot_section_loads_as_before() -> None:
    sc = load_scenario("paper")
    assert sc.model_dump(mode="json")["robot"] == {
        "wheel_radius": 0.05, "body_radius": 0.2, "wheel_angles_deg": [0.0, 120.0, 240.0],
        "max_wheel_speed": 20.0, "footprint_radius": 0.25, "max_wheel_accel": None,
    }
    assert sc.robot_params() == RobotParams()


@pytest.mark.parametrize(
    ("robot", "expect"),
    [
        ({"preset": "mecanum4", "bogus": 1}, "robot.bogus"),
        ({"preset": "mecanum5"}, "preset must be one of"),
        ({"preset": "mecanum4", "wheel_angles_deg": [0, 90, 180, 270]}, "wheel_angles_deg"),
        ({"preset": "omni3", "lx": 0.2}, "lx cannot be set"),
        ({"lx": 0.2}, "lx cannot be set"),
        ({"preset": "mecanum4", "lx": -0.2}, "robot.lx"),
        ({"wheels": [{"x": 0.2, "y": 0, "drive_angle_deg": 90, "radius": -0.05}] * 3},
         "robot.wheels[0].radius"),
        ({"wheels": [{"x": 0.2, "y": y, "drive_angle_deg": 0, "roller_angle_deg": 0}
                     for y in (-0.1, 0, 0.1)]}, "wheels[0].roller_angle"),
        ({"wheels": [{"x": 0.2, "y": y, "drive_angle_deg": 0} for y in (-0.1, 0, 0.1)]},
         "rank-deficient"),
        ({"wheels": [{"x": 0.2, "y": 0, "drive_angle_deg": 90, "colour": 1}] * 3},
         "robot.wheels[0].colour"),
        ({"preset": "mecanum4", "wheels": []}, "wheels"),
    ],
)
def test_bad_robot_section_refused_in_one_line(robot: dict[str, Any], expect: str) -> None:
    with pytest.raises(ScenarioError, match=re.escape(expect)) as err:
        scenario_from_dict(_scenario(robot))
    assert "robot" in str(err.value) and "\n" not in str(err.value)


# ------------------------------------------------------------------------------------------
# Lie analysis of locked and free wheels


def test_two_adjacent_locked_omni4_wheels_not_controllable() -> None:
    """omni4-plus, wheels 1 (at 0 deg) and 2 (at 90 deg) locked: their constraints
    ``vy + L w = 0`` and ``-vx + L w = 0`` leave the single twist ``(L, -L, 1)``, the rotation
    about ``(L, L)`` where their axle lines cross. One field, constant in the body: its bracket
    with itself is zero, rank 1, not controllable."""
    p = RobotParams.preset("omni4-plus")
    B = feasible_twists(p, [1, 2])[:, 0]
    np.testing.assert_allclose(B / B[2], [p.body_radius, -p.body_radius, 1.0], atol=1e-12)
    res = controllability(p, [1, 2])
    assert res.rank == 1 and res.brackets_needed == 0 and not res.controllable
    assert numeric_check(p, [1, 2]).agrees


@pytest.mark.parametrize(("lx", "ly"), [(0.2, 0.2), (0.2, 0.15)])
def test_two_diagonal_locked_mecanum_wheels(lx: float, ly: float) -> None:
    """Front-left and rear-right locked: rows ``[1, -1, -(lx+ly)]`` and ``[1, -1, lx+ly]``
    are independent whenever ``lx + ly > 0``, so ``w = 0`` and ``vx = vy``: the only motion is
    the translation along their rollers' common free direction ``(1, 1)`` - rank 1, not
    controllable, whether ``lx = ly`` or not. (Only the mirrored "O" assembly has coinciding
    diagonal rows ``[1, 1, +-(lx-ly)]`` at ``lx = ly``, and there the healthy base cannot turn:
    it is refused.)"""
    p = RobotParams.preset("mecanum4", lx=lx, ly=ly)
    for pair, direction in (((1, 4), [1, 1, 0]), ((2, 3), [1, -1, 0])):
        B = feasible_twists(p, pair)[:, 0]
        np.testing.assert_allclose(abs(B @ direction) / np.linalg.norm(direction), 1.0, atol=1e-12)
        res = controllability(p, pair)
        assert res.rank == 1 and not res.controllable
    o = RobotParams.from_wheels(_o_assembly(0.2, 0.15))
    assert controllability(o, [1, 4]).rank == 1


@pytest.mark.parametrize("preset", ["omni4-x", "omni4-plus", "mecanum4"])
def test_two_free_wheels_of_four_controllable(preset: str) -> None:
    """Two free wheels of four: the two working wheels fix two components of the twist, the
    free wheels' drag the third (their spin least), so the reachable twists form a plane. In
    se(2) the only plane closed under brackets is the translations (a rotation bracketed with a
    translation gives the perpendicular translation); this plane holds a rotation, so one
    bracket adds the missing direction: rank 3, controllable, for every pair. The same argument
    gives one bracket for one locked wheel (its plane ``J_j xi = 0`` always holds a rotation)."""
    p = RobotParams.preset(preset)
    modes = analyse_modes(p, max_failed=2, kinds=("free",))
    pairs = [m for m in modes if len(m.failed_wheels) == 2]
    assert len(pairs) == 6
    for m in pairs:
        assert m.kinds == ("free", "free") and m.rank == 3 and m.brackets_needed == 1
        assert m.controllable and numeric_check(p, m.failed_wheels, free=m.free_wheels).agrees


def test_single_failures_of_four() -> None:
    """One locked wheel of four: a plane of feasible twists, one bracket; one free wheel: the
    three working wheels fix the twist, no bracket. A locked and a free wheel: the locked
    constraint leaves a plane, the two working wheels span it, one bracket."""
    for preset in ("omni4-x", "mecanum4"):
        p = RobotParams.preset(preset)
        for j in (1, 2, 3, 4):
            assert controllability(p, [j]).brackets_needed == 1
            assert controllability(p, [j], free=[j]).brackets_needed == 0
        mixed = controllability(p, [1, 2], free=[2])
        assert mixed.rank == 3 and mixed.brackets_needed == 1 and mixed.mode == "1+2f"


def test_constraint_fields_of_three_wheels_equal_the_inverse() -> None:
    p = RobotParams()
    inv = symbolic_fields(3, tuple(p.wheel_angles)).fields
    for j in (1, 2, 3):
        con = constrained_fields(p, (j,), ())
        for i in range(3):
            if i != j - 1:
                assert sp.simplify(con.fields[i] - inv[i]) == sp.zeros(3, 1)


def test_cli_lie_preset_json_lists_every_combination() -> None:
    res = runner.invoke(app, ["lie", "--preset", "mecanum4", "--max-failed", "2", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert len(out) == 1 + 4 * 2 + 6 * 4
    for d in out:
        keys = {"mode", "failed_wheels", "kinds", "rank", "brackets_needed", "controllable"}
        assert keys <= set(d)
        assert d["numeric_check"]["agrees"] is True
        both_locked = d["kinds"] == ["locked", "locked"]
        assert d["controllable"] is (not both_locked)
    bad = runner.invoke(app, ["lie", "--preset", "mecanum4", "--body-radius", "0.3"])
    assert bad.exit_code == 2 and "body_radius" in bad.output
    bad = runner.invoke(app, ["lie", "--lx", "0.3"])
    assert bad.exit_code == 2 and "--lx" in bad.output


def test_mecanum_mission_with_a_locked_wheel_completes() -> None:
    """The paper's mission on the mecanum preset, wheel 3 locking at 10 s: the NMPC and the
    detector (on the held-wheel model: the rolling constraint) bring it home on the constrained
    plant and name the kind."""
    from omnifault.sim import Simulator

    data = load_scenario("paper").model_dump(mode="json")
    data["robot"] = {"preset": "mecanum4"}
    res = Simulator().run(scenario_from_dict(data), controller="fault-aware", seed=0)
    assert res.metrics.status == "completed" and res.metrics.waypoints_reached == 5
    assert res.metrics.detection.detected and res.metrics.detection.wheel == 3
    assert res.metrics.detection.kind == "locked"
