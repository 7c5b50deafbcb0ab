"""Fault-aware nonlinear MPC with soft obstacle avoidance (paper section IV, eq. 16-22).

The problem is declared and compiled once (:class:`NMPC` constructor); each
:meth:`NMPC.make_step` only writes parameters (pose, reference, fault vectors, obstacles,
weights) into the back-end's buffers and warm-starts it from the shifted previous primal and
dual solution. The solver is a :class:`~omnifault.control.backend.Backend`: the compiled
structured SQP by default, CasADi + Ipopt with ``solver.method='ipopt'``, or any other
through ``backend_factory``.

With ``params.max_wheel_accel`` set, no command the controller applies or plans changes by
more than ``max_wheel_accel * dt`` per step on a working wheel: the problem has the limit as
hard constraints from the previously applied command, and what does not come from a solve
(the shifted previous plan of a fallback, the stop of a failed step or of an uncontrollable
base) is clipped into it or brakes at it. A failed wheel's command is 0 at once.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.control.backend import Backend, BackendFactory
from omnifault.control.buffers import SolverBuffers
from omnifault.control.build import CompilerUnavailable
from omnifault.control.codes import Info, SolverStatus
from omnifault.control.ipopt_backend import IpoptBackend
from omnifault.control.obstacle_slots import (
    assign_slots,
    horizon_plan_distances,
    horizon_reach_gaps,
    nearest_first,
    select_obstacles,
    top_speed_per_wheel_speed,
)
from omnifault.control.outcome import StepInfo, classify_solve
from omnifault.control.problem import OCPFunctions, evaluate_trajectory, ocp_functions
from omnifault.control.rates import (
    braking_plan,
    clip_rates,
    max_rate,
    rate_limit,
    within_rates,
)
from omnifault.control.reference import shape_around_obstacles
from omnifault.control.settings import NMPCSettings
from omnifault.control.sqp_backend import SqpBackend
from omnifault.control.weights import is_degraded, tracking_weights
from omnifault.model import (
    Obstacle,
    ObstacleForecast,
    RobotParams,
    controllable,
    failed_wheel_mix,
    step_exact,
)
from omnifault.model.validation import check_gamma, check_nonnegative, check_vector

FloatArray = NDArray[np.float64]

#: ``gamma_j`` at or below this is a completely failed wheel (its command is fixed to zero).
FAILED_GAMMA = 1e-9

#: Position of unused obstacle slots (far away; their rows are disabled anyway).
_FAR = 1e4

#: A rate-limit guard that moves a solver's plan by more than this is said in the message
#: [rad/s] (the solvers keep the limit to about their tolerances, 1e-8).
_GUARD_NOTE = 1e-6


def _check_settings(settings: NMPCSettings | dict | None) -> NMPCSettings:
    if settings is None:
        return NMPCSettings()
    if isinstance(settings, dict):
        settings = NMPCSettings(**settings)
    if not isinstance(settings, NMPCSettings):
        raise ValueError(f"settings must be NMPCSettings, got {type(settings).__name__}")
    return settings.model_copy(deep=True)


class NMPC:
    """Fault-aware NMPC for an N-wheel omni base.

    Parameters
    ----------
    params : RobotParams
        Geometry, wheel-speed bound (``params.max_wheel_speed``) and wheel-acceleration
        bound (``params.max_wheel_accel``, ``None``: none) of the model.
    settings : NMPCSettings, optional
        Horizon, weights, solver options; defaults if omitted.
    footprint_radius : float
        Robot footprint [m] added to each obstacle radius (with ``settings.obstacle_margin``).
    backend_factory : callable, optional
        ``factory(functions, settings) -> Backend`` builds the solver; default: the compiled
        structured SQP for ``solver.method='sqp'`` (Ipopt, with a warning, when no C compiler
        works) and CasADi + Ipopt for ``'ipopt'``.

    Examples
    --------
    >>> from omnifault.model import RobotParams, mode_gamma
    >>> mpc = NMPC(RobotParams(), NMPCSettings(horizon=10))
    >>> u, info = mpc.make_step(np.zeros(3), np.array([0.5, 0.0, 0.0]), mode_gamma(0))
    >>> info.status, u.shape
    ('converged', (3,))
    """

    #: obstacle in each compiled slot (static ones first, then the forecast's; -1: empty)
    _slot_ids: NDArray[np.intp]

    def __init__(
        self,
        params: RobotParams,
        settings: NMPCSettings | None = None,
        footprint_radius: float = 0.25,
        backend_factory: BackendFactory | None = None,
    ) -> None:
        if not isinstance(params, RobotParams):
            raise ValueError(f"params must be a RobotParams, got {type(params).__name__}")
        self.settings = _check_settings(settings)
        self.footprint_radius = check_nonnegative("footprint_radius", footprint_radius, "m")
        self.params = params
        self.N = self.settings.horizon
        self.n = params.n_wheels
        #: largest command change per step [rad/s] (None: no rate limit)
        self.du_max = rate_limit(params, self.settings.dt)
        self.functions: OCPFunctions = ocp_functions(params, self.settings.max_obstacles)
        self.build_message = ""
        self.backend: Backend = self._build_backend(backend_factory)
        b = self.backend.buffers
        b.obs[:] = (_FAR, _FAR, 0.0)
        b.obs_on[:] = 0
        b.term[:] = 0.0
        if self.settings.terminal_set_radius is not None:
            b.term[2] = self.settings.terminal_set_radius
        self._qw_healthy = tracking_weights(self.settings, False)
        self._qw_degraded = tracking_weights(self.settings, True)
        self._ref = np.zeros((self.N + 1, 3))
        self._zero = np.zeros(self.n)
        self._zero.setflags(write=False)
        self._speed_per_wheel_speed = top_speed_per_wheel_speed(params)
        self._forecast: ObstacleForecast | None = None
        self._set_obstacle_arrays([])
        self._set_forecast_arrays(None)
        self.reset()

    def _build_backend(self, factory: BackendFactory | None) -> Backend:
        if factory is not None:
            backend = factory(self.functions, self.settings)
        elif self.settings.solver.method == "ipopt":
            backend = IpoptBackend(self.functions, self.settings)
        else:
            try:
                backend = SqpBackend(self.functions, self.settings)
            except CompilerUnavailable as exc:
                warnings.warn(
                    f"{exc}; falling back to solver.method='ipopt' (slower)",
                    RuntimeWarning,
                    stacklevel=3,
                )
                self.settings.solver.method = "ipopt"
                self.build_message = str(exc)
                backend = IpoptBackend(self.functions, self.settings)
        b = backend.buffers
        want = (self.N, self.functions.nx, self.n, self.functions.max_obstacles)
        if (b.N, b.nx, b.nu, b.M) != want:
            raise ValueError(
                f"back-end {backend.name!r} has buffers of (N, nx, nu, M) = "
                f"{(b.N, b.nx, b.nu, b.M)}, the problem needs {want}"
            )
        return backend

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
        """The back-end's name: ``'sqp'`` (compiled structured SQP), ``'ipopt'``, ..."""
        return str(self.backend.name)

    def reset(self) -> None:
        """Forget the warm start and the previous command (new mission)."""
        self.backend.reset()
        self._u_prev = np.zeros(self.n)
        self._plan: FloatArray | None = None
        self._plan_pos = 0
        self._has_solution = False
        self._last_gamma = np.ones(self.n)
        self._last_offset = np.zeros(self.n)
        self._mix: FloatArray | None = None
        self._mix_key: tuple[tuple[int, ...], tuple[int, ...]] = ((), ())
        self._last_mix_key: tuple[tuple[int, ...], tuple[int, ...]] = self._mix_key
        self._clear_side_memory()

    def _clear_side_memory(self) -> None:
        """Detour sides of the reference shaping, per obstacle of the full list (the static
        ones, then the moving ones of the forecast)."""
        m = max(len(self._obstacles) + self._n_moving, 1)
        self._sides = np.zeros(m, dtype=np.int8)
        self._side_dirs = np.zeros((m, 2))

    # --- obstacles ----------------------------------------------------------------------
    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Set the circular obstacles (parameters of the compiled problem; no rebuild).

        Any number is accepted. Up to ``settings.max_obstacles`` they all occupy the compiled
        slots; with more, each step fills the slots with the ones that matter (see
        :mod:`omnifault.control.obstacle_slots`) and :class:`StepInfo` reports how many were
        considered and how many within reach were dropped.

        Moving obstacles are not set here: their predictions over the horizon are given
        before each step with :meth:`set_obstacle_forecast`.

        Raises
        ------
        ValueError
            An element is not an :class:`Obstacle`, or it moves.
        """
        obstacles = list(obstacles)
        for i, o in enumerate(obstacles):
            if not isinstance(o, Obstacle):
                raise ValueError(
                    f"obstacles[{i}] must be an omnifault.model.Obstacle, got {type(o).__name__}"
                )
            if o.moving:
                raise ValueError(
                    f"obstacles[{i}] moves: give its predicted positions over the horizon with "
                    "set_obstacle_forecast (omnifault.estimation.ObstacleTracker makes them)"
                )
        self._set_obstacle_arrays(obstacles)
        self._set_forecast_arrays(None)
        self._clear_side_memory()
        if len(obstacles) <= self.settings.max_obstacles:  # each in its own slot, for good
            self._slot_ids[: len(obstacles)] = np.arange(len(obstacles))
        self._write_slots(self.backend.buffers, self._slot_ids)

    def set_obstacle_forecast(self, forecast: ObstacleForecast | None) -> None:
        """The moving obstacles for the next :meth:`make_step`: their predicted centres and
        position uncertainty at every stage (``None``: none).

        A moving obstacle's constraint at stage ``k`` is its predicted disc then, its radius
        grown by the footprint, ``obstacle_margin`` and ``obstacle_uncertainty_scale``
        standard deviations of the prediction (at most ``obstacle_growth_max``). The moving
        obstacles share the compiled slots with the static ones, chosen by where they will be
        over the horizon. A forecast of another number of obstacles than the one before
        starts their slots and detour sides afresh.

        Raises
        ------
        ValueError
            Not an :class:`ObstacleForecast`, or not of ``N + 1`` stages.
        """
        if forecast is not None:
            if not isinstance(forecast, ObstacleForecast):
                raise ValueError(
                    f"forecast must be an omnifault.model.ObstacleForecast or None, got "
                    f"{type(forecast).__name__}"
                )
            if forecast.stages != self.N + 1:
                raise ValueError(
                    f"forecast has {forecast.stages} stages; the horizon needs N + 1 = "
                    f"{self.N + 1}"
                )
        before = self._n_moving
        self._set_forecast_arrays(forecast)
        if self._n_moving != before:
            self._slot_ids = np.where(self._slot_ids < len(self._obstacles), self._slot_ids, -1)
            self._clear_side_memory()
            self._write_slots(self.backend.buffers, self._slot_ids)

    def _set_forecast_arrays(self, forecast: ObstacleForecast | None) -> None:
        s = self.settings
        self._forecast = forecast
        if forecast is None or forecast.count == 0:
            self._n_moving = 0
            self._mv_centres = np.zeros((0, self.N + 1, 2))
            self._mv_radii = np.zeros((0, self.N + 1))
            self._mv_velocities = np.zeros((0, 2))
            return
        growth = np.minimum(s.obstacle_uncertainty_scale * forecast.sigma, s.obstacle_growth_max)
        inflate = self.footprint_radius + s.obstacle_margin
        self._n_moving = forecast.count
        self._mv_centres = forecast.centres
        self._mv_radii = forecast.radii[:, None] + inflate + growth
        span = self.N * self.dt
        self._mv_velocities = (forecast.centres[:, -1] - forecast.centres[:, 0]) / span

    def _set_obstacle_arrays(self, obstacles: list[Obstacle]) -> None:
        inflate = self.footprint_radius + self.settings.obstacle_margin
        self._obstacles = obstacles
        self._centres = np.array([[o.x, o.y] for o in obstacles], dtype=float).reshape(-1, 2)
        self._radii = np.array([o.radius + inflate for o in obstacles], dtype=float)
        self._slot_ids = np.full(self.settings.max_obstacles, -1, dtype=np.intp)

    def _write_slots(self, buf: SolverBuffers, ids: NDArray[np.intp]) -> None:
        """Slot ``i`` holds obstacle ``ids[i]`` at every stage (``-1``: disabled, far away;
        from ``len(self.obstacles)`` on: the moving obstacles of the forecast)."""
        buf.obs[:] = (_FAR, _FAR, 0.0)
        buf.obs_on[:] = 0
        n_static = len(self._obstacles)
        slots = np.arange(ids.size)
        st = slots[(ids >= 0) & (ids < n_static)]
        for slot in st:
            j = ids[slot]
            buf.obs[:, slot] = (self._centres[j, 0], self._centres[j, 1], self._radii[j])
        mv = slots[ids >= n_static]
        if mv.size:
            j = ids[mv] - n_static
            buf.obs[:, mv, :2] = self._mv_centres[j].transpose(1, 0, 2)
            buf.obs[:, mv, 2] = self._mv_radii[j].T
        buf.obs_on[: ids.size] = ids >= 0

    def _step_reach(self, offset: FloatArray) -> float:
        """How far the robot may move in one stage [m]: ``dt`` times the top speed (wheel
        bound plus the largest stuck offset)."""
        wheel = self.params.max_wheel_speed + float(np.max(np.abs(offset), initial=0.0))
        return self.dt * self._speed_per_wheel_speed * wheel

    def _reach(self, offset: FloatArray) -> float:
        """Gap to an inflated obstacle below which the robot may touch it within the horizon
        [m]: horizon time times the top speed (wheel bound plus the largest stuck offset)."""
        wheel = self.params.max_wheel_speed + float(np.max(np.abs(offset), initial=0.0))
        top = self._speed_per_wheel_speed * wheel
        return self.N * self.dt * top + self.settings.obstacle_reach_margin

    def _choose_obstacles(
        self, xv: FloatArray, offset: FloatArray, guide_xy: FloatArray | None
    ) -> tuple[NDArray[np.intp], int]:
        """Obstacles for the slots at this pose (ascending indices) and how many are within
        reach; every obstacle when they all fit."""
        n_obs = len(self._obstacles)
        k = self.settings.max_obstacles
        if self._n_moving:
            return self._choose_with_moving(xv, offset, guide_xy)
        if n_obs <= k:
            return self._slot_ids[:n_obs], 0
        return select_obstacles(self._centres, self._radii, xv[:2], self._reach(offset), k,
                                guide_xy)  # fmt: skip

    def _choose_with_moving(
        self, xv: FloatArray, offset: FloatArray, guide_xy: FloatArray | None
    ) -> tuple[NDArray[np.intp], int]:
        """Static and moving obstacles together (indices: static first): the moving ones
        where they are predicted over the horizon (:func:`horizon_reach_gaps`)."""
        n_static = len(self._obstacles)
        k = self.settings.max_obstacles
        if n_static + self._n_moving <= k:
            return np.arange(n_static + self._n_moving), 0
        step = self._step_reach(offset)
        p = xv[:2]
        gap_s = np.hypot(self._centres[:, 0] - p[0], self._centres[:, 1] - p[1]) - self._radii
        gap_m = horizon_reach_gaps(self._mv_centres, self._mv_radii, p, step)
        reach_gap = np.concatenate([gap_s - self.N * step, gap_m])
        near = np.flatnonzero(reach_gap < self.settings.obstacle_reach_margin)
        if near.size <= k:
            return near, int(near.size)
        if guide_xy is not None and len(guide_xy):
            rel = self._centres[:, None, :] - guide_xy[None, :, :]
            key_s = np.sqrt((rel**2).sum(axis=2)).min(axis=1) - self._radii
            key_m = horizon_plan_distances(self._mv_centres, self._mv_radii, guide_xy)
        else:
            key_s = gap_s
            d = np.hypot(self._mv_centres[..., 0] - p[0], self._mv_centres[..., 1] - p[1])
            key_m = (d - self._mv_radii).min(axis=1)
        key = np.concatenate([key_s, key_m])
        return nearest_first(near, key[near], k), int(near.size)

    def _fill_slots(self, xv: FloatArray, offset: FloatArray) -> tuple[NDArray[np.intp], int]:
        """Choose this step's obstacles and write the slots that changed (with moving
        obstacles: every slot, their predictions change at each step). Returns the chosen
        (ascending indices) and the number dropped (within reach, no slot)."""
        guide = self.backend.buffers.X[:, :2] if self._has_solution else None
        chosen, n_reach = self._choose_obstacles(xv, offset, guide)
        n_all = len(self._obstacles) + self._n_moving
        if not self._n_moving and n_all <= self.settings.max_obstacles:
            return chosen, 0
        ids = assign_slots(self._slot_ids, chosen)
        if self._n_moving or not np.array_equal(ids, self._slot_ids):
            self._slot_ids = ids
            self._write_slots(self.backend.buffers, ids)
        unchosen = np.ones(n_all, dtype=bool)
        unchosen[chosen] = False
        self._sides[:n_all][unchosen] = 0  # out of the way: a fresh side when it comes back
        return chosen, max(n_reach - chosen.size, 0)

    # --- one step -----------------------------------------------------------------------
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

    def _check_inputs(
        self, x: ArrayLike, ref: ArrayLike, gamma: ArrayLike, offset: ArrayLike | None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Pose, reference (N+1, 3), gamma and offset, checked."""
        xv = check_vector("x", x, 3)
        r = self._reference(ref)
        g = check_gamma(gamma, self.n)
        o = self._zero if offset is None else check_vector("offset", offset, self.n)
        return xv, r, g, o

    def _rollout(
        self, x: FloatArray, gamma: FloatArray, offset: FloatArray, U: FloatArray | None = None
    ) -> FloatArray:
        """Poses under the commands ``U`` (zero where missing) with the exact model."""
        pred = np.empty((self.N + 1, 3))
        pred[0] = x
        for k in range(self.N):
            u = U[k] if U is not None and k < len(U) else self._zero
            pred[k + 1] = step_exact(self.params, pred[k], u, self.dt, gamma, offset, self._mix)
        return pred

    def _stop(
        self, t0: float, xv: FloatArray, r: FloatArray, g: FloatArray, o: FloatArray,
        failed: NDArray[np.bool_],
    ) -> tuple[FloatArray, StepInfo]:  # fmt: skip
        """Failed wheels that leave the base uncontrollable (any two of three, two locked of
        four): zero command (with a rate limit: braking to zero at the limit), no solve, warm
        start forgotten."""
        self.backend.reset()
        self._has_solution = False
        self._plan = None
        n_failed = int(failed.sum())
        message = f"{n_failed} failed wheels ({np.flatnonzero(failed) + 1}): stop"
        if self.du_max is None:
            planned = np.zeros((self.N, self.n))
            predicted = self._rollout(xv, g, o)
        else:
            planned = self._braking_tail(None, failed)
            predicted = self._rollout(xv, g, o, planned)
            message += " (braking at the rate limit)"
        rate = max_rate(planned, self._u_prev, ~failed)
        u = planned[0].copy()
        self._u_prev = u.copy()
        return u, StepInfo(
            status="uncontrollable",
            iterations=0,
            solve_time_s=time.perf_counter() - t0,
            cost=float("nan"),
            max_violation_m=0.0,
            predicted=predicted,
            message=message,
            planned=planned,
            reference=r.copy(),
            max_rate=rate,
        )

    def _braking_tail(self, rest: FloatArray | None, failed: NDArray[np.bool_]) -> FloatArray:
        """Planned commands (N, n) under a rate limit without a fresh solve: ``rest`` (what
        is left of the previous plan, if any), then braking to zero at the limit; failed
        wheels zero, the whole clipped into the limit from the previous command."""
        assert self.du_max is not None
        m = 0 if rest is None else len(rest)
        planned = np.empty((self.N, self.n))
        last = self._u_prev
        if rest is not None and m:
            planned[:m] = rest
            last = rest[-1]
        planned[m:] = braking_plan(last, self.du_max, self.N - m)
        planned[:, failed] = 0.0
        return clip_rates(planned, self._u_prev, self.du_max, ~failed)

    def _shape(self, r: FloatArray, xv: FloatArray, chosen: NDArray[np.intp]) -> FloatArray:
        """Bend the reference around the chosen obstacles, with the detour sides remembered
        per obstacle of the full list."""
        if not self.settings.shape_reference or not chosen.size:
            return r
        b = self.backend.buffers
        guide = b.X[:, :2] if self._has_solution else None
        clearance = self.settings.reference_clearance
        if self._n_moving:
            return self._shape_with_moving(r, xv, chosen, guide, clearance)
        k = chosen.size
        if k == len(self._obstacles):  # all of them: the memory arrays themselves
            return shape_around_obstacles(
                r, self._centres, self._radii, self._sides[:k], xv[:2], guide,
                self._side_dirs[:k], clearance=clearance,
            )  # fmt: skip
        sides, dirs = self._sides[chosen], self._side_dirs[chosen]
        out = shape_around_obstacles(
            r, self._centres[chosen], self._radii[chosen], sides, xv[:2], guide, dirs,
            clearance=clearance,
        )  # fmt: skip
        self._sides[chosen], self._side_dirs[chosen] = sides, dirs
        return out

    def _shape_with_moving(
        self, r: FloatArray, xv: FloatArray, chosen: NDArray[np.intp],
        guide: FloatArray | None, clearance: float,
    ) -> FloatArray:  # fmt: skip
        """The shaping around static and slow moving obstacles: every reference point keeps
        clear of each obstacle where it is predicted at that point's stage. A mover at least as
        fast as ``path_speed`` is left to the per-stage constraints: it cannot hold the robot up
        the way a static or slower one in its way does, and bending the reference around its
        changing prediction at every step only unsettles the plan."""
        n_static = len(self._obstacles)
        fast = np.zeros(chosen.size, dtype=bool)
        moving = chosen >= n_static
        speed = np.hypot(*self._mv_velocities[chosen[moving] - n_static].T)
        fast[moving] = speed >= self.settings.path_speed
        self._sides[chosen[fast]] = 0
        chosen = chosen[~fast]
        if not chosen.size:
            return r
        stages = self.N + 1
        centres = np.empty((chosen.size, stages, 2))
        radii = np.empty((chosen.size, stages))
        vel = np.zeros((chosen.size, 2))
        st = chosen < n_static
        centres[st] = self._centres[chosen[st], None, :]
        radii[st] = self._radii[chosen[st], None]
        mv = chosen[~st] - n_static
        centres[~st] = self._mv_centres[mv]
        radii[~st] = self._mv_radii[mv]
        vel[~st] = self._mv_velocities[mv]
        sides, dirs = self._sides[chosen], self._side_dirs[chosen]
        out = shape_around_obstacles(
            r, centres, radii, sides, xv[:2], guide, dirs, clearance=clearance, velocities=vel,
        )  # fmt: skip
        self._sides[chosen], self._side_dirs[chosen] = sides, dirs
        return out

    def _set_parameters(
        self, xv: FloatArray, r: FloatArray, g: FloatArray, o: FloatArray,
        failed: NDArray[np.bool_],
    ) -> None:  # fmt: skip
        b = self.backend.buffers
        b.qw[:] = self._qw_degraded if is_degraded(g, o) else self._qw_healthy
        b.ref[:] = r
        if self.settings.terminal_set_radius is not None:
            b.term[:2] = r[-1, :2]
        b.gamma[:] = g
        b.offset[:] = o
        self._write_mix(b)
        b.fixed[:] = failed
        b.x0[:3] = xv
        b.x0[3:] = self._u_prev

    def _set_model(self, g: FloatArray, o: FloatArray, free: Sequence[int]) -> bool:
        """The failed-wheel model of this step from ``gamma, offset`` and the free-spinning
        wheels (1-based): every wheel off its command is held at its speed, a free one is left
        out (:func:`omnifault.model.wheel_mix`; no mix for three wheels). Returns whether the
        base stays controllable with the completely failed wheels (taken as locked unless
        free; :func:`omnifault.model.controllable`)."""
        fr = tuple(sorted({int(w) for w in free}))
        if any(not 1 <= w <= self.n for w in fr):
            raise ValueError(f"free must hold wheel numbers 1..{self.n}, got {list(free)}")
        dead = tuple(i + 1 for i in range(self.n) if g[i] <= FAILED_GAMMA and i + 1 not in fr)
        self._mix = failed_wheel_mix(self.params, g, o, fr)
        self._mix_key = (dead, fr)
        return _controllable(self.params, dead, fr)

    def _write_mix(self, b: SolverBuffers) -> None:
        if b.mix.size:
            mix = np.eye(self.n) if self._mix is None else self._mix
            b.mix[:] = mix.ravel(order="F")

    def _bound_u_prev(self) -> str:
        """With a rate limit, a previous command beyond the wheel bound (given as
        ``u_prev``) is clipped onto it: the reachable commands ``u_prev +- du_max`` then
        always meet the bounds (the controller's own commands are within them)."""
        umax = self.params.max_wheel_speed
        if self.du_max is None or np.abs(self._u_prev).max(initial=0.0) <= umax:
            return ""
        np.clip(self._u_prev, -umax, umax, out=self._u_prev)
        return "u_prev beyond the wheel bound: clipped onto it for the rate limit"

    def _model_changed(self, g: FloatArray, o: FloatArray, failed: NDArray[np.bool_]) -> bool:
        """A fault (or its estimate) changed the model noticeably since the last solve: the
        previous plan was made for other dynamics."""
        return self._has_solution and bool(
            self._mix_key != self._last_mix_key
            or (failed != (self._last_gamma <= FAILED_GAMMA)).any()
            or np.abs(g - self._last_gamma).max() >= 0.1
            or np.abs(o - self._last_offset).max() >= 1.0
        )

    def _solve(
        self, xv: FloatArray, g: FloatArray, o: FloatArray, failed: NDArray[np.bool_]
    ) -> tuple[SolverStatus, str]:
        """Warm start (shifted, heading on the branch of the measured one) and solve; after
        a model change through :meth:`Backend.solve_after_model_change`."""
        b = self.backend
        changed = self._model_changed(g, o, failed)
        if self._has_solution:
            X = b.buffers.X
            turns = round((xv[2] - X[1, 2]) / (2.0 * np.pi))  # half to even, as np.round
            if turns != 0:
                X[:, 2] += 2.0 * np.pi * turns
            b.shift()
        if changed and self.settings.solver.restart_on_model_change:
            code, note = b.solve_after_model_change(self.settings.solver.accept_gap)
        else:
            code, note = b.solve(), ""
        self._last_gamma[:] = g
        self._last_offset[:] = o
        self._last_mix_key = self._mix_key
        return code, note

    def _apply(
        self, failed: NDArray[np.bool_]
    ) -> tuple[FloatArray, FloatArray, FloatArray, str]:
        """The fresh plan: first command, predicted poses, planned commands (failed wheels
        exactly zero, bounds and rate limit guarded) and a note when the guard moved it."""
        b = self.backend.buffers
        umax = self.params.max_wheel_speed
        plan = b.U.copy()
        if np.abs(plan).max(initial=0.0) > umax:  # the solvers keep the bounds; guard anyway
            np.clip(plan, -umax, umax, out=plan)
        plan[:, failed] = 0.0
        note = ""
        du = self.du_max
        if du is not None and not within_rates(plan, self._u_prev, du, ~failed):
            # the solvers keep the limit to their tolerances; this removes the residue
            before = plan.copy()
            clip_rates(plan, self._u_prev, du, ~failed)
            moved = float(np.abs(plan - before).max())
            if moved > _GUARD_NOTE:
                note = f"rate limit guard moved the plan by {moved:.2e} rad/s"
        self._plan = plan
        self._plan_pos = 0
        self._has_solution = True
        return plan[0].copy(), b.X[:, :3].copy(), plan.copy(), note

    def _fall_back(
        self, xv: FloatArray, g: FloatArray, o: FloatArray, failed: NDArray[np.bool_],
        finite: bool,
    ) -> tuple[str, FloatArray, FloatArray, FloatArray, str]:  # fmt: skip
        """The shifted previous plan (``fallback``), or a zero command when it is used up
        (``failed``). With a rate limit the plan continues by braking to zero at the limit
        and is clipped into it from the previous command (a plan shifted across a mode
        change may have dropped a failed wheel; its rest still starts where the last
        command left off). Returns that status, the command, predicted poses, planned
        commands and the message's tail."""
        self._plan_pos += 1
        rest: FloatArray | None = None
        if self._plan is not None and self._plan_pos < self.N:
            rest = self._plan[self._plan_pos :].copy()
            rest[:, failed] = 0.0
            u = rest[0].copy()
            status, tail = "fallback", "; applied the shifted previous plan"
        else:
            u = np.zeros(self.n)
            status, tail = "failed", "; no previous plan left: safe stop"
            if self.du_max is not None:
                tail += " (braking at the rate limit)"
        # a finite iterate stays the warm start (it is at worst the shifted previous plan);
        # a non-finite one is discarded
        if not finite:
            self.backend.reset()
            self._has_solution = False
            tail += "; solver returned non-finite values"
        if self.du_max is not None:
            planned = self._braking_tail(rest, failed)
            return status, planned[0].copy(), self._rollout(xv, g, o, planned), planned, tail
        planned = np.zeros((self.N, self.n))
        if rest is not None:
            planned[: len(rest)] = rest
        return status, u, self._rollout(xv, g, o, rest), planned, tail

    def make_step(
        self,
        x: ArrayLike,
        ref: ArrayLike,
        gamma: ArrayLike,
        offset: ArrayLike | None = None,
        u_prev: ArrayLike | None = None,
        free: Sequence[int] = (),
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
            Previously applied command for the input-rate penalty and the rate limit
            [rad/s]; default: this controller's last output. With a rate limit a value
            beyond the wheel bound is clipped onto it (said in ``info.message``), so that
            the first step's limit and the bound always leave a command.
        free : sequence of int, optional
            Failed wheels (1-based, ``gamma = 0``) that spin freely instead of being locked.
            With more than three wheels the model holds every failed wheel at its speed
            (a locked wheel's rolling constraint exactly) and leaves a free one out; the
            controller stops the robot when the failed wheels leave it uncontrollable (two
            locked wheels of four), and drives on otherwise (one locked and one free, two
            free). Three wheels: any second failed wheel stops it.

        Returns
        -------
        u : ndarray, shape (n,)
            Commanded wheel speeds [rad/s]; always finite; exactly 0 for failed wheels;
            within ``max_wheel_accel * dt`` of the previous command on the other wheels
            when the model has a rate limit.
        info : StepInfo
        """
        t0 = time.perf_counter()
        xv, r, g, o = self._check_inputs(x, ref, gamma, offset)
        if u_prev is not None:
            self._u_prev = check_vector("u_prev", u_prev, self.n).copy()
        prev_note = self._bound_u_prev()
        failed = g <= FAILED_GAMMA
        if not self._set_model(g, o, free):
            u, info = self._stop(t0, xv, r, g, o, failed)
            info.message = _join(info.message, prev_note)
            return u, info
        chosen, dropped = self._fill_slots(xv, o)
        r = self._shape(r, xv, chosen)
        self._set_parameters(xv, r, g, o, failed)
        code, note = self._solve(xv, g, o, failed)
        u, info = self._outcome(code, xv, r, g, o, failed)
        if dropped:
            note = _join(note, f"{dropped} obstacles within reach left out: only "
                               f"{self.settings.max_obstacles} slots")  # fmt: skip
        info.message = _join(_join(info.message, note), prev_note)
        info.message = info.message or ("" if info.status == "converged" else info.status)
        info.obstacles_considered = int(chosen.size)
        info.obstacles_dropped = int(dropped)
        info.max_rate = max_rate(info.planned, self._u_prev, ~failed)
        self._u_prev = u.copy()
        info.solve_time_s = time.perf_counter() - t0
        return u, info

    def _outcome(
        self, code: SolverStatus, xv: FloatArray, r: FloatArray, g: FloatArray, o: FloatArray,
        failed: NDArray[np.bool_],
    ) -> tuple[FloatArray, StepInfo]:  # fmt: skip
        """Classify the solve, apply it or fall back, and describe the step."""
        b = self.backend
        info = b.buffers.info
        X, U = b.buffers.X, b.buffers.U
        iters = int(info[Info.SQP_ITER])
        gap = float(info[Info.GAP])
        finite = code != SolverStatus.NONFINITE and bool(
            np.isfinite(U).all() and np.isfinite(X).all()
        )
        status, message = classify_solve(code, finite, gap, iters, self.settings.solver.accept_gap)
        if status == "fallback":
            if b.message:
                message += f" ({b.message})"
            status, u, predicted, planned, tail = self._fall_back(xv, g, o, failed, finite)
            message += tail
            cost = viol = tviol = float("nan")
        else:
            u, predicted, planned, guard = self._apply(failed)
            message = _join(message, guard)
            cost = float(info[Info.COST])
            viol = float(info[Info.MAX_VIOL])
            tviol = float(info[Info.TERM_VIOL])
        if not np.isfinite(u).all():
            if self.du_max is None:
                u = np.zeros(self.n)
            else:
                planned = self._braking_tail(None, failed)
                u = planned[0].copy()
            status = "failed"
        return u, StepInfo(
            status=status,
            iterations=iters,
            solve_time_s=0.0,
            cost=cost,
            max_violation_m=viol,
            predicted=predicted,
            message=message,
            planned=planned,
            qp_iterations=int(info[Info.IPM_ITER]),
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
        ``terminal_violation_m``. ``compiled=True`` evaluates with the back-end's compiled
        model (``Backend.compiled``; the structured SQP) instead of the CasADi functions
        (both must agree). The obstacles are those :meth:`make_step` would put into the
        slots at ``x`` for this plan; no shaping of the reference is applied here.
        """
        if compiled and not self.backend.compiled:
            raise ValueError(
                f"compiled=True needs a back-end with a compiled model (solver.method='sqp'); "
                f"this controller uses {self.backend.name!r}"
            )
        xv, r, g, o = self._check_inputs(x, ref, gamma, offset)
        Ua = np.asarray(U, dtype=float)
        if Ua.shape != (self.N, self.n) or not np.all(np.isfinite(Ua)):
            raise ValueError(f"U must be a finite array of shape ({self.N}, {self.n})")
        up = self._zero if u_prev is None else check_vector("u_prev", u_prev, self.n)
        buf = self.backend.buffers.like()
        if self.settings.terminal_set_radius is not None:
            buf.term[:2] = r[-1, :2]
        buf.qw[:] = self._qw_degraded if is_degraded(g, o) else self._qw_healthy
        buf.ref[:] = r
        buf.gamma[:], buf.offset[:] = g, o
        X = buf.X
        X[0, :3] = xv
        X[0, 3:] = up
        for k in range(self.N):
            X[k + 1, :3] = step_exact(self.params, X[k, :3], Ua[k], self.dt, g, o, self._mix)
            X[k + 1, 3:] = Ua[k]
        buf.U[:] = Ua
        if self._n_moving or len(self._obstacles) > self.settings.max_obstacles:
            chosen, _ = self._choose_obstacles(xv, o, X[:, :2])
            ids = np.full(self.settings.max_obstacles, -1, dtype=np.intp)
            ids[: chosen.size] = chosen
            self._write_slots(buf, ids)
        if compiled:
            ev = self.backend.evaluate(buf)
        else:
            ev = evaluate_trajectory(self.functions, self.settings, buf)
        return {
            "cost": ev.cost,
            "max_violation_m": ev.max_violation_m,
            "terminal_violation_m": ev.terminal_violation_m,
        }


@lru_cache(maxsize=256)
def _controllable(params: RobotParams, locked: tuple[int, ...], free: tuple[int, ...]) -> bool:
    return controllable(params, locked, free)


def _join(message: str, note: str) -> str:
    """``message; note`` (either may be empty)."""
    if not note:
        return message
    return f"{message}; {note}" if message else note
