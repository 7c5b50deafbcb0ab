"""NMPC speed benchmark: the structured SQP against CasADi + Ipopt and do-mpc.

Standard problem (issue "NMPC in about a millisecond"): N = 30, dt = 0.1 s, wheel bounds
+-20 rad/s, three circular obstacles on the way, a closed loop of 300 steps in each of modes
0-3 with the wheel failing (Gamma switched) after 100 steps. Every solver runs its own closed
loop on the exact kinematic plant with the same references, weights and obstacle shaping;
per-step wall times of ``make_step`` are measured, together with iterations, failures,
clearance and the closed-loop cost

``sum_t (q_{t+1} - r_t)^T Q (q_{t+1} - r_t) + u_t^T R u_t + du_t^T R_delta du_t
+ slack_weight * violation(q_{t+1})``

(``r_t``: the one-step-ahead reference the controller was given, heading error on the circle).
Used by ``benchmarks/nmpc.py`` and ``omnifault bench nmpc``.
"""

from __future__ import annotations

import json
import math
import os
import platform
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from omnifault.control.nmpc import NMPC
from omnifault.control.reference import WaypointReference, shape_around_obstacles
from omnifault.control.settings import NMPCSettings
from omnifault.control.weights import is_degraded, tracking_weights
from omnifault.model import Obstacle, RobotParams, clearance, mode_gamma, step_exact

SOLVERS = ("sqp", "ipopt", "do-mpc")
#: other CasADi solver choices (Gauss-Newton sqpmethod with a generic QP solver on the same NLP)
ALTERNATIVES = ("sqpmethod-qrqp", "sqpmethod-osqp", "sqpmethod-qpoases")

#: Standard mission: an L-shaped path with one obstacle on each leg (the last exactly on it).
WAYPOINTS = ((2.5, 0.0), (2.5, 2.5), (0.0, 2.5))
OBSTACLES = (Obstacle(1.2, 0.05, 0.3), Obstacle(2.45, 1.4, 0.3), Obstacle(1.2, 2.5, 0.3))
FOOTPRINT = 0.25


@dataclass
class LoopResult:
    """One closed loop of one solver in one mode."""

    solver: str
    mode: int
    N: int
    times_ms: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    statuses: dict[str, int] = field(default_factory=dict)
    failures: int = 0
    cost: float = 0.0
    min_clearance_m: float = math.inf
    collisions: int = 0
    max_plan_violation_m: float = 0.0
    reached: int = 0
    waypoints: int = 0
    done_step: int | None = None

    def summary(self) -> dict[str, Any]:
        t = np.asarray(self.times_ms)
        it = np.asarray(self.iterations)
        return {
            "solver": self.solver,
            "mode": self.mode,
            "N": self.N,
            "steps": int(t.size),
            "median_ms": float(np.median(t)),
            "p95_ms": float(np.percentile(t, 95)),
            "p99_ms": float(np.percentile(t, 99)),
            "max_ms": float(t.max()),
            "mean_ms": float(t.mean()),
            "iterations_median": float(np.median(it)),
            "iterations_max": int(it.max()),
            "statuses": dict(self.statuses),
            "failures": int(self.failures),
            "closed_loop_cost": float(self.cost),
            "min_clearance_m": float(self.min_clearance_m),
            "collisions": int(self.collisions),
            "max_plan_violation_m": float(self.max_plan_violation_m),
            "waypoints_reached": int(self.reached),
            "waypoints_total": int(self.waypoints),
            "done_step": self.done_step,
        }


class _Driver:
    name = ""

    def reset(self) -> None:
        raise NotImplementedError

    def step(
        self, x: np.ndarray, ref: np.ndarray, gamma: np.ndarray
    ) -> tuple[np.ndarray, bool, int, str, np.ndarray, float]:
        """-> (u, ok, iterations, status, reference used, plan violation)."""
        raise NotImplementedError


class _NMPCDriver(_Driver):
    def __init__(self, params: RobotParams, settings: NMPCSettings, method: str) -> None:
        s = settings.model_copy(deep=True)
        self.name = method
        if method in ALTERNATIVES:
            from omnifault.control.ipopt_backend import IpoptBackend

            s.solver.method = "ipopt"
            qpsol = method.split("-", 1)[1]
            self.mpc = NMPC(
                params, s, FOOTPRINT,
                backend_factory=lambda fns, st: IpoptBackend(fns, st, "sqpmethod", qpsol),
            )  # fmt: skip
        else:
            s.solver.method = method  # type: ignore[assignment]
            self.mpc = NMPC(params, s, FOOTPRINT)
        self.mpc.set_obstacles(list(OBSTACLES))

    def reset(self) -> None:
        self.mpc.reset()

    def step(self, x, ref, gamma):  # type: ignore[no-untyped-def]
        u, info = self.mpc.make_step(x, ref, gamma)
        viol = info.max_violation_m if math.isfinite(info.max_violation_m) else 0.0
        return u, info.ok, info.iterations, info.status, info.reference, viol


class _DoMPCDriver(_Driver):
    """The same problem in do-mpc (discrete model, soft obstacle constraints, Ipopt defaults
    with the output silenced)."""

    name = "do-mpc"

    def __init__(self, params: RobotParams, settings: NMPCSettings) -> None:
        with warnings.catch_warnings():
            # do-mpc announces its optional extras (ONNX, opcua, PyTorch) on import
            warnings.simplefilter("ignore")
            import do_mpc

        self.params = params
        self.settings = settings
        n = params.n_wheels
        N = settings.horizon
        m = len(OBSTACLES)
        model = do_mpc.model.Model("discrete", "SX")
        q = model.set_variable("_x", "q", (3, 1))
        u = model.set_variable("_u", "u", (n, 1))
        ref = model.set_variable("_tvp", "ref", (3, 1))
        qw = model.set_variable("_tvp", "qw", (3, 1))
        gam = model.set_variable("_tvp", "gamma", (n, 1))
        off = model.set_variable("_tvp", "offset", (n, 1))
        obs = model.set_variable("_tvp", "obs", (3 * m, 1))
        model.set_rhs("q", step_exact(params, q, u, settings.dt, gam, off))

        def track(qv: Any) -> Any:
            e = qv - ref
            return qw[0] * e[0] ** 2 + qw[1] * e[1] ** 2 + qw[2] * (2 - 2 * ca.cos(e[2]))

        model.set_expression("lterm", track(q) + settings.input_weight * ca.dot(u, u))
        model.set_expression("mterm", track(q))
        for j in range(m):
            d = ca.sqrt((q[0] - obs[3 * j]) ** 2 + (q[1] - obs[3 * j + 1]) ** 2 + 1e-12)
            model.set_expression(f"obs{j}", obs[3 * j + 2] - d)
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = N
        mpc.settings.t_step = settings.dt
        mpc.settings.store_full_solution = False
        mpc.settings.supress_ipopt_output()
        mpc.set_objective(lterm=model.aux["lterm"], mterm=model.aux["mterm"])
        mpc.set_rterm(u=settings.input_rate_weight)
        umax = params.max_wheel_speed
        mpc.bounds["lower", "_u", "u"] = -umax * np.ones(n)
        mpc.bounds["upper", "_u", "u"] = umax * np.ones(n)
        for j in range(m):
            mpc.set_nl_cons(
                f"obs{j}",
                model.aux[f"obs{j}"],
                ub=0.0,
                soft_constraint=True,
                penalty_term_cons=settings.slack_weight,
            )
        self._tvp = mpc.get_tvp_template()
        self._ref = np.zeros((N + 1, 3))
        self._qw = np.zeros((N + 1, 3))
        self._gamma = np.ones(n)
        inflate = FOOTPRINT + settings.obstacle_margin
        self._obs = np.array([[o.x, o.y, o.radius + inflate] for o in OBSTACLES])

        def tvp_fun(_t: float) -> Any:
            for k in range(N + 1):
                self._tvp["_tvp", k, "ref"] = self._ref[k]
                self._tvp["_tvp", k, "qw"] = self._qw[k]
                self._tvp["_tvp", k, "gamma"] = self._gamma
                self._tvp["_tvp", k, "offset"] = np.zeros(n)
                self._tvp["_tvp", k, "obs"] = self._obs.ravel()
            return self._tvp

        mpc.set_tvp_fun(tvp_fun)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mpc.setup()
        self.mpc = mpc
        self._sides = np.zeros(m, dtype=np.int8)
        self._side_dirs = np.zeros((m, 2))
        self._plan_xy: np.ndarray | None = None
        self.reset()

    def reset(self) -> None:
        self.mpc.reset_history()
        self.mpc.x0 = np.zeros(3)
        self.mpc.u0 = np.zeros(self.params.n_wheels)
        self.mpc.set_initial_guess()
        self._sides[:] = 0
        self._side_dirs[:] = 0.0
        self._plan_xy = None

    def step(self, x, ref, gamma):  # type: ignore[no-untyped-def]
        s = self.settings
        r = shape_around_obstacles(
            np.asarray(ref, dtype=float),
            self._obs[:, :2],
            self._obs[:, 2],
            self._sides,
            np.asarray(x)[:2],
            self._plan_xy,
            self._side_dirs,
            clearance=s.reference_clearance,
        )
        self._ref[:] = r
        self._qw[:] = tracking_weights(s, is_degraded(gamma))
        self._gamma[:] = gamma
        u = np.asarray(self.mpc.make_step(np.asarray(x, dtype=float).reshape(3, 1))).ravel()
        # the predicted positions guide the next choice of detour side, as in NMPC
        self._plan_xy = np.asarray(self.mpc.opt_x_num["_x", :, 0, -1]).reshape(-1, 3)[:, :2]
        st = self.mpc.solver_stats
        ok = bool(st.get("success", False))
        status = str(st.get("return_status", ""))
        return u, ok, int(st.get("iter_count", 0)), status, r, 0.0


def _stage_cost(
    q_next: np.ndarray,
    r: np.ndarray,
    qw: np.ndarray,
    u: np.ndarray,
    u_prev: np.ndarray,
    settings: NMPCSettings,
) -> float:
    e = q_next - r
    track = qw[0] * e[0] ** 2 + qw[1] * e[1] ** 2 + qw[2] * (2.0 - 2.0 * math.cos(e[2]))
    du = u - u_prev
    return float(
        track + settings.input_weight * float(u @ u) + settings.input_rate_weight * float(du @ du)
    )


def closed_loop(
    driver: _Driver,
    params: RobotParams,
    settings: NMPCSettings,
    mode: int,
    steps: int,
    fault_step: int,
) -> LoopResult:
    """Run one closed loop: exact plant with the true Gamma, the fault at ``fault_step``."""
    driver.reset()
    x = np.zeros(3)
    ref = WaypointReference(np.asarray(WAYPOINTS), x, settings, tolerance=0.10)
    res = LoopResult(solver=driver.name, mode=mode, N=settings.horizon, waypoints=len(WAYPOINTS))
    u_prev = np.zeros(params.n_wheels)
    obstacles = list(OBSTACLES)
    margin = settings.obstacle_margin
    for t in range(steps):
        gamma = mode_gamma(mode if t >= fault_step else 0, params.n_wheels)
        r = ref.update(x)
        if ref.done and res.done_step is None:
            res.done_step = t
        t0 = time.perf_counter()
        u, ok, iters, status, r_used, viol = driver.step(x, r, gamma)
        res.times_ms.append((time.perf_counter() - t0) * 1e3)
        res.iterations.append(iters)
        res.statuses[status] = res.statuses.get(status, 0) + 1
        if not ok:
            res.failures += 1
        if not np.all(np.isfinite(u)):
            res.failures += 1
            u = np.zeros(params.n_wheels)
        res.max_plan_violation_m = max(res.max_plan_violation_m, viol)
        x = step_exact(params, x, u, settings.dt, gamma)
        qw = tracking_weights(settings, is_degraded(gamma))[0]
        res.cost += _stage_cost(x, r_used[1], qw, u, u_prev, settings)
        c = clearance(x, obstacles, FOOTPRINT)
        res.cost += settings.slack_weight * float(np.maximum(0.0, margin - c).sum())
        res.min_clearance_m = min(res.min_clearance_m, float(c.min()))
        res.collisions += int(np.any(c < 0.0))
        u_prev = u
    ref.update(x)
    res.reached = ref.reached
    if ref.done and res.done_step is None:
        res.done_step = steps
    return res


def _pooled(rows: Sequence[LoopResult]) -> dict[str, Any]:
    t = np.concatenate([np.asarray(r.times_ms) for r in rows])
    it = np.concatenate([np.asarray(r.iterations) for r in rows])
    return {
        "steps": int(t.size),
        "median_ms": float(np.median(t)),
        "p95_ms": float(np.percentile(t, 95)),
        "p99_ms": float(np.percentile(t, 99)),
        "max_ms": float(t.max()),
        "iterations_median": float(np.median(it)),
        "failures": int(sum(r.failures for r in rows)),
        "collisions": int(sum(r.collisions for r in rows)),
        "min_clearance_m": float(min(r.min_clearance_m for r in rows)),
        "closed_loop_cost": float(sum(r.cost for r in rows)),
        "waypoints_reached": int(sum(r.reached for r in rows)),
        "waypoints_total": int(sum(r.waypoints for r in rows)),
    }


def _make_driver(name: str, params: RobotParams, settings: NMPCSettings) -> _Driver:
    if name in ("sqp", "ipopt") or name in ALTERNATIVES:
        return _NMPCDriver(params, settings, name)
    if name == "do-mpc":
        return _DoMPCDriver(params, settings)
    raise ValueError(f"unknown solver {name!r}; allowed: {', '.join(SOLVERS + ALTERNATIVES)}")


def run_nmpc_benchmark(
    quick: bool = False,
    solvers: Sequence[str] = SOLVERS,
    horizons: Sequence[int] | None = None,
    out: str | os.PathLike[str] | None = None,
    log: Callable[[str], None] | None = print,
    max_wheel_accel: float | None = None,
) -> dict[str, Any]:
    """Run the benchmark, print a table (through ``log``) and optionally write JSON.

    Parameters
    ----------
    quick : bool
        60 steps per mode (fault after 20), scaling for N = 10 and 30 only, no fresh compile.
        The full run is 300 steps per mode (fault after 100) and N = 10, 20, 30, 50, 100.
    solvers : sequence of str
        Subset of ``('sqp', 'ipopt', 'do-mpc')``, optionally with the other CasADi solver
        choices of :data:`ALTERNATIVES` (slow; not run by default).
    horizons : sequence of int, optional
        Horizons of the scaling study (structured SQP only, all four modes).
    out : path, optional
        JSON file to write.
    max_wheel_accel : float, optional
        Wheel acceleration bound of the robot [rad/s^2]: the NMPC's hard rate limit (not
        modelled by the do-mpc driver, which is refused with it). Default: none.
    """
    for s in solvers:
        if s not in SOLVERS + ALTERNATIVES:
            allowed = ", ".join(SOLVERS + ALTERNATIVES)
            raise ValueError(f"unknown solver {s!r}; allowed: {allowed}")
    if max_wheel_accel is not None and "do-mpc" in solvers:
        raise ValueError("max_wheel_accel: the do-mpc driver has no rate limit; leave out do-mpc")
    say = log or (lambda _msg: None)
    steps, fault_step = (60, 20) if quick else (300, 100)
    if horizons is None:
        horizons = (10, 30) if quick else (10, 20, 30, 50, 100)
    params = RobotParams(max_wheel_accel=max_wheel_accel)
    base = NMPCSettings(horizon=30, dt=0.1)
    load0 = os.getloadavg()
    result: dict[str, Any] = {
        "problem": {
            "horizon": 30,
            "dt": 0.1,
            "max_wheel_speed": params.max_wheel_speed,
            "max_wheel_accel": params.max_wheel_accel,
            "waypoints": [list(w) for w in WAYPOINTS],
            "obstacles": [[o.x, o.y, o.radius] for o in OBSTACLES],
            "footprint_radius": FOOTPRINT,
            "steps_per_mode": steps,
            "fault_step": fault_step,
            "modes": [0, 1, 2, 3],
            "settings": base.model_dump(),
        },
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
            "loadavg_start": list(load0),
        },
        "quick": quick,
        "solvers": {},
        "per_mode": [],
    }
    result["machine"]["casadi"] = str(getattr(ca, "__version__", "?"))

    # compile time of the structured SQP (fresh cache directory)
    if "sqp" in solvers and not quick:
        from omnifault.control.build import build_library
        from omnifault.control.problem import ocp_functions

        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            info = build_library(ocp_functions(params, base.max_obstacles), tmp)
            result["compile_time_s"] = time.perf_counter() - t0
            result["compile_only_s"] = info.compile_time_s
        say(
            f"structured SQP: code generation + gcc compile {result['compile_time_s']:.2f} s "
            f"(cached afterwards)"
        )

    rows: dict[str, list[LoopResult]] = {}
    for name in solvers:
        try:
            t0 = time.perf_counter()
            driver = _make_driver(name, params, base)
            build_s = time.perf_counter() - t0
        except ImportError as exc:
            say(f"{name}: skipped ({exc})")
            result["solvers"][name] = {"skipped": str(exc)}
            continue
        rows[name] = []
        for mode in range(4):
            r = closed_loop(driver, params, base, mode, steps, fault_step)
            rows[name].append(r)
            result["per_mode"].append(r.summary())
        pooled = _pooled(rows[name])
        pooled["setup_s"] = build_s
        result["solvers"][name] = pooled

    # ratios and cost comparison
    ratios: dict[str, Any] = {}
    if "sqp" in rows:
        ours = result["solvers"]["sqp"]
        for other in ("ipopt", "do-mpc"):
            if other in rows:
                theirs = result["solvers"][other]
                ratios[f"{other}_over_sqp_median"] = theirs["median_ms"] / ours["median_ms"]
                ratios[f"{other}_over_sqp_p99"] = theirs["p99_ms"] / ours["p99_ms"]
        if "ipopt" in rows:
            per_mode = []
            for a, b in zip(rows["sqp"], rows["ipopt"], strict=True):
                per_mode.append(a.cost / b.cost - 1.0)
            ratios["cost_sqp_vs_ipopt_per_mode"] = per_mode
            ratios["cost_sqp_vs_ipopt_total"] = (
                ours["closed_loop_cost"] / result["solvers"]["ipopt"]["closed_loop_cost"] - 1.0
            )
    result["ratios"] = ratios

    # scaling with the horizon
    scaling = []
    if "sqp" in solvers:
        for N in horizons:
            sN = base.model_copy(update={"horizon": int(N)}, deep=True)
            driver = _make_driver("sqp", params, sN)
            rs = [closed_loop(driver, params, sN, mode, steps, fault_step) for mode in range(4)]
            p = _pooled(rs)
            p["N"] = int(N)
            scaling.append(p)
    result["scaling"] = scaling
    result["machine"]["loadavg_end"] = list(os.getloadavg())

    for line in format_report(result):
        say(line)
    if out is not None:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2, default=float))
        say(f"wrote {path}")
    return result


def format_report(result: dict[str, Any]) -> list[str]:
    """Plain-text tables of a :func:`run_nmpc_benchmark` result."""
    lines = []
    pr = result["problem"]
    accel = pr.get("max_wheel_accel")
    limit = f", wheel accel <= {accel} rad/s^2" if accel is not None else ""
    lines.append(
        f"NMPC benchmark: N={pr['horizon']}, dt={pr['dt']} s, {len(pr['obstacles'])} obstacles, "
        f"{pr['steps_per_mode']} steps x modes 0-3, fault after {pr['fault_step']} steps{limit}"
    )
    hdr = (
        f"{'solver':<18}{'mode':>5}{'median':>9}{'p95':>9}{'p99':>9}{'max':>9}{'iter':>6}"
        f"{'fail':>6}{'clear[m]':>10}{'wp':>6}{'cost':>10}"
    )
    lines.append(hdr + "   (times in ms)")
    lines.append("-" * len(hdr))
    for row in result["per_mode"]:
        lines.append(
            f"{row['solver']:<18}{row['mode']:>5}{row['median_ms']:>9.3f}{row['p95_ms']:>9.3f}"
            f"{row['p99_ms']:>9.3f}{row['max_ms']:>9.3f}{row['iterations_median']:>6.0f}"
            f"{row['failures']:>6d}{row['min_clearance_m']:>10.3f}"
            f"{row['waypoints_reached']:>3d}/{row['waypoints_total']:<2d}"
            f"{row['closed_loop_cost']:>10.2f}"
        )
    lines.append("-" * len(hdr))
    for name, s in result["solvers"].items():
        if "skipped" in s:
            lines.append(f"{name:<18} skipped: {s['skipped']}")
            continue
        lines.append(
            f"{name:<18}{'all':>5}{s['median_ms']:>9.3f}{s['p95_ms']:>9.3f}{s['p99_ms']:>9.3f}"
            f"{s['max_ms']:>9.3f}{s['iterations_median']:>6.0f}{s['failures']:>6d}"
            f"{s['min_clearance_m']:>10.3f}{s['waypoints_reached']:>3d}/{s['waypoints_total']:<2d}"
            f"{s['closed_loop_cost']:>10.2f}"
        )
    r = result.get("ratios", {})
    if r:
        lines.append("")
        if "do-mpc_over_sqp_median" in r:
            lines.append(
                f"do-mpc / sqp median: {r['do-mpc_over_sqp_median']:.1f}x  (target >= 10x)"
            )
        if "ipopt_over_sqp_median" in r:
            lines.append(
                f"ipopt (warm) / sqp median: {r['ipopt_over_sqp_median']:.1f}x  (target >= 3x)"
            )
        if "cost_sqp_vs_ipopt_total" in r:
            per = ", ".join(f"{100 * c:+.2f}%" for c in r["cost_sqp_vs_ipopt_per_mode"])
            tot = 100 * r["cost_sqp_vs_ipopt_total"]
            lines.append(
                f"closed-loop cost sqp vs ipopt: {tot:+.2f}% (per mode {per}; target: not more "
                "than +2%)"
            )
    if "sqp" in result["solvers"] and "median_ms" in result["solvers"]["sqp"]:
        s = result["solvers"]["sqp"]
        checks = [
            ("median <= 1 ms", s["median_ms"] <= 1.0, f"{s['median_ms']:.3f} ms"),
            ("p99 <= 5 ms", s["p99_ms"] <= 5.0, f"{s['p99_ms']:.3f} ms"),
            ("max <= 20 ms", s["max_ms"] <= 20.0, f"{s['max_ms']:.3f} ms"),
            ("zero failed steps", s["failures"] == 0, f"{s['failures']}"),
            ("zero collisions", s["collisions"] == 0, f"{s['collisions']}"),
        ]
        lines.append(
            "targets (structured SQP, all modes): "
            + "; ".join(f"{name}: {'met' if ok else 'MISSED'} ({val})" for name, ok, val in checks)
        )
    if result.get("scaling"):
        lines.append("")
        lines.append("solve time vs horizon (structured SQP, all modes):")
        lines.append(
            f"{'N':>5}{'median':>9}{'p95':>9}{'p99':>9}{'max':>9}{'iter':>6}{'fail':>6}{'wp':>7}"
        )
        for s in result["scaling"]:
            lines.append(
                f"{s['N']:>5}{s['median_ms']:>9.3f}{s['p95_ms']:>9.3f}{s['p99_ms']:>9.3f}"
                f"{s['max_ms']:>9.3f}{s['iterations_median']:>6.0f}{s['failures']:>6d}"
                f"{s['waypoints_reached']:>4d}/{s['waypoints_total']:<2d}"
            )
    if "compile_time_s" in result:
        lines.append(f"compile (fresh cache): {result['compile_time_s']:.2f} s")
    la = result["machine"]
    lines.append(
        f"load average start {la['loadavg_start'][0]:.2f}, end {la['loadavg_end'][0]:.2f} "
        f"on {la['cpu_count']} cores"
    )
    return lines
