"""The NMPC's wheel-rate limit (``RobotParams.max_wheel_accel``).

Every planned and applied command of a working wheel is within ``max_wheel_accel * dt`` of
the one before (the first of the previous command) and within the wheel bound, for both
back-ends, over random references, faults, obstacles and previous commands, across a model
change (the multistart), in a fallback, a safe stop and an uncontrollable stop; a closed
loop on the kinematic plant keeps it at every step including the fault decision; without a
limit nothing changes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from omnifault.config import load_scenario, scenario_from_dict
from omnifault.control import NMPC, NMPCSettings, SolverStatus, StepInfo
from omnifault.control.buffers import SolverBuffers
from omnifault.control.codes import IntOption, RealOption
from omnifault.control.problem import OCPFunctions, TrajectoryEvaluation
from omnifault.control.rates import braking_plan, clip_rates, max_rate
from omnifault.control.sqp_backend import SqpBackend
from omnifault.model import Fault, FaultKind, Obstacle, RobotParams, fault_vectors, mode_gamma
from omnifault.sim import Simulator

ACCEL = 25.0  # [rad/s^2]
DT = 0.1
DU = ACCEL * DT  # [rad/s per step]
TOL = 1e-9
FIXTURE = HealthCheck.function_scoped_fixture  # the module's controllers are reset per example
P = RobotParams(max_wheel_accel=ACCEL)
UMAX = P.max_wheel_speed


@pytest.fixture(scope="module")
def sqp() -> NMPC:
    return NMPC(P, NMPCSettings(horizon=15, dt=DT))


@pytest.fixture(scope="module")
def ipopt() -> NMPC:
    return NMPC(P, NMPCSettings(horizon=10, dt=DT, solver={"method": "ipopt"}))


def changes(u_prev: np.ndarray, plan: np.ndarray, working: np.ndarray) -> np.ndarray:
    """|u_k - u_{k-1}| of the working wheels, from u_{-1} = u_prev."""
    return np.abs(np.diff(np.vstack([u_prev, plan]), axis=0))[:, working]


def check_step(
    mpc: NMPC, u: np.ndarray, info: StepInfo, u_prev: np.ndarray, gamma: np.ndarray,
    raw_tol: float,
) -> None:  # fmt: skip
    """The applied command and the whole plan keep the limit and the bound; failed wheels are
    exactly zero; ``max_rate`` says the largest change; a fresh plan came out of the solver
    within the limit already (to ``raw_tol``), not only after the guard."""
    working = gamma > 1e-9
    plan = info.planned
    d = changes(u_prev, plan, working)
    assert d.max() <= DU + TOL, (info.status, info.message)
    assert np.abs(plan).max() <= UMAX
    np.testing.assert_array_equal(u, plan[0])
    assert np.all(plan[:, ~working] == 0.0)
    assert info.max_rate == pytest.approx(float(d.max()), rel=0, abs=1e-15)
    if info.ok:
        raw = changes(u_prev, mpc.backend.buffers.U, working)
        assert raw.max() <= DU + raw_tol


def fault_model(kind: str, wheel: int, partial: float, stuck: float) -> tuple[np.ndarray, ...]:
    if kind == "none":
        return np.ones(3), np.zeros(3)
    f = Fault(wheel, 0.0, FaultKind(kind), stuck if kind == "stuck" else None,
              partial if kind == "partial" else None)  # fmt: skip
    return fault_vectors([f], 3)


speeds = st.one_of(
    st.floats(-UMAX, UMAX, allow_nan=False), st.sampled_from([-UMAX, UMAX, 0.0])
)
situations = st.fixed_dictionaries({
    "x": st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-3.1, 3.1)),
    "goal": st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3.1, 3.1)),
    "path": st.booleans(),
    "kind": st.sampled_from(["none", "locked", "partial", "stuck"]),
    "wheel": st.integers(1, 3),
    "partial": st.floats(0.2, 0.8),
    "stuck": st.floats(-8.0, 8.0),
    "obstacles": st.lists(
        st.tuples(st.floats(0.0, 1.0), st.floats(-0.4, 0.4), st.floats(0.1, 0.4)), max_size=3
    ),
    "u_prev": st.tuples(speeds, speeds, speeds),
})  # fmt: skip


def run_situation(mpc: NMPC, s: dict[str, Any], raw_tol: float) -> None:
    """Reset, one healthy step from the given previous command, then two steps with the
    fault model (the first of them a model change), each checked."""
    N = mpc.N
    x = np.array(s["x"])
    goal = np.array(s["goal"]) + np.array([x[0], x[1], 0.0])
    ref = np.linspace(x, goal, N + 1) if s["path"] else goal
    along = goal[:2] - x[:2]
    mpc.reset()
    mpc.set_obstacles([Obstacle(*(x[:2] + t * along + np.array([-along[1], along[0]]) * o), r)
                       for t, o, r in s["obstacles"]])  # fmt: skip
    u_prev = np.array(s["u_prev"])
    u, info = mpc.make_step(x, ref, np.ones(3), u_prev=u_prev)
    check_step(mpc, u, info, u_prev, np.ones(3), raw_tol)
    gamma, offset = fault_model(s["kind"], s["wheel"], s["partial"], s["stuck"])
    for _ in range(2):
        u_prev = u
        u, info = mpc.make_step(x, ref, gamma, offset)
        check_step(mpc, u, info, u_prev, gamma, raw_tol)


@settings(max_examples=150, deadline=None, suppress_health_check=[FIXTURE])
@given(s=situations)
def test_sqp_plans_and_commands_keep_the_rate_limit(sqp: NMPC, s: dict[str, Any]) -> None:
    run_situation(sqp, s, raw_tol=TOL)  # the C solver clips its iterates into the limit


@settings(max_examples=25, deadline=None, suppress_health_check=[FIXTURE])
@given(s=situations)
def test_ipopt_plans_and_commands_keep_the_rate_limit(ipopt: NMPC, s: dict[str, Any]) -> None:
    run_situation(ipopt, s, raw_tol=1e-6)  # Ipopt to its tolerances, then the guard


def test_the_limit_reaches_the_compiled_solver_and_the_nlp(sqp: NMPC, ipopt: NMPC) -> None:
    core = sqp.backend.core  # type: ignore[attr-defined]
    assert core.iopt[IntOption.RATE_ON] == 1
    assert core.dopt[RealOption.DU_MAX] == pytest.approx(DU)
    assert ipopt.backend.layout.n_rate == 10 * 3  # type: ignore[attr-defined]
    free = NMPC(RobotParams(), NMPCSettings(horizon=5))
    assert free.backend.core.iopt[IntOption.RATE_ON] == 0  # type: ignore[attr-defined]
    assert free.du_max is None


def test_from_the_bound_to_the_other_bound(sqp: NMPC) -> None:
    """The reachable set ``u_prev +- du_max`` always meets the box (``|u_prev| <= umax``): from
    every wheel at its bound, a reference behind the robot turns the wheels round at the
    limit, one step of ``du_max`` at a time."""
    sqp.reset()
    u_prev = np.array([UMAX, -UMAX, UMAX])
    u, info = sqp.make_step(np.zeros(3), np.array([-3.0, 0.0, 0.0]), np.ones(3), u_prev=u_prev)
    assert info.ok
    check_step(sqp, u, info, u_prev, np.ones(3), TOL)
    assert info.max_rate == pytest.approx(DU, abs=1e-9)


def test_a_previous_command_beyond_the_bound_is_clipped_onto_it(sqp: NMPC) -> None:
    sqp.reset()
    u, info = sqp.make_step(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.ones(3),
                            u_prev=[30.0, 0.0, -25.0])  # fmt: skip
    assert "clipped onto it" in info.message
    assert info.ok
    check_step(sqp, u, info, np.array([UMAX, 0.0, -UMAX]), np.ones(3), TOL)


def test_a_failed_wheel_drops_to_zero_at_once(sqp: NMPC) -> None:
    """A dead motor has no rate to respect: its command is 0 from the fault decision on, the
    others stay within the limit."""
    sqp.reset()
    u_prev = np.array([12.0, -12.0, 12.0])
    u, info = sqp.make_step(np.zeros(3), np.array([1.0, 1.0, 0.0]), mode_gamma(2), u_prev=u_prev)
    assert u[1] == 0.0
    check_step(sqp, u, info, u_prev, mode_gamma(2), TOL)


# --- steps without a fresh solve ----------------------------------------------------------------


class FailingBackend:
    """The compiled SQP, whose solves report a QP failure while ``fail`` is set."""

    name = "failing-sqp"
    compiled = True

    def __init__(self, fns: OCPFunctions, s: NMPCSettings) -> None:
        self.inner = SqpBackend(fns, s)
        self.buffers: SolverBuffers = self.inner.buffers
        self.message = ""
        self.fail = False

    def solve(self) -> SolverStatus:
        code = self.inner.solve()
        return SolverStatus.QPFAIL if self.fail else code

    def solve_after_model_change(self, accept_gap: float) -> tuple[SolverStatus, str]:
        code, note = self.inner.solve_after_model_change(accept_gap)
        return (SolverStatus.QPFAIL if self.fail else code), note

    def shift(self) -> None:
        self.inner.shift()

    def reset(self) -> None:
        self.inner.reset()

    def evaluate(self, buffers: SolverBuffers) -> TrajectoryEvaluation:
        return self.inner.evaluate(buffers)


@pytest.fixture()
def failing() -> NMPC:
    return NMPC(P, NMPCSettings(horizon=8, dt=DT), backend_factory=FailingBackend)


def test_fallback_and_safe_stop_keep_the_limit(failing: NMPC) -> None:
    """A fallback applies the rest of the previous plan clipped into the limit from the
    command actually applied (here another one than the plan's), then brakes at the limit
    when the plan is used up (``failed``) instead of jumping to zero."""
    m, be = failing, failing.backend
    ref = np.array([2.0, 1.0, 0.0])
    u_prev = np.zeros(3)
    for _ in range(3):
        u, info = m.make_step(np.zeros(3), ref, np.ones(3))
        check_step(m, u, info, u_prev, np.ones(3), TOL)
        u_prev = u
    be.fail = True  # type: ignore[attr-defined]
    u_prev = -u_prev  # the robot reports another command than the plan's
    seen = []
    for _ in range(m.N + 8):
        u, info = m.make_step(np.zeros(3), ref, np.ones(3), u_prev=u_prev)
        seen.append(info.status)
        check_step(m, u, info, u_prev, np.ones(3), TOL)
        u_prev = u
    assert seen[0] == "fallback" and seen[-1] == "failed"
    assert "braking at the rate limit" in info.message
    np.testing.assert_array_equal(u, np.zeros(3))  # stopped by now


def test_uncontrollable_brakes_at_the_limit(sqp: NMPC) -> None:
    sqp.reset()
    u_prev = np.array([6.0, -4.0, 7.0])
    gamma = np.array([0.0, 1.0, 0.0])
    us = []
    for _ in range(5):
        u, info = sqp.make_step(np.zeros(3), np.zeros(3), gamma, u_prev=u_prev)
        assert info.status == "uncontrollable"
        check_step(sqp, u, info, u_prev, gamma, TOL)
        np.testing.assert_allclose(info.planned[:, 1], braking_plan(u_prev, DU, sqp.N)[:, 1])
        us.append(u[1])
        u_prev = u
    assert us == pytest.approx([-1.5, 0.0, 0.0, 0.0, 0.0])


def test_without_a_limit_a_stop_is_immediate() -> None:
    m = NMPC(RobotParams(), NMPCSettings(horizon=5))
    u, info = m.make_step(np.zeros(3), np.zeros(3), np.array([0.0, 1.0, 0.0]),
                          u_prev=[6.0, -4.0, 7.0])  # fmt: skip
    np.testing.assert_array_equal(u, np.zeros(3))
    assert info.max_rate == 4.0  # wheel 2 from -4 to 0 at once (the failed ones do not count)


# --- the helpers -------------------------------------------------------------------------------


@settings(max_examples=80, deadline=None)
@given(
    U=st.lists(st.tuples(speeds, speeds), min_size=1, max_size=12),
    u_prev=st.tuples(speeds, speeds),
    du=st.floats(0.01, 5.0),
)
def test_clip_rates_gives_a_plan_within_the_limit_and_the_bound(
    U: list[tuple[float, float]], u_prev: tuple[float, float], du: float
) -> None:
    plan = np.array(U)
    out = clip_rates(plan.copy(), np.array(u_prev), du)
    assert max_rate(out, np.array(u_prev)) <= du + TOL
    assert np.abs(out).max() <= UMAX
    # a plan already within the limit is left alone
    np.testing.assert_array_equal(clip_rates(out.copy(), np.array(u_prev), du), out)


# --- closed loop on the kinematic plant ----------------------------------------------------------


@pytest.fixture(scope="module")
def simulator() -> Simulator:
    return Simulator()


def paper_obstacles(wheel: int, accel: float | None) -> dict[str, Any]:
    d = load_scenario("paper-obstacles").model_dump(mode="json")
    d["faults"] = [{"wheel": wheel, "time": 10.0, "kind": "locked"}]
    d["robot"]["max_wheel_accel"] = accel
    return d


@pytest.mark.parametrize("wheel", [1, 3])
def test_locked_wheel_mission_keeps_the_limit_at_every_step(
    simulator: Simulator, wheel: int
) -> None:
    """The built-in obstacle mission with a wheel locking at 10 s and a 25 rad/s^2 limit (the
    kinematic plant's motors have the same): it completes, and no applied command of a
    working wheel changes by more than 2.5 rad/s per step, from the start at rest through
    the fault decision (without the limit the decision step jumps 2.9 rad/s with wheel 1)."""
    res = simulator.run(paper_obstacles(wheel, ACCEL))
    assert res.metrics.status == "completed"
    assert res.metrics.waypoints_reached == res.metrics.waypoints_total
    u = res.omega_cmd
    working = res.model_gamma > 1e-9
    du = np.abs(np.diff(u, axis=0, prepend=np.zeros((1, 3))))
    assert du[working].max() <= DU + TOL
    k_dec = int(np.argmax(~working[:, wheel - 1]))
    assert k_dec > 100  # decided after the onset at step 100
    assert du[k_dec, working[k_dec]].max() <= DU + TOL
    # the failed wheel gets nothing from the plan, only the detector's recovery probe for a
    # while after the decision (held to the same limit), then nothing
    assert du[:, wheel - 1].max() <= DU + TOL
    probe_end = k_dec + int(round(res.mission.estimator.recovery_window_s / res.dt)) + 1
    assert np.all(u[probe_end:, wheel - 1] == 0.0)
    assert not {"fallback", "failed"} & set(res.solver_status)


def test_without_a_limit_the_mission_is_unchanged(simulator: Simulator) -> None:
    """Commands of the built-in obstacle mission without a limit, as recorded: the rate rows are
    off. (Recorded again when the detector became calibration-aware: its estimates, and so the
    plans, changed, and it decides the locked wheel at 10.8 s instead of 10.3 s.) The mission
    runs passive (``navigator.probing: off``): probing on its first leg, where wheel 1 is blind,
    changes the commands there by design (tests/test_mission_probe.py)."""
    data = load_scenario("paper-obstacles").model_dump(mode="json")
    data["navigator"] = {**(data.get("navigator") or {}), "probing": "off"}
    res = simulator.run(scenario_from_dict(data))
    u = res.omega_cmd
    assert u.shape == (384, 3)
    recorded = {
        0: [0.5526213380442418, -2.44209664127525, 2.2216955906710334],
        102: [6.9899894347800435, -4.953007468932269, -2.5137853993002355],
        103: [6.688021678205463, -5.142832707851186, -2.244538984148204],
        250: [5.858121316876461, -2.857355377963442, 0.0],
        383: [4.234725545493514, -4.056568094640947, 0.0],
    }
    for k, row in recorded.items():
        np.testing.assert_allclose(u[k], row, rtol=1e-9, atol=1e-9)
    assert float(np.abs(u).sum()) == pytest.approx(4956.501510842399, rel=1e-9)


def test_the_simulator_keeps_one_controller_per_limit(simulator: Simulator) -> None:
    s = NMPCSettings(horizon=5)
    free = simulator.nmpc_for(RobotParams(), s, 0.25)
    limited = simulator.nmpc_for(RobotParams(max_wheel_accel=ACCEL), s, 0.25)
    assert free is not limited
    assert (free.du_max, limited.du_max) == (None, pytest.approx(DU))
    assert simulator.nmpc_for(RobotParams(max_wheel_accel=ACCEL), s, 0.25) is limited
