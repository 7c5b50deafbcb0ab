"""Fault-aware nonlinear MPC with soft obstacle avoidance (paper section IV, eq. 16-22).

The problem is declared and compiled once (:class:`NMPC` constructor); each
:meth:`NMPC.make_step` only writes parameters (pose, reference, fault vectors, obstacles,
weights) into the compiled solver and warm-starts it from the shifted previous primal and
dual solution.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.control import native as nat
from omnifault.control.backends import IpoptBackend, SqpBackend, evaluate_trajectory
from omnifault.control.problem import OCPFunctions, ocp_functions
from omnifault.control.reference import shape_around_obstacles
from omnifault.control.settings import NMPCSettings
from omnifault.model import Obstacle, RobotParams, step_exact
from omnifault.model.validation import check_gamma, check_vector

FloatArray = NDArray[np.float64]

#: Statuses of :class:`StepInfo`.
STATUSES = ("converged", "iteration_limit", "fallback", "failed", "uncontrollable")

#: ``gamma_j`` at or below this is a completely failed wheel (its command is fixed to zero).
FAILED_GAMMA = 1e-9

#: Position of unused obstacle slots (far away; their rows are disabled anyway).
_FAR = 1e4


@dataclass
class StepInfo:
    """Outcome of one :meth:`NMPC.make_step`.

    Attributes
    ----------
    status : str
        ``converged``, ``iteration_limit`` (applied, not fully converged), ``fallback`` (the
        shifted previous plan was applied), ``failed`` (safe stop: zero command) or
        ``uncontrollable`` (two or more failed wheels: zero command, no solve).
    iterations : int
        SQP (or Ipopt) iterations.
    solve_time_s : float
        Wall time of the step [s].
    cost : float
        Cost of the predicted plan (eq. 18 + rate term + L1 penalty).
    max_violation_m : float
        Largest obstacle-constraint violation along the predicted horizon [m] (the soft
        constraint's slack; 0 when the plan keeps every clearance).
    predicted : ndarray, shape (N+1, 3)
        Predicted poses.
    message : str
        Details (solver status, why a fallback happened).
    planned : ndarray, shape (N, n)
        Planned wheel-speed commands.
    qp_iterations : int
        Interior-point iterations summed over the SQP iterations.
    max_gap : float
        Largest dynamics defect of the plan.
    terminal_violation_m : float
        Violation of the optional terminal set [m].
    reference : ndarray, shape (N+1, 3)
        The reference the controller tracked (after shaping around obstacles).
    """

    status: str
    iterations: int
    solve_time_s: float
    cost: float
    max_violation_m: float
    predicted: FloatArray
    message: str = ""
    planned: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    qp_iterations: int = 0
    max_gap: float = 0.0
    terminal_violation_m: float = 0.0
    reference: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def ok(self) -> bool:
        """A fresh plan was applied (converged or iteration limit)."""
        return self.status in ("converged", "iteration_limit")


class NMPC:
    """Fault-aware NMPC for an N-wheel omni base.

    Parameters
    ----------
    params : RobotParams
        Geometry and wheel-speed bound (``params.max_wheel_speed``) of the model.
    settings : NMPCSettings, optional
        Horizon, weights, solver options; defaults if omitted.
    footprint_radius : float
        Robot footprint [m] added to each obstacle radius (with ``settings.obstacle_margin``).

    Examples
    --------
    >>> from omnifault.model import RobotParams, mode_gamma
    >>> mpc = NMPC(RobotParams(), NMPCSettings(horizon=10))
    >>> u, info = mpc.make_step(np.zeros(3), np.array([0.5, 0.0, 0.0]), mode_gamma(0))
    >>> info.status, u.shape
    ('converged', (3,))
    """

    def __init__(
        self,
        params: RobotParams,
        settings: NMPCSettings | None = None,
        footprint_radius: float = 0.25,
    ) -> None:
        if not isinstance(params, RobotParams):
            raise ValueError(f"params must be a RobotParams, got {type(params).__name__}")
        if settings is None:
            settings = NMPCSettings()
        elif isinstance(settings, dict):
            settings = NMPCSettings(**settings)
        if not isinstance(settings, NMPCSettings):
            raise ValueError(f"settings must be NMPCSettings, got {type(settings).__name__}")
        if (
            isinstance(footprint_radius, bool)
            or not isinstance(footprint_radius, int | float)
            or not math.isfinite(footprint_radius)
            or footprint_radius < 0
        ):
            raise ValueError(
                f"footprint_radius must be a finite number >= 0 m, got {footprint_radius!r}"
            )
        self.params = params
        self.settings = settings.model_copy(deep=True)
        self.footprint_radius = float(footprint_radius)
        self.N = self.settings.horizon
        self.n = params.n_wheels
        self.functions: OCPFunctions = ocp_functions(params, self.settings.max_obstacles)
        self.backend: Any
        self.build_message = ""
        if self.settings.solver.method == "sqp":
            try:
                self.backend = SqpBackend(self.functions, self.settings)
            except nat.CompilerUnavailable as exc:
                warnings.warn(
                    f"{exc}; falling back to solver.method='ipopt' (slower)",
                    RuntimeWarning,
                    stacklevel=2,
                )
                self.settings.solver.method = "ipopt"
                self.backend = IpoptBackend(self.functions, self.settings)
                self.build_message = str(exc)
        else:
            self.backend = IpoptBackend(self.functions, self.settings)
        self._obstacles: list[Obstacle] = []
        b = self.backend
        b.obs[:] = (_FAR, _FAR, 0.0)
        b.obs_on[:] = 0
        b.term[:] = 0.0
        if self.settings.terminal_set_radius is not None:
            b.term[2] = self.settings.terminal_set_radius
        self._stage_w = np.asarray(self.settings.state_weight, dtype=float)
        self._term_w = np.asarray(self.settings.terminal_weight, dtype=float)
        self._qw_healthy = self._weights(False)
        self._qw_degraded = self._weights(True)
        self._ref = np.zeros((self.N + 1, 3))
        self.reset()

    # ------------------------------------------------------------------------------------
    @property
    def horizon(self) -> int:
        return self.N

    @property
    def dt(self) -> float:
        return self.settings.dt

    @property
    def obstacles(self) -> list[Obstacle]:
        return list(self._obstacles)

    @property
    def solver_name(self) -> str:
        """``'sqp'`` (compiled structured SQP) or ``'ipopt'``."""
        return str(self.backend.name)

    def _weights(self, degraded: bool) -> FloatArray:
        """Diagonal tracking weights per stage (last row: terminal); the heading weights are
        scaled by ``fault_heading_scale`` while a wheel is degraded."""
        sw = self._stage_w.copy()
        tw = self._term_w.copy()
        if degraded:
            sw[2] *= self.settings.fault_heading_scale
            tw[2] *= self.settings.fault_heading_scale
        return np.vstack([np.tile(sw, (self.N, 1)), tw])

    def reset(self) -> None:
        """Forget the warm start and the previous command (new mission)."""
        self.backend.reset()
        self._u_prev = np.zeros(self.n)
        self._plan: FloatArray | None = None
        self._plan_pos = 0
        self._has_solution = False
        self._last_gamma = np.ones(self.n)
        self._last_offset = np.zeros(self.n)
        self._sides = np.zeros(max(self.settings.max_obstacles, 1), dtype=np.int8)
        self._side_dirs = np.zeros((max(self.settings.max_obstacles, 1), 2))

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Set the circular obstacles (parameters of the compiled problem; no rebuild).

        Raises
        ------
        ValueError
            More obstacles than ``settings.max_obstacles`` or not :class:`Obstacle` objects.
        """
        obstacles = list(obstacles)
        m = self.settings.max_obstacles
        if len(obstacles) > m:
            raise ValueError(
                f"{len(obstacles)} obstacles given but the controller was compiled for "
                f"max_obstacles={m}; raise settings.max_obstacles"
            )
        for i, o in enumerate(obstacles):
            if not isinstance(o, Obstacle):
                raise ValueError(
                    f"obstacles[{i}] must be an omnifault.model.Obstacle, got {type(o).__name__}"
                )
        b = self.backend
        b.obs[:] = (_FAR, _FAR, 0.0)
        b.obs_on[:] = 0
        inflate = self.footprint_radius + self.settings.obstacle_margin
        for i, o in enumerate(obstacles):
            b.obs[i] = (o.x, o.y, o.radius + inflate)
            b.obs_on[i] = 1
        self._obstacles = obstacles
        self._sides[:] = 0
        self._side_dirs[:] = 0.0

    # ------------------------------------------------------------------------------------
    def _reference(self, ref: ArrayLike) -> FloatArray:
        try:
            r = np.asarray(ref, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"ref must be an array of poses, got {ref!r}") from None
        if r.shape == (3,):
            out = self._ref
            out[:] = r
        elif r.shape == (self.N + 1, 3):
            out = r
        else:
            raise ValueError(
                f"ref must have shape (3,) or (N+1, 3) = ({self.N + 1}, 3), got {r.shape}"
            )
        if not np.isfinite(out).all():
            raise ValueError("ref must be finite (got NaN or inf)")
        return out

    def _rollout(
        self, x: FloatArray, gamma: FloatArray, offset: FloatArray, U: FloatArray | None = None
    ) -> FloatArray:
        """Poses under the commands ``U`` (zero where missing) with the exact model."""
        pred = np.empty((self.N + 1, 3))
        pred[0] = x
        zero = np.zeros(self.n)
        for k in range(self.N):
            u = U[k] if U is not None and k < len(U) else zero
            pred[k + 1] = step_exact(self.params, pred[k], u, self.dt, gamma, offset)
        return pred

    def make_step(
        self,
        x: ArrayLike,
        ref: ArrayLike,
        gamma: ArrayLike,
        offset: ArrayLike | None = None,
        u_prev: ArrayLike | None = None,
    ) -> tuple[FloatArray, StepInfo]:
        """Compute the wheel-speed command for the current pose.

        Parameters
        ----------
        x : array_like, shape (3,)
            Current pose ``[x, y, phi]`` [m, m, rad].
        ref : array_like, shape (N+1, 3) or (3,)
            Reference poses over the horizon (or one set-point).
        gamma : array_like, shape (n,)
            Estimated wheel effectiveness in [0, 1] (0: failed wheel, paper eq. 21).
        offset : array_like, shape (n,), optional
            Estimated stuck-wheel speeds [rad/s] (actual = gamma * command + offset).
        u_prev : array_like, shape (n,), optional
            Previously applied command for the input-rate penalty [rad/s]; default: this
            controller's last output.

        Returns
        -------
        u : ndarray, shape (n,)
            Commanded wheel speeds [rad/s]; always finite; exactly 0 for failed wheels.
        info : StepInfo
        """
        t0 = time.perf_counter()
        n = self.n
        xv = check_vector("x", x, 3)
        r = self._reference(ref)
        g = check_gamma(gamma, n)
        o = np.zeros(n) if offset is None else check_vector("offset", offset, n)
        if u_prev is not None:
            self._u_prev = check_vector("u_prev", u_prev, n).copy()
        failed = g <= FAILED_GAMMA
        n_failed = int(failed.sum())
        if n_failed >= 2 or n - n_failed < 2:
            # paper's analysis covers a single failure: with two failed wheels the base has
            # one input direction left and is not controllable: stop.
            self.backend.reset()
            self._has_solution = False
            self._plan = None
            self._u_prev = np.zeros(n)
            u = np.zeros(n)
            info = StepInfo(
                status="uncontrollable",
                iterations=0,
                solve_time_s=time.perf_counter() - t0,
                cost=float("nan"),
                max_violation_m=0.0,
                predicted=self._rollout(xv, g, o),
                message=f"{n_failed} failed wheels ({np.flatnonzero(failed) + 1}): stop",
                planned=np.zeros((self.N, n)),
                reference=r.copy(),
            )
            return u, info

        b = self.backend
        if self.settings.shape_reference and self._obstacles:
            k = len(self._obstacles)
            r = shape_around_obstacles(
                r,
                b.obs[:k, :2],
                b.obs[:k, 2],
                self._sides[:k],
                xv[:2],
                b.X[:, :2] if self._has_solution else None,
                self._side_dirs[:k],
                clearance=self.settings.reference_clearance,
            )
        degraded = bool((g < 1.0).any() or (o != 0.0).any())
        b.qw[:] = self._qw_degraded if degraded else self._qw_healthy
        b.ref[:] = r
        if self.settings.terminal_set_radius is not None:
            b.term[:2] = r[-1, :2]
        b.gamma[:] = g
        b.offset[:] = o
        b.fixed[:] = failed
        b.x0[:3] = xv
        b.x0[3:] = self._u_prev
        # a fault (or its estimate) has changed the model noticeably: the previous plan was made
        # for other dynamics
        model_changed = self._has_solution and bool(
            np.any(failed != (self._last_gamma <= FAILED_GAMMA))
            or np.max(np.abs(g - self._last_gamma)) >= 0.1
            or np.max(np.abs(o - self._last_offset)) >= 1.0
        )
        if self._has_solution:
            # keep the predicted heading on the branch of the measured one
            turns = np.round((xv[2] - b.X[1, 2]) / (2.0 * np.pi))
            if turns != 0.0:
                b.X[:, 2] += 2.0 * np.pi * turns
            b.shift()
        restart = ""
        if (
            model_changed
            and self.settings.solver.restart_on_model_change
            and isinstance(b, SqpBackend)
        ):
            code, _, kept = b.solve_multistart(self.settings.solver.accept_gap)
            restart = f"model changed: best of 3 initial guesses ({kept})"
        else:
            code = b.solve()
        self._last_gamma = g.copy()
        self._last_offset = o.copy()
        info_arr = b.info
        iters = int(info_arr[nat.INF_SQP_ITER])
        gap = float(info_arr[nat.INF_GAP])
        finite = code != nat.NONFINITE and bool(np.isfinite(b.U).all() and np.isfinite(b.X).all())
        accept_gap = self.settings.solver.accept_gap
        message = ""
        if code == nat.CONVERGED and finite:
            status = "converged"
        elif (
            code in (nat.MAXITER, nat.LINESEARCH)
            and finite
            and gap <= accept_gap
            and (code == nat.MAXITER or iters > 0)
        ):
            status = "iteration_limit"
            message = "iteration limit" if code == nat.MAXITER else "line search stalled"
        else:
            status = "fallback"
            message = {
                nat.MAXITER: "iteration limit with large dynamics gaps",
                nat.LINESEARCH: "no descent from the warm start",
                nat.QPFAIL: "QP solver failed",
                nat.NONFINITE: "non-finite values in the model",
            }.get(code, f"solver code {code}")
            if getattr(b, "message", ""):
                message += f" ({b.message})"

        umax = self.params.max_wheel_speed
        if status != "fallback":
            plan = b.U.copy()
            if np.abs(plan).max(initial=0.0) > umax:  # the solvers keep the bounds; guard anyway
                np.clip(plan, -umax, umax, out=plan)
            plan[:, failed] = 0.0
            u = plan[0].copy()
            self._plan = plan
            self._plan_pos = 0
            self._has_solution = True
            predicted = b.X[:, :3].copy()
            planned = plan.copy()
            cost = float(info_arr[nat.INF_COST])
            viol = float(info_arr[nat.INF_MAX_VIOL])
            tviol = float(info_arr[nat.INF_TERM_VIOL])
        else:
            self._plan_pos += 1
            rest: FloatArray | None = None
            if self._plan is not None and self._plan_pos < self.N:
                rest = self._plan[self._plan_pos :].copy()
                rest[:, failed] = 0.0
                u = rest[0].copy()
                message += "; applied the shifted previous plan"
            else:
                u = np.zeros(n)
                status = "failed"
                message += "; no previous plan left: safe stop"
            # a finite iterate stays the warm start (it is at worst the shifted previous plan);
            # a non-finite one is discarded
            if not finite:
                b.reset()
                self._has_solution = False
            predicted = self._rollout(xv, g, o, rest)
            planned = np.zeros((self.N, n))
            if rest is not None:
                planned[: len(rest)] = rest
            cost = float("nan")
            viol = float("nan")
            tviol = float("nan")
            if not finite:
                message += "; solver returned non-finite values"
        if not np.isfinite(u).all():
            u = np.zeros(n)
            status = "failed"
        if restart:
            message = f"{message}; {restart}" if message else restart
        self._u_prev = u.copy()
        return u, StepInfo(
            status=status,
            iterations=iters,
            solve_time_s=time.perf_counter() - t0,
            cost=cost,
            max_violation_m=viol,
            predicted=predicted,
            message=message or ("" if status == "converged" else status),
            planned=planned,
            qp_iterations=int(info_arr[nat.INF_IPM_ITER]),
            max_gap=gap,
            terminal_violation_m=tviol,
            reference=r.copy(),
        )

    # ------------------------------------------------------------------------------------
    def evaluate(
        self,
        x: ArrayLike,
        U: ArrayLike,
        ref: ArrayLike,
        gamma: ArrayLike,
        offset: ArrayLike | None = None,
        u_prev: ArrayLike | None = None,
        compiled: bool = False,
    ) -> dict[str, float]:
        """Cost and constraint values of a command sequence ``U`` (N, n) from pose ``x``.

        The states are rolled out with the exact discretisation, so the plan has no gaps.
        Returns ``cost`` (as in :class:`StepInfo`), ``max_violation_m`` and
        ``terminal_violation_m``. ``compiled=True`` evaluates with the compiled C model of the
        structured SQP instead of the CasADi functions (both must agree). No shaping of the
        reference is applied here.
        """
        xv = check_vector("x", x, 3)
        Ua = np.asarray(U, dtype=float)
        if Ua.shape != (self.N, self.n) or not np.all(np.isfinite(Ua)):
            raise ValueError(f"U must be a finite array of shape ({self.N}, {self.n})")
        r = self._reference(ref)
        g = check_gamma(gamma, self.n)
        o = np.zeros(self.n) if offset is None else check_vector("offset", offset, self.n)
        up = np.zeros(self.n) if u_prev is None else check_vector("u_prev", u_prev, self.n)
        degraded = bool((g < 1.0).any() or (o != 0.0).any())
        buf: Any = SimpleNamespace()
        buf.obs = self.backend.obs.copy()
        buf.obs_on = self.backend.obs_on.copy()
        buf.term = self.backend.term.copy()
        if self.settings.terminal_set_radius is not None:
            buf.term[:2] = r[-1, :2]
        buf.qw = self._weights(degraded)
        buf.ref = r.copy()
        buf.gamma, buf.offset = g, o
        X = np.empty((self.N + 1, 3 + self.n))
        X[0, :3] = xv
        X[0, 3:] = up
        for k in range(self.N):
            X[k + 1, :3] = step_exact(self.params, X[k, :3], Ua[k], self.dt, g, o)
            X[k + 1, 3:] = Ua[k]
        buf.X, buf.U = X, Ua
        if compiled:
            if not isinstance(self.backend, SqpBackend):
                raise ValueError("compiled=True needs solver.method='sqp'")
            J, viol, tviol, _ = self.backend.evaluate_buffers(buf)
        else:
            J, viol, tviol, _ = evaluate_trajectory(self.functions, self.settings, buf)
        return {"cost": J, "max_violation_m": viol, "terminal_violation_m": tviol}
