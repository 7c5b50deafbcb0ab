"""Failed wheels of bases with more than three wheels: the held-wheel model of the controller
and the detector (the locked wheel's rolling constraint exact), the controllability check, the
second fault that leaves the base controllable, and three wheels left as they were."""

from __future__ import annotations

from itertools import combinations
from typing import Any

import casadi as ca
import numpy as np
import pytest

from omnifault.analysis import controllability
from omnifault.config import load_scenario, scenario_from_dict
from omnifault.control import NMPC, NMPCSettings
from omnifault.control.problem import mix_size, ocp_functions
from omnifault.estimation import FaultDetector
from omnifault.estimation._functions import bank_function, calibration_function
from omnifault.estimation.detector import Phase
from omnifault.model import (
    RobotParams,
    body_twist,
    controllable,
    failed_wheel_mix,
    fault_twist_map,
    held_twist_map,
    wheel_mix,
)
from omnifault.model.kinematics import se2_coefficients
from omnifault.sim import Simulator

PRESETS_4 = ("omni4-x", "omni4-plus", "mecanum4")
#: statuses of a solve whose plan is used (a plan at the iteration limit is feasible)
_SOLVED = ("converged", "iteration_limit")


def _five_wheels() -> RobotParams:
    return RobotParams.from_degrees([0, 72, 144, 216, 288])


def _geometries() -> list[RobotParams]:
    return [RobotParams(), *(RobotParams.preset(p) for p in PRESETS_4), _five_wheels()]


# ------------------------------------------------------------------------------------------
# the held-wheel model


@pytest.mark.parametrize("params", _geometries(), ids=lambda p: f"n{p.n_wheels}")
def test_held_wheels_hold_their_speeds_and_the_others_share_the_slip(params: RobotParams) -> None:
    """``xi = M a``: each held wheel's speed holds exactly; the working wheels' columns are the
    rolling-constraint map of the same wheels locked; with nothing held it is ``pinv(J)``."""
    J = params.J
    rng = np.random.default_rng(3)
    n = params.n_wheels
    np.testing.assert_allclose(held_twist_map(J), np.linalg.pinv(J), atol=1e-12)
    for k in (1, 2):
        for held in combinations(range(n), k):
            M = held_twist_map(J, list(held))
            a = rng.normal(size=n)
            xi = M @ a
            if np.linalg.matrix_rank(J[list(held)]) == k:
                np.testing.assert_allclose(J[list(held)] @ xi, a[list(held)], atol=1e-10)
            locked = fault_twist_map(params, [h + 1 for h in held])
            work = [i for i in range(n) if i not in held]
            np.testing.assert_allclose(M[:, work], locked[:, work], atol=1e-12)


@pytest.mark.parametrize("preset", PRESETS_4)
def test_wheel_mix_gives_the_held_model_through_the_least_squares_one(preset: str) -> None:
    """``body_twist(a, mix=P)`` (``pinv(J) P a``) is the held model, NumPy and CasADi alike; the
    free wheels' columns are zero; three wheels need no mix."""
    p = RobotParams.preset(preset)
    a = np.array([1.3, -0.4, 2.2, 0.7])
    for held, free in (((2,), ()), ((), (3,)), ((1,), (4,)), ((), (1, 2)), ((1, 3), ())):
        P = wheel_mix(p, held, free)
        assert P is not None
        want = held_twist_map(p.J, [h - 1 for h in held], [f - 1 for f in free]) @ a
        np.testing.assert_allclose(body_twist(p, a, mix=P), want, atol=1e-12)
        sym = ca.Function("f", [], [body_twist(p, ca.DM(a), mix=ca.DM(P))])()["o0"]
        np.testing.assert_allclose(np.asarray(sym).ravel(), want, atol=1e-12)
        for f in free:
            assert np.all(P[:, f - 1] == 0.0)
    assert wheel_mix(RobotParams(), (1,)) is None
    assert wheel_mix(p) is None
    assert failed_wheel_mix(p, np.ones(4), np.zeros(4)) is None
    g = np.array([1.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(failed_wheel_mix(p, g, np.zeros(4)), wheel_mix(p, (2,)))
    with pytest.raises(ValueError, match="held and free"):
        wheel_mix(p, (2,), (2,))


# ------------------------------------------------------------------------------------------
# controllability


@pytest.mark.parametrize("preset", ["omni3", "omni4-x", "mecanum4"])
def test_numeric_controllability_agrees_with_the_lie_analysis(preset: str) -> None:
    """:func:`controllable` (two bracket layers, numeric) against the exact SymPy analysis for
    every single and double failure, locked or free."""
    params = RobotParams.preset(preset)
    n = params.n_wheels
    for k in (1, 2):
        for wheels in combinations(range(1, n + 1), k):
            for kinds in ({"locked", "free"} if k == 1 else {"ll", "lf", "fl", "ff"}):
                free = [w for w, c in zip(wheels, kinds, strict=False) if c[0] == "f"]
                locked = [w for w in wheels if w not in free]
                exact = controllability(params, wheels, free=free).controllable
                assert controllable(params, locked, free) is exact, (wheels, kinds)


# ------------------------------------------------------------------------------------------
# the controller's model


def _plan(params: RobotParams, gamma: np.ndarray, free: tuple[int, ...] = ()) -> Any:
    mpc = NMPC(params, NMPCSettings(horizon=10, dt=0.1))
    ref = np.zeros((11, 3))
    ref[:, 0] = np.linspace(0.0, 1.0, 11)
    ref[:, 1] = np.linspace(0.0, 0.5, 11)
    ref[:, 2] = np.linspace(0.0, 0.6, 11)
    return mpc.make_step(np.zeros(3), ref, gamma, free=free)


def _twists(X: np.ndarray, dt: float) -> np.ndarray:
    """Body twists of consecutive poses (the SE(2) logarithm of each step)."""
    out = []
    for k in range(len(X) - 1):
        th = X[k + 1, 2] - X[k, 2]
        c, s = np.cos(X[k, 2]), np.sin(X[k, 2])
        d = X[k + 1, :2] - X[k, :2]
        db = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        a, b = se2_coefficients(th)
        v = np.linalg.solve(np.array([[a, -b], [b, a]]), db)
        out.append(np.r_[v, th] / dt)
    return np.array(out)


@pytest.mark.parametrize("params", _geometries(), ids=lambda p: f"n{p.n_wheels}-{p.wheel_radius}")
def test_locked_wheel_constraint_holds_in_the_controllers_model(params: RobotParams) -> None:
    """The NMPC's predicted poses with wheel 2 locked: the contact of that wheel never moves
    along its drive direction (``J_2 xi = 0`` for the twist of every predicted step), N = 3, 4,
    5, while the plan moves the robot."""
    n = params.n_wheels
    gamma = np.ones(n)
    gamma[1] = 0.0
    u, info = _plan(params, gamma)
    assert info.status in _SOLVED and u[1] == 0.0
    X = info.predicted
    assert np.linalg.norm(X[-1, :2] - X[0, :2]) > 0.05
    xi = _twists(X, 0.1)
    assert np.abs(xi).max() > 0.1
    scale = np.abs(params.J).max() * np.abs(xi).max()
    assert np.abs(xi @ params.J[1]).max() < 1e-6 * scale  # within the accepted SQP gap
    if n > 3:  # the least-squares model would let it slip
        ls = np.array([body_twist(params, w, gamma) for w in info.planned])
        assert np.abs(ls @ params.J[1]).max() > 1e-3 * scale


def test_controller_drives_on_two_free_wheels_and_stops_on_two_locked() -> None:
    p = RobotParams.preset("mecanum4")
    g = np.array([0.0, 1.0, 0.0, 1.0])
    u, info = _plan(p, g, free=(1, 3))
    assert info.status in _SOLVED and u[0] == u[2] == 0.0 and np.abs(u).max() > 0.1
    u, info = _plan(p, g, free=(1,))
    assert info.status in _SOLVED
    u, info = _plan(p, g)
    assert info.status == "uncontrollable" and np.all(u == 0.0)
    u3, info3 = _plan(RobotParams(), np.array([0.0, 1.0, 0.0]), free=(1, 3))
    assert info3.status == "uncontrollable"
    with pytest.raises(ValueError, match="free must hold wheel numbers"):
        _plan(p, g, free=(5,))


def test_three_wheels_build_the_functions_as_before() -> None:
    """Three wheels: no mix anywhere (the stage's ``offset`` is the stuck speeds alone, the
    bank and the calibration filter take no ``Mix``), so their numbers are those of the model
    without it (``benchmarks/fingerprint.py --check`` compares whole runs bit for bit)."""
    p3 = RobotParams()
    assert mix_size(p3) == 0
    assert ocp_functions(p3, 2).stage.size1_in(5) == 3
    assert "Mix" not in bank_function(p3, 6).inp_layout.slots
    assert "Mix" not in calibration_function(p3).inp_layout.slots
    p4 = RobotParams.preset("omni4-x")
    assert mix_size(p4) == 16 and ocp_functions(p4, 2).stage.size1_in(5) == 4 + 16
    assert "Mix" in bank_function(p4, 6).inp_layout.slots


# ------------------------------------------------------------------------------------------
# detector and missions


def _mission(preset: str, faults: list[dict[str, Any]], scenario: str = "paper") -> Any:
    data = load_scenario(scenario).model_dump(mode="json")
    data["robot"] = {"preset": preset}
    data["faults"] = faults
    return Simulator().run(scenario_from_dict(data), controller="fault-aware", seed=0)


@pytest.mark.parametrize("preset", ["omni4-x", "mecanum4"])
def test_locked_wheel_of_four_is_named_locked(preset: str) -> None:
    """With the least-squares model a locked wheel of four was taken for a free-spinning one
    (its filter's walking offset fitted the constrained motion better); the held model names it
    locked."""
    res = _mission(preset, [{"wheel": 2, "time": 10.0, "kind": "locked"}])
    m = res.metrics
    assert m.status == "completed" and m.detection.wheel == 2 and m.detection.kind == "locked"
    assert m.fault_case == "single"


def test_two_free_wheels_decided_and_driven_on() -> None:
    res = _mission("mecanum4", [{"wheel": 1, "time": 8.0, "kind": "free"},
                                {"wheel": 3, "time": 16.0, "kind": "free"}])  # fmt: skip
    m = res.metrics
    assert m.status == "completed" and m.waypoints_reached == m.waypoints_total
    assert m.fault_case == "double-controllable" and m.stop_after_decision_s is None
    events = [(e["wheel"], e["kind"], e["event"]) for e in m.detection.decisions]
    assert (3, "free", "second fault") in events or (1, "free", "second fault") in events


def test_two_locked_wheels_of_four_stop_at_the_decision() -> None:
    res = _mission("mecanum4", [{"wheel": 1, "time": 8.0, "kind": "locked"},
                                {"wheel": 2, "time": 16.0, "kind": "locked"}])  # fmt: skip
    m = res.metrics
    assert m.status == "uncontrollable" and m.fault_case == "double-uncontrollable"
    assert m.stop_after_decision_s is not None and m.stop_after_decision_s <= 1.0
    second = [e for e in m.detection.decisions if e["event"] == "second fault"]
    assert second and second[0]["time_s"] > 16.0


def test_detector_second_fault_phase_follows_the_analysis() -> None:
    """The phase after a second decision: ``two faults`` (status ``fault``) when the base stays
    controllable, ``uncontrollable`` otherwise; on three wheels always the latter."""
    det = FaultDetector(RobotParams.preset("omni4-x"), 0.1)
    assert det._second_phase(1, 2) is Phase.UNCONTROLLABLE  # both taken as locked
    det._free.found = True
    assert det._second_phase(1, 2) is Phase.TWO_FAULTS  # the first one spins freely
    det3 = FaultDetector(RobotParams(), 0.1)
    det3._free.found = True
    assert det3._second_phase(1, 2) is Phase.UNCONTROLLABLE
    assert Phase.TWO_FAULTS.decided and Phase.UNCONTROLLABLE.decided
    assert not Phase.ONE_FAULT.decided



def test_pair_filters_of_a_four_wheel_bank() -> None:
    """After a first decision on wheel j the pair filters of every other wheel h model j
    free-spinning with h free-spinning too or held (its parameters estimated); each competes
    with the other kind of its wheel. Three wheels have none."""
    det = FaultDetector(RobotParams.preset("omni4-x"), 0.1)
    bank = det._bank
    assert len(bank.pair_slots) == 2 * 3 and bank.B == 13
    bank.rebase(2)
    models = {bank.pair_of(k): bank.model(k) for k in bank.pair_slots}
    assert models == {(h, "free"): ((), tuple(sorted((2, h)))) for h in (1, 3, 4)} | {
        (h, "held"): ((h,), (2,)) for h in (1, 3, 4)}
    for k in bank.pair_slots:
        h, kind = bank.pair_of(k)
        (sib,) = bank.pair_siblings(k)
        assert bank.pair_of(sib) == (h, "held" if kind == "free" else "free")
        sel = list(np.flatnonzero(bank._Sel[k]) + 1)
        assert sel == ([h] if kind == "held" else [])
    assert FaultDetector(RobotParams(), 0.1)._bank.pair_slots == []


def test_a_jammed_wheel_of_four_is_given_back() -> None:
    """A wheel of four locked for 1 s, then driving again: decided, then recovered once it
    follows its command. The recovery gate reads the wheel's speed from the decided filter's
    held model: a free-spinning wheel's speed does not show in the motion of four wheels, so the
    free-spinning filter's estimate (the three-wheel gate) never followed the command."""
    res = _mission("omni4-x", [{"wheel": 1, "time": 25.0, "kind": "locked", "until": 26.0}])
    m = res.metrics
    events = [(e["event"], e["wheel"]) for e in m.detection.decisions]
    assert events[0] == ("decided", 1) and ("recovered", 1) in events
    recovered = next(e["time_s"] for e in m.detection.decisions if e["event"] == "recovered")
    assert recovered > 26.0 and m.status == "completed"
