"""Unit tests of the fault-aware NMPC (cost, constraints, faults, warm start, robustness)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omnifault.control import (
    NMPC,
    STATUSES,
    Backend,
    NMPCSettings,
    SolverBuffers,
    SolverStatus,
    is_degraded,
    tracking_weights,
)
from omnifault.control.codes import Info, IntOption
from omnifault.control.ipopt_backend import IpoptBackend
from omnifault.model import Obstacle, RobotParams, clearance, mode_gamma, step_exact

P = RobotParams()


@pytest.fixture(scope="module")
def mpc() -> NMPC:
    return NMPC(P, NMPCSettings())


@pytest.fixture(scope="module")
def short() -> NMPC:
    """N = 3 with a terminal set, for hand-computed values."""
    return NMPC(P, NMPCSettings(horizon=3, terminal_set_radius=0.5))


# --- cost and constraints as written --------------------------------------------------------


@pytest.mark.parametrize("compiled", [False, True])
def test_cost_and_constraints_hand_computed(short: NMPC, compiled: bool) -> None:
    """Pure rotation (all wheels at c rad/s): phi_k = k r c dt / L, position fixed at 0.

    Reference (1, 0, 0); obstacle (0.3, 0, 0.2) inflated to 0.2 + 0.25 + 0.05 = 0.5 m, so every
    predicted state x_1..x_3 violates it by 0.2 m; the terminal set (radius 0.5 about the last
    reference point, 1 m away) is violated by 0.5 m.
    """
    s = short.settings
    short.set_obstacles([Obstacle(0.3, 0.0, 0.2)])
    c = 4.0
    U = np.full((3, 3), c)
    u_prev = np.array([1.0, 2.0, 3.0])
    ref = np.tile([1.0, 0.0, 0.0], (4, 1))
    out = short.evaluate(np.zeros(3), U, ref, np.ones(3), u_prev=u_prev, compiled=compiled)
    w = P.wheel_radius * c / P.body_radius  # yaw rate of equal wheel speeds [rad/s]
    Q, Qt = s.state_weight, s.terminal_weight
    J = 0.0
    for k in range(3):  # stage cost: (q - r)^T Q (q - r) with the heading on the circle
        e_phi = k * w * s.dt
        J += Q[0] * 1.0 + Q[2] * (2.0 - 2.0 * math.cos(e_phi)) + s.input_weight * 3 * c**2
    J += s.input_rate_weight * float(np.sum((c - u_prev) ** 2))  # only u_0 - u_prev differs
    J += Qt[0] * 1.0 + Qt[2] * (2.0 - 2.0 * math.cos(3 * w * s.dt))
    J += s.slack_weight * (3 * 0.2 + 0.5)  # exact L1 penalties
    assert out["cost"] == pytest.approx(J, rel=1e-9, abs=1e-6)
    assert out["max_violation_m"] == pytest.approx(0.2, abs=1e-6)
    assert out["terminal_violation_m"] == pytest.approx(0.5, abs=1e-6)
    short.set_obstacles([])


def test_heading_error_is_periodic(short: NMPC) -> None:
    """A heading error of 2 pi costs nothing; +e and -e cost the same."""
    U = np.zeros((3, 3))
    base = np.tile([0.0, 0.0, 0.0], (4, 1))
    j0 = short.evaluate(np.zeros(3), U, base, np.ones(3))["cost"]
    jwrap = short.evaluate(np.array([0.0, 0.0, 2 * math.pi]), U, base, np.ones(3))["cost"]
    jp = short.evaluate(np.array([0.0, 0.0, 0.3]), U, base, np.ones(3))["cost"]
    jm = short.evaluate(np.array([0.0, 0.0, -0.3]), U, base, np.ones(3))["cost"]
    assert jwrap == pytest.approx(j0, abs=1e-9)
    assert jp == pytest.approx(jm, rel=1e-12)
    assert jp > j0 + 1e-3


def test_prediction_follows_the_exact_model_with_offset(mpc: NMPC) -> None:
    """Gamma (partial) and stuck offsets are parameters: the plan is the model's rollout."""
    mpc.reset()
    mpc.set_obstacles([])
    gamma = np.array([0.5, 1.0, 0.0])
    offset = np.array([0.0, 0.0, 2.0])
    x = np.array([0.1, -0.2, 0.4])
    u, info = mpc.make_step(x, np.array([1.0, 0.5, 0.4]), gamma, offset)
    assert info.ok
    q = x.copy()
    for k in range(mpc.N):
        q = step_exact(P, q, info.planned[k], mpc.dt, gamma, offset)
        np.testing.assert_allclose(info.predicted[k + 1], q, atol=1e-5)
    assert u[2] == 0.0


# --- heading wrap ---------------------------------------------------------------------------


def test_heading_wrap_no_full_turn(mpc: NMPC) -> None:
    """Reference +179 deg, robot -179 deg: turn 2 deg through +-180, not 358 deg back."""
    mpc.reset()
    mpc.set_obstacles([])
    x = np.array([0.0, 0.0, math.radians(-179.0)])
    ref = np.array([0.0, 0.0, math.radians(179.0)])
    u, info = mpc.make_step(x, ref, mode_gamma(0))
    assert info.status == "converged"
    yaw_rate = (P.wheel_radius * P.S_body_pinv @ u)[2]
    assert yaw_rate < 0.0  # decreasing phi: -179 -> -181 deg (= +179)
    final = math.degrees(info.predicted[-1, 2])
    assert final == pytest.approx(-181.0, abs=0.5)
    assert np.all(np.abs(np.degrees(np.diff(info.predicted[:, 2]))) < 2.5)
    # closed loop: the heading settles at -181 deg and never sweeps the long way round
    q = x.copy()
    mpc.reset()
    for _ in range(40):
        u, info = mpc.make_step(q, ref, mode_gamma(0))
        q = step_exact(P, q, u, mpc.dt)
        assert math.degrees(q[2]) < -178.9
    assert math.degrees(q[2]) == pytest.approx(-181.0, abs=0.2)


# --- fault awareness ------------------------------------------------------------------------


@pytest.mark.parametrize("mode", [1, 2, 3])
def test_failed_wheel_command_exactly_zero(mpc: NMPC, mode: int) -> None:
    mpc.reset()
    mpc.set_obstacles([Obstacle(1.0, 0.1, 0.2)])
    q = np.zeros(3)
    for _ in range(15):
        u, info = mpc.make_step(q, np.array([2.0, 0.0, 0.0]), mode_gamma(mode))
        assert info.ok
        assert u[mode - 1] == 0.0
        assert np.all(info.planned[:, mode - 1] == 0.0)
        assert np.any(np.abs(u) > 0.1)  # the other wheels do drive
        q = step_exact(P, q, u, mpc.dt, mode_gamma(mode))
    mpc.set_obstacles([])


def test_two_failed_wheels_uncontrollable(mpc: NMPC) -> None:
    mpc.reset()
    u, info = mpc.make_step(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    assert info.status == "uncontrollable"
    assert np.all(u == 0.0)
    assert info.iterations == 0
    assert info.predicted.shape == (mpc.N + 1, 3)
    np.testing.assert_allclose(info.predicted, 0.0)


def test_switching_mode_needs_no_rebuild(mpc: NMPC) -> None:
    lib = mpc.backend.core.lib  # type: ignore[attr-defined]
    for mode in (0, 1, 2, 3, 0):
        _, info = mpc.make_step(np.zeros(3), np.array([0.5, 0.2, 0.0]), mode_gamma(mode))
        assert info.ok
    assert mpc.backend.core.lib is lib  # type: ignore[attr-defined]
    # a second controller of the same geometry loads the cached library
    again = NMPC(P, NMPCSettings(horizon=12))
    assert again.backend.build.compiled is False  # type: ignore[attr-defined]


def test_four_wheel_robot() -> None:
    p4 = RobotParams.regular(4)
    m4 = NMPC(p4, NMPCSettings(horizon=15, max_obstacles=2))
    q = np.zeros(3)
    g = np.array([1.0, 0.0, 1.0, 1.0])
    for _ in range(30):
        u, info = m4.make_step(q, np.array([0.6, 0.3, 0.0]), g)
        assert info.ok and u.shape == (4,) and u[1] == 0.0
        q = step_exact(p4, q, u, m4.dt, g)
    assert np.hypot(q[0] - 0.6, q[1] - 0.3) < 0.05


# --- warm start -----------------------------------------------------------------------------


def test_warm_start_equals_cold_start() -> None:
    """At a step of a closed loop, the warm-started solution equals a cold solve of the very
    same problem (same pose, reference, previous command) and the Ipopt solution."""
    s = NMPCSettings(solver={"tol_step_u": 1e-5, "tol_step_x": 1e-6})
    obstacles = [Obstacle(1.2, 0.1, 0.3)]
    warm = NMPC(P, s)
    warm.set_obstacles(obstacles)
    cold = NMPC(P, s)
    cold.set_obstacles(obstacles)
    ipopt = NMPC(
        P, s.model_copy(update={"solver": s.solver.model_copy(update={"method": "ipopt"})})
    )
    ipopt.set_obstacles(obstacles)
    q = np.zeros(3)
    u_prev = np.zeros(3)
    ref = np.array([2.5, 0.0, 0.0])
    for k in range(18):
        u, info_w = warm.make_step(q, ref, mode_gamma(0))
        if k in (6, 17):
            cold.reset()
            ipopt.reset()
            uc, info_c = cold.make_step(q, ref, mode_gamma(0), u_prev=u_prev)
            ui, info_i = ipopt.make_step(q, ref, mode_gamma(0), u_prev=u_prev)
            assert info_w.status == info_c.status == "converged"
            assert info_w.iterations < info_c.iterations
            np.testing.assert_allclose(u, uc, atol=5e-3)
            np.testing.assert_allclose(info_w.predicted, info_c.predicted, atol=1e-3)
            np.testing.assert_allclose(u, ui, atol=5e-3)
            assert info_w.cost == pytest.approx(info_i.cost, rel=1e-4)
        u_prev = u
        q = step_exact(P, q, u, s.dt)


# --- soft constraints -----------------------------------------------------------------------


def test_squeezed_start_is_handled_and_reported(mpc: NMPC) -> None:
    """Start between two obstacles whose inflated discs overlap the robot: the hard problem is
    infeasible for the first steps; the soft constraint keeps it solvable, reports the
    violation and the plan leaves the overlap."""
    obstacles = [Obstacle(-0.45, 0.0, 0.2), Obstacle(0.45, 0.0, 0.2)]
    mpc.reset()
    mpc.set_obstacles(obstacles)
    q = np.zeros(3)
    ref = np.array([0.0, 1.5, 0.0])
    u, info = mpc.make_step(q, ref, mode_gamma(0))
    assert info.ok
    assert np.all(np.isfinite(u))
    assert info.max_violation_m > 0.01  # reported, not hidden
    margin = mpc.settings.obstacle_margin
    c = clearance(info.predicted, obstacles, mpc.footprint_radius) - margin
    assert c[1].min() < 0.0
    assert c[-1].min() >= -1e-4  # the end of the plan is out of the squeeze
    for _ in range(20):
        u, info = mpc.make_step(q, ref, mode_gamma(0))
        assert info.ok
        q = step_exact(P, q, u, mpc.dt)
    assert clearance(q, obstacles, mpc.footprint_radius).min() > 0.0
    mpc.set_obstacles([])


def test_terminal_set_is_soft_and_reported() -> None:
    m = NMPC(P, NMPCSettings(horizon=10, terminal_set_radius=0.05))
    u, info = m.make_step(np.zeros(3), np.array([0.4, 0.0, 0.0]), mode_gamma(0))
    assert info.ok
    assert info.terminal_violation_m <= 1e-4  # reachable in 1 s: the plan ends inside the set
    assert np.hypot(*(info.predicted[-1, :2] - [0.4, 0.0])) <= 0.05 + 1e-4
    # 5 m away is out of reach in 1 s (about 1 m/s top speed): violated, reported, solved
    m.reset()
    u, info = m.make_step(np.zeros(3), np.array([5.0, 0.0, 0.0]), mode_gamma(0))
    assert info.ok
    reach = np.hypot(*info.predicted[-1, :2])
    assert info.terminal_violation_m == pytest.approx(5.0 - reach - 0.05, abs=1e-3)
    assert info.terminal_violation_m > 3.0


def test_more_obstacles_than_slots_accepted(mpc: NMPC) -> None:
    """Nine obstacles for eight slots: accepted; the one out of reach is not considered."""
    obstacles = [Obstacle(1.0 + 0.3 * i, 2.0, 0.1) for i in range(8)] + [Obstacle(60, 0, 0.1)]
    mpc.reset()
    mpc.set_obstacles(obstacles)
    assert len(mpc.obstacles) == 9
    u, info = mpc.make_step(np.zeros(3), np.array([1.0, 0.0, 0.0]), mode_gamma(0))
    assert info.ok
    assert (info.obstacles_considered, info.obstacles_dropped) == (8, 0)
    with pytest.raises(ValueError, match=r"obstacles\[0\]"):
        mpc.set_obstacles([(1.0, 2.0, 0.3)])  # type: ignore[list-item]
    mpc.set_obstacles([])


# --- robustness -----------------------------------------------------------------------------


def test_fallback_then_safe_stop() -> None:
    m = NMPC(P, NMPCSettings(horizon=10))
    q = np.zeros(3)
    for _ in range(5):
        u, info = m.make_step(q, np.array([1.0, 0.0, 0.0]), mode_gamma(0))
        q = step_exact(P, q, u, m.dt)
    plan = info.planned.copy()
    # cripple the solver: one iteration, and no unconverged iterate is acceptable
    m.backend.core.iopt[IntOption.MAXSQP] = 1  # type: ignore[attr-defined]
    m.settings.solver.accept_gap = 1e-300
    far = np.array([-3.0, 2.0, 1.0])
    statuses = []
    for k in range(12):
        u, info = m.make_step(q, far, mode_gamma(0))
        statuses.append(info.status)
        assert np.all(np.isfinite(u))
        if info.status == "fallback":
            np.testing.assert_allclose(u, plan[k + 1])
        else:
            assert info.status == "failed"
            assert np.all(u == 0.0)
    assert statuses[0] == "fallback"
    assert statuses[-1] == "failed"
    assert "fallback" in STATUSES and "failed" in STATUSES


@settings(max_examples=25, deadline=None)
@given(
    x=st.tuples(*[st.floats(-50, 50)] * 2, st.floats(-40, 40)),
    r=st.tuples(*[st.floats(-50, 50)] * 2, st.floats(-40, 40)),
    mode=st.integers(0, 3),
    partial=st.floats(0.0, 1.0),
    stuck=st.floats(-20.0, 20.0),
)
def test_never_nan(mpc: NMPC, x, r, mode, partial, stuck) -> None:  # type: ignore[no-untyped-def]
    mpc.set_obstacles([Obstacle(1.0, 1.0, 0.4), Obstacle(-2.0, 0.5, 0.3)])
    g = mode_gamma(mode)
    g[np.flatnonzero(g == 1.0)[0]] = partial  # one more wheel partially (or fully) lost
    offset = np.zeros(3)
    if mode:
        offset[mode - 1] = stuck
    u, info = mpc.make_step(np.array(x), np.array(r), g, offset)
    assert np.all(np.isfinite(u))
    assert np.all(np.abs(u) <= P.max_wheel_speed + 1e-9)
    assert info.status in STATUSES
    if mode:
        assert u[mode - 1] == 0.0
    assert np.all(np.isfinite(info.predicted))


# --- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"horizon": 0}, "horizon"),
        ({"horizon": -3}, "horizon"),
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"state_weight": [10.0, -1.0, 1.0]}, "state_weight"),
        ({"state_weight": [10.0, 10.0, 0.0]}, "state_weight"),
        ({"state_weight": [10.0, 10.0]}, "state_weight"),
        ({"terminal_weight": [1.0, 1.0, -0.1]}, "terminal_weight"),
        ({"input_weight": 0.0}, "input_weight"),
        ({"input_rate_weight": -1.0}, "input_rate_weight"),
        ({"slack_weight": -5.0}, "slack_weight"),
        ({"obstacle_margin": float("inf")}, "obstacle_margin"),
        ({"reference": "spline"}, "reference"),
        ({"max_obstacles": -1}, "max_obstacles"),
        ({"solver": {"method": "qp"}}, "method"),
        ({"solver": {"max_iter": 0}}, "max_iter"),
        ({"horizont": 30}, "horizont"),
        # strict: no coercion
        ({"horizon": 30.0}, "horizon"),
        ({"horizon": "30"}, "horizon"),
        ({"dt": True}, "dt"),
        ({"max_obstacles": 1.5}, "max_obstacles"),
        ({"shape_reference": 1}, "shape_reference"),
        ({"state_weight": (10.0, 10.0, 0.5)}, "state_weight"),
        ({"solver": {"max_iter": 20.0}}, "max_iter"),
        ({"solver": {"tol_mu": "1e-7"}}, "tol_mu"),
        ({"solver": {"constraint_curvature": 0}}, "constraint_curvature"),
    ],
)
def test_bad_settings_refused(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        NMPCSettings(**kwargs)


def test_settings_take_an_int_for_a_float_and_a_mapping_for_the_solver() -> None:
    s = NMPCSettings(dt=1, slack_weight=500, solver={"accept_gap": 1})
    assert isinstance(s.dt, float) and s.dt == 1.0
    assert isinstance(s.solver.accept_gap, float)
    with pytest.raises(ValueError, match="horizon"):
        s.horizon = 12.0  # type: ignore[assignment]


def test_bad_step_input_refused(mpc: NMPC) -> None:
    g = mode_gamma(0)
    with pytest.raises(ValueError, match="ref must be finite"):
        mpc.make_step(np.zeros(3), np.array([np.nan, 0.0, 0.0]), g)
    bad = np.zeros((mpc.N + 1, 3))
    bad[5, 2] = np.inf
    with pytest.raises(ValueError, match="ref must be finite"):
        mpc.make_step(np.zeros(3), bad, g)
    with pytest.raises(ValueError, match=r"ref must have shape"):
        mpc.make_step(np.zeros(3), np.zeros((4, 3)), g)
    with pytest.raises(ValueError, match="x must be finite"):
        mpc.make_step(np.array([0.0, np.nan, 0.0]), np.zeros(3), g)
    with pytest.raises(ValueError, match=r"gamma must have 3 entries, got 2"):
        mpc.make_step(np.zeros(3), np.zeros(3), np.ones(2))
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\]"):
        mpc.make_step(np.zeros(3), np.zeros(3), np.array([1.0, 1.5, 1.0]))
    with pytest.raises(ValueError, match="offset must be finite"):
        mpc.make_step(np.zeros(3), np.zeros(3), g, np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="footprint_radius"):
        NMPC(P, NMPCSettings(), footprint_radius=-0.1)


def test_without_a_compiler_falls_back_to_ipopt(monkeypatch, tmp_path) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("CC", "no-such-compiler-here")
    monkeypatch.setenv("OMNIFAULT_CACHE_DIR", str(tmp_path))
    with pytest.warns(RuntimeWarning, match="falling back to solver.method='ipopt'"):
        m = NMPC(P, NMPCSettings(horizon=8))
    assert m.solver_name == "ipopt"
    u, info = m.make_step(np.zeros(3), np.array([0.5, 0.0, 0.0]), mode_gamma(1))
    assert info.status == "converged" and u[0] == 0.0


# --- back-ends ------------------------------------------------------------------------------


class Recording:
    """A back-end that delegates to the Ipopt one and records what the controller asks."""

    compiled = False

    def __init__(self, fns, settings) -> None:  # type: ignore[no-untyped-def]
        self.inner = IpoptBackend(fns, settings)
        self.name = "recording"
        self.buffers = self.inner.buffers
        self.calls: list[str] = []

    @property
    def message(self) -> str:
        return self.inner.message

    def solve(self) -> SolverStatus:
        self.calls.append("solve")
        return self.inner.solve()

    def solve_after_model_change(self, accept_gap: float) -> tuple[SolverStatus, str]:
        self.calls.append("after_model_change")
        return self.inner.solve(), "recorded restart"

    def shift(self) -> None:
        self.calls.append("shift")
        self.inner.shift()

    def reset(self) -> None:
        self.calls.append("reset")
        self.inner.reset()

    def evaluate(self, buffers):  # type: ignore[no-untyped-def]
        return self.inner.evaluate(buffers)


def test_a_backend_plugs_in_through_the_factory() -> None:
    made: list[Recording] = []

    def factory(fns, settings):  # type: ignore[no-untyped-def]
        made.append(Recording(fns, settings))
        return made[-1]

    m = NMPC(P, NMPCSettings(horizon=8), backend_factory=factory)
    (rec,) = made
    assert isinstance(rec, Backend) and m.backend is rec and m.solver_name == "recording"
    q = np.zeros(3)
    for k in range(3):
        u, info = m.make_step(q, np.array([0.5, 0.0, 0.0]), mode_gamma(0 if k < 2 else 1))
        assert info.ok
        q = step_exact(P, q, u, m.dt, mode_gamma(0 if k < 2 else 1))
    # cold solve, then shift + solve, then the fault: shift + the model-change solve
    assert rec.calls == ["reset", "solve", "shift", "solve", "shift", "after_model_change"]
    assert info.message == "recorded restart"
    with pytest.raises(ValueError, match="compiled=True needs a back-end with a compiled model"):
        m.evaluate(np.zeros(3), np.zeros((8, 3)), np.zeros(3), mode_gamma(0), compiled=True)


def test_a_backend_of_other_dimensions_is_refused() -> None:
    def factory(fns, settings):  # type: ignore[no-untyped-def]
        return IpoptBackend(fns, settings.model_copy(update={"horizon": 5}))

    with pytest.raises(ValueError, match=r"buffers of \(N, nx, nu, M\) = \(5, 6, 3, 8\)"):
        NMPC(P, NMPCSettings(horizon=8), backend_factory=factory)


def test_both_backends_speak_the_same_protocol(mpc: NMPC) -> None:
    ipopt = NMPC(P, NMPCSettings(solver={"method": "ipopt"}))
    for b in (mpc.backend, ipopt.backend):
        assert isinstance(b, Backend)
        assert isinstance(b.buffers, SolverBuffers)
        # no ctypes state in the shared buffers or the Ipopt back-end
        assert not any("ctypes" in c.__module__ for c in type(b).__mro__)
    ipopt.backend.buffers.x0[:3] = [0.0, 0.0, 0.0]
    ipopt.backend.buffers.qw[:] = 1.0
    ipopt.backend.buffers.ref[:, 0] = 0.5
    code = ipopt.backend.solve()
    assert type(code) is SolverStatus and code == SolverStatus.CONVERGED
    assert ipopt.backend.buffers.info[Info.STATUS] == SolverStatus.CONVERGED


# --- the heading-weight policy --------------------------------------------------------------


def test_tracking_weights_release_the_heading_while_degraded() -> None:
    s = NMPCSettings(horizon=3, state_weight=[4.0, 5.0, 2.0], terminal_weight=[7.0, 8.0, 3.0],
                     fault_heading_scale=0.25)  # fmt: skip
    healthy = tracking_weights(s, False)
    degraded = tracking_weights(s, True)
    np.testing.assert_array_equal(healthy, [[4, 5, 2], [4, 5, 2], [4, 5, 2], [7, 8, 3]])
    np.testing.assert_array_equal(degraded, [[4, 5, 0.5]] * 3 + [[7, 8, 0.75]])
    assert not is_degraded(np.ones(3), np.zeros(3))
    assert is_degraded(np.array([1.0, 0.999, 1.0]))
    assert is_degraded(np.ones(3), np.array([0.0, 0.0, -0.5]))  # a stuck wheel at full gamma


def test_the_controller_tracks_with_the_policy_weights(mpc: NMPC) -> None:
    mpc.reset()
    mpc.set_obstacles([])
    b = mpc.backend.buffers
    mpc.make_step(np.zeros(3), np.array([0.5, 0.0, 0.0]), mode_gamma(0))
    np.testing.assert_array_equal(b.qw, tracking_weights(mpc.settings, False))
    mpc.make_step(np.zeros(3), np.array([0.5, 0.0, 0.0]), np.ones(3), np.array([0, 0, 1.0]))
    np.testing.assert_array_equal(b.qw, tracking_weights(mpc.settings, True))
