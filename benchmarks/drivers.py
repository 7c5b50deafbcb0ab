"""Planners of the NMPC benchmark: the package's NMPC on each solver, the same problem in do-mpc,
and a wrapper that records what every solve returned.

Each is an :class:`omnifault.sim.Planner`: the benchmark hands it to an
:class:`omnifault.sim.NMPCController`, and the package's :class:`omnifault.sim.Simulator` runs
the closed loop. Nothing here steps a plant.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from time import perf_counter
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.control import NMPC, NMPCSettings, StepInfo, is_degraded, tracking_weights
from omnifault.control.ipopt_backend import IpoptBackend
from omnifault.control.reference import shape_around_obstacles
from omnifault.model import Obstacle, ObstacleForecast, RobotParams, step_exact

FloatArray = NDArray[np.float64]

#: The solvers of the benchmark.
SOLVERS = ("sqp", "ipopt", "do-mpc")
#: Other CasADi solver choices (Gauss-Newton ``sqpmethod`` with a generic QP solver on the same
#: NLP; slow, not run by default).
ALTERNATIVES = ("sqpmethod-qrqp", "sqpmethod-osqp", "sqpmethod-qpoases")


def heading_weights(
    settings: NMPCSettings, gamma: ArrayLike, offset: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray]:
    """Stage and terminal tracking weights ``(3,), (3,)`` under the fault model ``gamma, offset``
    (the package's policy, :func:`omnifault.control.tracking_weights`)."""
    w = tracking_weights(settings, is_degraded(gamma, offset))
    return w[0].copy(), w[-1].copy()


def nmpc_on_sqpmethod(
    params: RobotParams, settings: NMPCSettings, footprint_radius: float, qpsol: str
) -> NMPC:
    """The NMPC's NLP solved by CasADi ``sqpmethod`` with the QP solver ``qpsol``."""

    def factory(fns: Any, s: NMPCSettings) -> IpoptBackend:
        return IpoptBackend(fns, s, plugin="sqpmethod", qpsol=qpsol)

    return NMPC(params, settings, footprint_radius, backend_factory=factory)


def make_planner(
    name: str, params: RobotParams, settings: NMPCSettings, footprint_radius: float
) -> Any:
    """The planner of solver ``name`` (one of :data:`SOLVERS` or :data:`ALTERNATIVES`)."""
    if name in ("sqp", "ipopt"):
        s = settings.model_copy(deep=True)
        s.solver.method = name  # type: ignore[assignment]
        return NMPC(params, s, footprint_radius)
    if name in ALTERNATIVES:
        return nmpc_on_sqpmethod(params, settings, footprint_radius, name.split("-", 1)[1])
    if name == "do-mpc":
        return DoMPCPlanner(params, settings, footprint_radius)
    raise ValueError(f"unknown solver {name!r}; allowed: {', '.join(SOLVERS + ALTERNATIVES)}")


# --------------------------------------------------------------------------- recording
@dataclass(frozen=True)
class SolveRecord:
    """What one solve returned: iterations, status, whether a fresh plan was applied, the
    largest obstacle violation of the plan [m] (0 when not reported) and whether the command
    was finite (a non-finite one is replaced by zeros before it reaches the plant)."""

    iterations: int
    status: str
    ok: bool
    plan_violation_m: float
    finite: bool


class RecordingPlanner:
    """A planner that records a :class:`SolveRecord` per solve; :meth:`reset` (called by the
    controller at the start of every mission) starts a new record."""

    def __init__(self, planner: Any) -> None:
        self.planner = planner
        self.records: list[SolveRecord] = []

    @property
    def settings(self) -> NMPCSettings:
        return self.planner.settings  # type: ignore[no-any-return]

    def reset(self) -> None:
        self.planner.reset()
        self.records = []

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        self.planner.set_obstacles(obstacles)

    def set_obstacle_forecast(self, forecast: ObstacleForecast | None) -> None:
        """Passed on (the recorded planner must take forecasts: the NMPC does)."""
        self.planner.set_obstacle_forecast(forecast)

    def make_step(
        self, x: ArrayLike, ref: ArrayLike, gamma: ArrayLike, offset: ArrayLike | None = None
    ) -> tuple[FloatArray, StepInfo]:
        u, info = self.planner.make_step(x, ref, gamma, offset)
        u = np.asarray(u, dtype=float)
        finite = bool(np.all(np.isfinite(u)))
        if not finite:
            u = np.zeros_like(u)
        viol = info.max_violation_m if math.isfinite(info.max_violation_m) else 0.0
        self.records.append(SolveRecord(info.iterations, info.status, info.ok, viol, finite))
        return u, info


# --------------------------------------------------------------------------- do-mpc
class DoMPCPlanner:
    """The benchmark's problem in do-mpc: discrete exact model, the same tracking cost with
    the same heading-weight policy, input and input-rate weights, wheel bounds, soft obstacle
    constraints with the same penalty, and the same reference shaping around obstacles; Ipopt
    with its defaults and the output silenced.

    ``StepInfo.status`` is ``converged`` when Ipopt reports success, else ``failed`` (its
    return status is in ``message``); the obstacle violation of the plan is not reported (0).

    Parameters
    ----------
    params : RobotParams
        Geometry and wheel-speed bound.
    settings : NMPCSettings
        Horizon, weights, obstacle margin, reference shaping (the NMPC's settings).
    footprint_radius : float
        Robot outline [m] added to every obstacle radius with ``settings.obstacle_margin``.
    n_obstacles : int
        Obstacle constraints of the model (fixed when it is built).
    """

    def __init__(
        self,
        params: RobotParams,
        settings: NMPCSettings,
        footprint_radius: float = 0.25,
        n_obstacles: int = 3,
    ) -> None:
        with warnings.catch_warnings():
            # do-mpc announces its optional extras (ONNX, opcua, PyTorch) on import
            warnings.simplefilter("ignore")
            import do_mpc

        self.params = params
        self.settings = settings.model_copy(deep=True)
        self.footprint_radius = float(footprint_radius)
        s = self.settings
        n = params.n_wheels
        N = s.horizon
        m = n_obstacles
        model = do_mpc.model.Model("discrete", "SX")
        q = model.set_variable("_x", "q", (3, 1))
        u = model.set_variable("_u", "u", (n, 1))
        ref = model.set_variable("_tvp", "ref", (3, 1))
        qw = model.set_variable("_tvp", "qw", (3, 1))
        gam = model.set_variable("_tvp", "gamma", (n, 1))
        off = model.set_variable("_tvp", "offset", (n, 1))
        obs = model.set_variable("_tvp", "obs", (3 * m, 1))
        model.set_rhs("q", step_exact(params, q, u, s.dt, gam, off))

        def track(qv: Any) -> Any:
            e = qv - ref
            return qw[0] * e[0] ** 2 + qw[1] * e[1] ** 2 + qw[2] * (2 - 2 * ca.cos(e[2]))

        model.set_expression("lterm", track(q) + s.input_weight * ca.dot(u, u))
        model.set_expression("mterm", track(q))
        for j in range(m):
            d = ca.sqrt((q[0] - obs[3 * j]) ** 2 + (q[1] - obs[3 * j + 1]) ** 2 + 1e-12)
            model.set_expression(f"obs{j}", obs[3 * j + 2] - d)
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = N
        mpc.settings.t_step = s.dt
        mpc.settings.store_full_solution = False
        mpc.settings.supress_ipopt_output()
        mpc.set_objective(lterm=model.aux["lterm"], mterm=model.aux["mterm"])
        mpc.set_rterm(u=s.input_rate_weight)
        umax = params.max_wheel_speed
        mpc.bounds["lower", "_u", "u"] = -umax * np.ones(n)
        mpc.bounds["upper", "_u", "u"] = umax * np.ones(n)
        for j in range(m):
            mpc.set_nl_cons(
                f"obs{j}", model.aux[f"obs{j}"], ub=0.0, soft_constraint=True,
                penalty_term_cons=s.slack_weight,
            )
        self._tvp = mpc.get_tvp_template()
        self._ref = np.zeros((N + 1, 3))
        self._qw = np.zeros((N + 1, 3))
        self._gamma = np.ones(n)
        self._offset = np.zeros(n)
        # unused slots: far away, radius 0 (always satisfied)
        self._obs = np.tile([1e6, 1e6, 0.0], (m, 1))
        self._n_active = 0

        def tvp_fun(_t: float) -> Any:
            for k in range(N + 1):
                self._tvp["_tvp", k, "ref"] = self._ref[k]
                self._tvp["_tvp", k, "qw"] = self._qw[k]
                self._tvp["_tvp", k, "gamma"] = self._gamma
                self._tvp["_tvp", k, "offset"] = self._offset
                self._tvp["_tvp", k, "obs"] = self._obs.ravel()
            return self._tvp

        mpc.set_tvp_fun(tvp_fun)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mpc.setup()
        self.mpc = mpc
        self._sides = np.zeros(m, dtype=np.int8)
        self._side_dirs = np.zeros((m, 2))
        self._plan_xy: FloatArray | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the detour sides (new mission)."""
        self.mpc.reset_history()
        self.mpc.x0 = np.zeros(3)
        self.mpc.u0 = np.zeros(self.params.n_wheels)
        self.mpc.set_initial_guess()
        self._sides[:] = 0
        self._side_dirs[:] = 0.0
        self._plan_xy = None

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        obstacles = list(obstacles)
        m = self._obs.shape[0]
        if len(obstacles) > m:
            raise ValueError(f"{len(obstacles)} obstacles given; the do-mpc model has {m} slots")
        inflate = self.footprint_radius + self.settings.obstacle_margin
        self._obs[:] = (1e6, 1e6, 0.0)
        for i, o in enumerate(obstacles):
            self._obs[i] = (o.x, o.y, o.radius + inflate)
        self._n_active = len(obstacles)
        self._sides[:] = 0
        self._side_dirs[:] = 0.0

    def make_step(
        self, x: ArrayLike, ref: ArrayLike, gamma: ArrayLike, offset: ArrayLike | None = None
    ) -> tuple[FloatArray, StepInfo]:
        t0 = perf_counter()
        s = self.settings
        xv = np.asarray(x, dtype=float)
        r = np.asarray(ref, dtype=float)
        k = self._n_active
        if s.shape_reference and k:
            r = shape_around_obstacles(
                r, self._obs[:k, :2], self._obs[:k, 2], self._sides[:k], xv[:2],
                self._plan_xy, self._side_dirs[:k], clearance=s.reference_clearance,
            )
        self._ref[:] = r
        g = np.asarray(gamma, dtype=float)
        sw, tw = heading_weights(s, g, offset)
        self._qw[:-1] = sw
        self._qw[-1] = tw
        self._gamma[:] = g
        self._offset[:] = 0.0 if offset is None else np.asarray(offset, dtype=float)
        u = np.asarray(self.mpc.make_step(xv.reshape(3, 1))).ravel()
        # the predicted positions guide the next choice of detour side, as in the NMPC
        predicted = np.asarray(self.mpc.opt_x_num["_x", :, 0, -1]).reshape(-1, 3)
        self._plan_xy = predicted[:, :2]
        st = self.mpc.solver_stats
        return u, StepInfo(
            status="converged" if st.get("success", False) else "failed",
            iterations=int(st.get("iter_count", 0)),
            solve_time_s=perf_counter() - t0,
            cost=float("nan"),
            max_violation_m=0.0,
            predicted=predicted,
            message=str(st.get("return_status", "")),
            reference=np.array(r, dtype=float),
        )
