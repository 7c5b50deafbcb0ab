"""Lie-algebra controllability of the fault modes: symbolic results and their cross-checks."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from omnifault.analysis import (
    SYMBOLS,
    analyse_modes,
    controllability,
    lie_bracket,
    numeric_check,
    symbolic_fields,
    symbolic_mode,
)
from omnifault.cli import app
from omnifault.model import RobotParams, forward_kinematics, mode_gamma

r, L, phi = SYMBOLS.r, SYMBOLS.L, SYMBOLS.phi
REGULAR3 = (0.0, 2 * math.pi / 3, 4 * math.pi / 3)
SETTINGS = settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)


def _same(a: sp.Expr, b: sp.Expr) -> bool:
    return sp.simplify(sp.expand_trig(sp.expand(a - b))) == 0


def _random_params(draw_angles: list[float], r_: float, L_: float) -> RobotParams:
    try:
        p = RobotParams(wheel_radius=r_, body_radius=L_, wheel_angles=tuple(draw_angles))
    except ValueError:
        assume(False)
    # keep away from nearly singular wheel layouts, where ranks are numerically ill-posed
    sv = np.linalg.svd(p.S_body / max(1.0, L_), compute_uv=False)
    assume(sv[-1] > 0.05 * sv[0])
    return p


geometries3 = st.builds(
    _random_params,
    st.lists(st.floats(-math.pi, math.pi, allow_subnormal=False), min_size=3, max_size=3),
    st.floats(0.01, 0.3),
    st.floats(0.05, 1.0),
)
geometries4 = st.builds(
    _random_params,
    st.lists(st.floats(-math.pi, math.pi, allow_subnormal=False), min_size=4, max_size=4),
    st.floats(0.01, 0.3),
    st.floats(0.05, 1.0),
)


# ------------------------------------------------------------------------------------------
# symbolic ranks, regular three-wheel base


def test_healthy_three_wheels_rank3_without_brackets() -> None:
    res = controllability(RobotParams(), [])
    assert res.mode == 0 and res.rank == 3 and res.brackets_needed == 0
    assert res.basis == ("X1", "X2", "X3") and res.brackets == ()
    # det(r S_b^-1) = r^3 / det(S_b), det(S_b) = 3 sqrt(3) L / 2
    assert _same(res.symbolic.det, 2 * sp.sqrt(3) * r**3 / (9 * L))
    assert res.det_value == pytest.approx(2 * math.sqrt(3) * 0.05**3 / (9 * 0.2), rel=1e-12)
    assert res.controllable and res.phi_independent


@pytest.mark.parametrize("wheel", [1, 2, 3])
def test_single_locked_wheel_rank3_phi_free_determinant(wheel: int) -> None:
    res = controllability(RobotParams(), [wheel])
    a, b = (i for i in (1, 2, 3) if i != wheel)
    assert res.mode == wheel and res.failed_wheels == (wheel,)
    assert res.rank == 3 and res.brackets_needed == 1
    assert res.brackets == (f"[X{a},X{b}]",)
    assert res.basis == (f"X{a}", f"X{b}", f"[X{a},X{b}]")
    det = res.symbolic.det
    assert det.free_symbols <= {r, L}  # no phi: the rank condition holds at every heading
    assert _same(det, 4 * r**4 / (27 * L**2))
    assert res.det_expr == "4*r**4/(27*L**2)"
    assert res.det_value == pytest.approx(4 * 0.05**4 / (27 * 0.2**2), rel=1e-12)
    assert res.phi_independent and res.controllable


@pytest.mark.parametrize("failed", [(1, 2), (1, 3), (2, 3)])
def test_two_failed_wheels_not_controllable(failed: tuple[int, int]) -> None:
    res = controllability(RobotParams(), failed)
    (working,) = (i for i in (1, 2, 3) if i not in failed)
    assert res.mode == f"{failed[0]}+{failed[1]}"
    assert res.rank == 1 and res.rank < 3
    assert res.basis == (f"X{working}",)
    assert res.det_expr == "0" and res.det_value == 0.0
    assert not res.controllable


def test_all_wheels_failed_rank0() -> None:
    res = controllability(RobotParams(), [1, 2, 3])
    assert res.rank == 0 and not res.controllable and res.fields == ()


def test_analyse_modes_order_and_labels() -> None:
    modes = analyse_modes(RobotParams())
    assert [m.mode for m in modes] == [0, 1, 2, 3, "1+2", "1+3", "2+3"]
    assert [m.rank for m in modes] == [3, 3, 3, 3, 1, 1, 1]
    assert [m.controllable for m in modes] == [True] * 4 + [False] * 3
    assert [m.mode for m in analyse_modes(RobotParams(), include_double=False)] == [0, 1, 2, 3]
    assert len(analyse_modes(RobotParams.regular(4), max_failed=3)) == 1 + 4 + 6 + 4


# ------------------------------------------------------------------------------------------
# the bracket of mode 3 against a hand derivation (and against the paper's eq. 13)


def test_mode3_bracket_matches_hand_derivation_not_paper() -> None:
    # X_i = (2r/3) [-sin(phi+theta_i), cos(phi+theta_i), 1/(2L)]  (paper eq. 9)
    # dX_i/dq has only a phi column, so [X1,X2] = (dX2/dphi) X1[2] - (dX1/dphi) X2[2]
    #   = (r/(3L)) (2r/3) ([-cos(phi+t2), -sin(phi+t2), 0] - [-cos(phi), -sin(phi), 0])
    #   = (2 r^2 / (9 L)) [cos(phi) - cos(phi+t2), sin(phi) - sin(phi+t2), 0]
    t2 = 2 * sp.pi / 3
    direction = sp.Matrix([sp.cos(phi) - sp.cos(phi + t2), sp.sin(phi) - sp.sin(phi + t2), 0])
    hand = 2 * r**2 / (9 * L) * direction
    paper = -r / (3 * L) * direction  # eq. 13 as printed

    X = symbolic_fields(3, REGULAR3).fields
    bracket = lie_bracket(X[0], X[1])
    assert all(_same(bracket[i], hand[i]) for i in range(3))
    # the analysis reports this very bracket for mode 3
    reported = controllability(RobotParams(), [3]).symbolic.vectors["[X1,X2]"]
    assert all(_same(reported[i], hand[i]) for i in range(3))
    # the printed coefficient is wrong (in value and in units: r/L instead of r^2/L)
    assert not _same(bracket[0], paper[0])
    ratio = sp.simplify(bracket[0] / paper[0])
    assert _same(ratio, -2 * r / 3)


def test_fields_match_paper_eq9_for_regular_base() -> None:
    X = symbolic_fields(3, REGULAR3).fields
    for i, t in enumerate(REGULAR3):
        ti = sp.nsimplify(t / math.pi) * sp.pi
        expected = 2 * r / 3 * sp.Matrix([-sp.sin(phi + ti), sp.cos(phi + ti), 1 / (2 * L)])
        assert all(_same(X[i][k], expected[k]) for k in range(3))


def test_generic_three_wheel_determinant_is_r4_over_det_squared() -> None:
    """For any wheel angles: det[X1, X2, [X1,X2]] = r^4 / det(S_b)^2 (symbolic theta_i)."""
    sm = symbolic_mode(3, (3,), None)
    assert sm.rank == 3 and sm.basis == ("X1", "X2", "[X1,X2]")
    assert not sm.det.has(phi)
    sf = sm.fields
    assert sf.delta is not None
    th = sp.symbols("theta_1:4", real=True)
    S_b = sp.Matrix([[-sp.sin(t), sp.cos(t), L] for t in th])  # paper eq. 6 at phi = 0
    assert sp.expand(sf.delta - S_b.det()) == 0
    delta = sp.Symbol("Delta", nonzero=True)
    det = sm.det.subs(delta, sf.delta)
    assert sf.canonical(sp.together(det - r**4 / sf.delta**2)) == 0
    # sanity: a wrong closed form is not accepted by the same test
    assert sf.canonical(sp.together(det - 2 * r**4 / sf.delta**2)) != 0


# ------------------------------------------------------------------------------------------
# arbitrary geometries


@SETTINGS
@given(geometries3)
def test_single_fault_any_three_wheel_geometry(p: RobotParams) -> None:
    rng = np.random.default_rng(3)
    for j in (1, 2, 3):
        res = controllability(p, [j])
        assert res.rank == 3 and res.brackets_needed == 1 and res.controllable
        assert res.phi_independent
        assert res.det_value == pytest.approx(
            p.wheel_radius**4 / np.linalg.det(p.S_body) ** 2, rel=1e-9
        )
        # the bracket restores the drive direction of the locked wheel: it is parallel to
        # (-sin(phi+theta_j), cos(phi+theta_j), 0) and violates that wheel's constraint
        name = res.brackets[0]
        vec = sp.lambdify(
            phi,
            res.symbolic.vectors[name].subs({r: p.wheel_radius, L: p.body_radius}),
            "numpy",
        )
        for ph in rng.uniform(-np.pi, np.pi, 4):
            v = np.asarray(vec(ph), dtype=float).ravel()
            a = ph + p.wheel_angles[j - 1]
            d = np.array([-np.sin(a), np.cos(a)])
            assert abs(v[2]) < 1e-14
            assert abs(v[0] * d[1] - v[1] * d[0]) < 1e-9 * np.linalg.norm(v)
            assert abs(v[:2] @ d) > 0.1 * np.linalg.norm(v)


@SETTINGS
@given(geometries3)
def test_numeric_cross_check_three_wheels(p: RobotParams) -> None:
    for m in analyse_modes(p):
        chk = numeric_check(p, m.failed_wheels, rng=np.random.default_rng(0))
        assert chk.agrees, (m.mode, chk)
        assert np.all(chk.ranks == m.rank)


@settings(max_examples=5, deadline=None, derandomize=True)
@given(geometries4)
def test_numeric_cross_check_four_wheels(p: RobotParams) -> None:
    for m in analyse_modes(p, max_failed=3):
        chk = numeric_check(p, m.failed_wheels, phis=np.linspace(-3, 3, 25))
        assert chk.agrees, (m.mode, chk)
        if len(m.failed_wheels) == 3:
            # three locked rolling constraints leave 3 - rank(J_L) twists: none, or one when two
            # of the locked wheels share a mounting angle
            rank_locked = np.linalg.matrix_rank(p.J[[w - 1 for w in m.failed_wheels]], tol=1e-9)
            assert m.rank == 3 - rank_locked and not m.controllable


def test_four_wheels_with_coincident_pair() -> None:
    """Two wheels mounted at the same angle drive the same field: locking the others leaves
    rank 1 (no bracket), while the base itself is fine."""
    p = RobotParams(wheel_angles=(0.0, 0.0, 1.0, 2.0))
    assert controllability(p, []).controllable
    res = controllability(p, [3, 4])
    assert res.rank == 1 and not res.controllable and res.basis == ("X1",)
    chk = numeric_check(p, [3, 4])
    assert chk.agrees and np.all(chk.ranks == 1)
    # two independent locked constraints leave one twist; locking the coincident pair only one
    # constraint (the same row twice): a plane of twists, and a bracket completes it
    assert controllability(p, [2, 4]).rank == 1
    assert controllability(p, [1, 2]).rank == 3 and controllability(p, [1, 2]).brackets_needed == 1


def test_numeric_check_can_disagree() -> None:
    chk = numeric_check(RobotParams(), [3])
    assert chk.agrees
    assert not dataclasses.replace(chk, symbolic_rank=2).agrees
    assert not dataclasses.replace(chk, det_value=chk.det_value * 1.001).agrees


def test_regular_four_wheels() -> None:
    """Locked wheels are rolling constraints ``J_j xi = 0``. One locked wheel of four leaves a
    plane of twists (rotations about points of its axle line and the translation along it):
    the three working fields span only that plane and one bracket gives the locked wheel's
    drive direction. Two locked wheels of four leave one twist (rotation about the crossing of
    their axle lines, or translation along a common axle for opposite wheels): rank 1. Three:
    rank 0. A free wheel of four leaves three working wheels that fix the twist: rank 3 at
    once."""
    p = RobotParams.regular(4)
    modes = {m.mode: m for m in analyse_modes(p, max_failed=3, kinds=("locked", "free"))}
    for j in (1, 2, 3, 4):
        assert modes[j].rank == 3 and modes[j].brackets_needed == 1 and modes[j].controllable
        assert _same(modes[j].symbolic.det, r**4 / (36 * L**2))
        assert modes[f"{j}f"].brackets_needed == 0 and modes[f"{j}f"].controllable
        assert _same(modes[f"{j}f"].symbolic.det, r**3 / (2 * L))
    for label in ("1+2", "1+3", "1+4", "2+3", "2+4", "3+4"):
        assert modes[label].rank == 1 and not modes[label].controllable
    for label in ("1+2+3", "1+2+4", "1+3+4", "2+3+4"):
        assert modes[label].rank == 0 and not modes[label].controllable


# ------------------------------------------------------------------------------------------
# the symbolic fields are the model's forward kinematics


@SETTINGS
@given(st.one_of(geometries3, geometries4), st.integers(0, 2**32 - 1))
def test_symbolic_fields_equal_forward_kinematics(p: RobotParams, seed: int) -> None:
    rng = np.random.default_rng(seed)
    sf = symbolic_fields(p.n_wheels, tuple(p.wheel_angles))
    point = {r: p.wheel_radius, L: p.body_radius}
    fns = [sp.lambdify(phi, X.subs(point), "numpy") for X in sf.fields]
    n = p.n_wheels
    for ph in rng.uniform(-10, 10, 5):
        cols = np.column_stack([np.asarray(f(ph), dtype=float).ravel() for f in fns])
        for i in range(n):
            e = np.zeros(n)
            e[i] = 1.0
            np.testing.assert_allclose(cols[:, i], forward_kinematics(p, ph, e), atol=1e-13)
        omega = rng.uniform(-20, 20, n)
        for j in range(n + 1):  # mode j: sum over the working fields
            gamma = mode_gamma(j, n)
            np.testing.assert_allclose(
                cols @ (gamma * omega), forward_kinematics(p, ph, omega, gamma), atol=1e-12
            )


def test_fields_satisfy_locked_wheel_constraint_bracket_does_not() -> None:
    p = RobotParams()
    res = controllability(p, [3])
    point = {r: p.wheel_radius, L: p.body_radius}
    for ph in (-2.0, 0.3, 1.7):
        row = np.array([-np.sin(ph + p.wheel_angles[2]), np.cos(ph + p.wheel_angles[2]), 0.2])
        for name in ("X1", "X2"):
            v = np.array(res.symbolic.vectors[name].subs(point | {phi: ph}), dtype=float).ravel()
            assert abs(row @ v) < 1e-15
        br = np.array(res.symbolic.vectors["[X1,X2]"].subs(point | {phi: ph}), dtype=float)
        assert abs(row @ br.ravel()) > 1e-4


# ------------------------------------------------------------------------------------------
# results, errors


def test_to_dict_is_json_ready() -> None:
    d = controllability(RobotParams(), [2]).to_dict()
    back = json.loads(json.dumps(d))
    assert back["failed_wheels"] == [2] and back["rank"] == 3
    assert back["brackets"] == ["[X1,X3]"] and back["brackets_needed"] == 1
    assert back["fields"][0] == "X1 = [-2*r*sin(phi)/3, 2*r*cos(phi)/3, r/(3*L)]"


@pytest.mark.parametrize(
    ("failed", "match"),
    [([0], "1..3"), ([4], "1..3"), ([1, 1], "repeat"), ([1.5], "1..3"), ([True], "1..3")],
)
def test_bad_failed_wheels_rejected(failed: list[object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        controllability(RobotParams(), failed)  # type: ignore[arg-type]


def test_bad_arguments_rejected() -> None:
    with pytest.raises(ValueError, match="max_failed"):
        analyse_modes(RobotParams(), max_failed=4)
    with pytest.raises(ValueError, match="phis"):
        numeric_check(RobotParams(), [1], phis=[0.0, float("nan")])
    with pytest.raises(ValueError, match="params"):
        controllability("robot", [1])  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------
# CLI


runner = CliRunner()


def _json(args: list[str]) -> list[dict[str, Any]]:
    res = runner.invoke(app, ["lie", "--json", *args])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_cli_json_default() -> None:
    out = _json([])
    assert [d["mode"] for d in out] == [0, 1, 2, 3, "1+2", "1+3", "2+3"]
    for d in out:
        for key in ("mode", "failed_wheels", "rank", "det_expr", "det_value", "brackets_needed"):
            assert key in d
        assert d["numeric_check"]["agrees"] is True
    assert [d["failed_wheels"] for d in out[:4]] == [[], [1], [2], [3]]
    for d in out[1:4]:
        assert d["rank"] == 3 and d["controllable"] is True and d["brackets_needed"] == 1
        assert d["det_expr"] == "4*r**4/(27*L**2)"
        assert d["det_value"] == pytest.approx(4 * 0.05**4 / (27 * 0.2**2), rel=1e-12)
    for d in out[4:]:
        assert d["rank"] < 3 and d["controllable"] is False and len(d["failed_wheels"]) == 2


def test_cli_json_geometry_options() -> None:
    out = _json(["--radius", "0.1", "--body-radius", "0.3", "--no-check"])
    assert out[3]["det_value"] == pytest.approx(4 * 0.1**4 / (27 * 0.3**2), rel=1e-12)
    assert "numeric_check" not in out[3]
    out4 = _json(["--wheels", "4"])
    assert len(out4) == 1 + 4 + 6 and out4[0]["n_wheels"] == 4
    assert [d["rank"] for d in out4] == [3] * 5 + [1] * 6  # two locked constraints: one twist
    assert [d["brackets_needed"] for d in out4[1:5]] == [1, 1, 1, 1]


def test_cli_table() -> None:
    res = runner.invoke(app, ["lie"])
    assert res.exit_code == 0, res.output
    assert "4*r**4/(27*L**2)" in res.stdout
    assert "mode 3: [X1,X2] = " in res.stdout
    assert "MISMATCH" not in res.stdout


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--wheels", "2"], "n_wheels"),
        (["--radius", "0"], "wheel_radius"),
        (["--body-radius", "-1"], "body_radius"),
        (["--radius", "nan"], "wheel_radius"),
        (["--angles", "0,0,0"], "wheel_angles"),
        (["--angles", "0,a,9"], "--angles"),
        (["--max-failed", "7"], "max_failed"),
    ],
)
def test_cli_bad_input_clear_error(args: list[str], field: str) -> None:
    res = runner.invoke(app, ["lie", *args])
    assert res.exit_code != 0
    assert "error:" in res.stderr and field in res.stderr
    assert "Traceback" not in res.output
    assert isinstance(res.exception, SystemExit)


def test_symbolic_mode_rejects_bad_wheel_sets() -> None:
    for bad in ((2, 1), (1, 1), (0,), (4,)):
        with pytest.raises(ValueError, match="failed_wheels"):
            symbolic_mode(3, bad, REGULAR3)
    with pytest.raises(ValueError, match="angles"):
        symbolic_fields(3, (0.0, 1.0))
