"""NMPC speed benchmark: the structured SQP against CasADi + Ipopt and do-mpc.

The same as ``omnifault bench nmpc``.

Standard problem (issue "NMPC in about a millisecond"): N = 30, dt = 0.1 s, wheel bounds
+-20 rad/s, three circular obstacles on an L-shaped path, a closed loop of 300 steps in each of
modes 0-3 with the wheel locked after 100 steps. Every solver is a planner of an
:class:`omnifault.sim.NMPCController` with perfect state (``fault_model="true"``,
``estimator=False``: it plans from the noise-free measurement with the true fault matrix), and
the package's :class:`omnifault.sim.Simulator` runs the closed loop on the exact kinematic plant.
Per-step wall times of the solve are measured, together with iterations, failures, clearance
and the closed-loop cost

``sum_t (q_{t+1} - r_t)^T Q (q_{t+1} - r_t) + u_t^T R u_t + du_t^T R_delta du_t
+ slack_weight * violation(q_{t+1})``

(``r_t``: the one-step-ahead reference the controller was given, heading error on the circle).

Usage::

    python benchmarks/nmpc.py            # full: 300 steps x modes 0-3, N = 10 ... 100
    python benchmarks/nmpc.py --quick    # short run: 60 steps per mode, N = 10 and 30
    python benchmarks/nmpc.py --solvers sqp,ipopt --out benchmarks/results/nmpc.json
    python benchmarks/nmpc.py --solvers sqp,ipopt --max-wheel-accel 25   # with the rate limit

Prints the tables and writes all figures as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from drivers import ALTERNATIVES, SOLVERS, RecordingPlanner, heading_weights, make_planner

from omnifault.config import Scenario, scenario_from_dict
from omnifault.control import NMPC, NMPCSettings
from omnifault.model import Obstacle, RobotParams, clearance
from omnifault.sim import NMPCController, SimResult, Simulator

#: Standard mission: an L-shaped path with one obstacle on each leg (the last exactly on it).
WAYPOINTS = ((2.5, 0.0), (2.5, 2.5), (0.0, 2.5))
OBSTACLES = (Obstacle(1.2, 0.05, 0.3), Obstacle(2.45, 1.4, 0.3), Obstacle(1.2, 2.5, 0.3))
FOOTPRINT = 0.25


def standard_scenario(
    mode: int, steps: int, fault_step: int, settings: NMPCSettings,
    max_wheel_accel: float | None = None,
) -> Scenario:
    """The standard problem in mode ``mode`` (0 healthy, ``j``: wheel ``j`` locked at
    ``fault_step * dt``), ``steps`` control periods, no noise, kinematic plant (with the wheel
    acceleration limit, if given, in the controller and the motors)."""
    dt = settings.dt
    return scenario_from_dict({
        "name": f"nmpc-benchmark-mode{mode}",
        "robot": {"footprint_radius": FOOTPRINT, "max_wheel_accel": max_wheel_accel},
        "dt": dt,
        "duration": steps * dt,
        "start": [0.0, 0.0, 0.0],
        "waypoints": [list(w) for w in WAYPOINTS],
        "waypoint_tolerance": 0.10,
        "obstacles": [{"x": o.x, "y": o.y, "radius": o.radius} for o in OBSTACLES],
        "faults": [] if mode == 0 else [{"wheel": mode, "time": fault_step * dt,
                                         "kind": "locked"}],
        "noise": {"pose_std": [0.0, 0.0, 0.0], "wheel_std": 0.0, "seed": 0},
        "controller": settings.model_dump(mode="json"),
        "plant": "kinematic",
    }, f"NMPC benchmark, mode {mode}")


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


def score_closed_loop(res: SimResult, settings: NMPCSettings, out: LoopResult) -> None:
    """Closed-loop cost, smallest clearance and collision steps of a run into ``out``.

    Step ``k`` is scored at the pose its command led to (``q_true[k + 1]``, ``q_end`` after the
    last), against the one-step-ahead reference it was given, with the tracking weights of the
    controller's fault model at that step.
    """
    q_next = np.vstack([res.q_true[1:], res.q_end[None]])
    obstacles = list(res.mission.obstacles)
    fp = res.mission.footprint_radius
    margin = settings.obstacle_margin
    u_prev = np.zeros(res.omega_cmd.shape[1])
    for k in range(res.n_steps):
        x, u = q_next[k], res.omega_cmd[k]
        qw, _ = heading_weights(settings, res.model_gamma[k])
        out.cost += _stage_cost(x, res.reference[k], qw, u, u_prev, settings)
        c = clearance(x, obstacles, fp)
        out.cost += settings.slack_weight * float(np.maximum(0.0, margin - c).sum())
        out.min_clearance_m = min(out.min_clearance_m, float(c.min()))
        out.collisions += int(np.any(c < 0.0))
        u_prev = u


def closed_loop(
    sim: Simulator,
    planner: RecordingPlanner,
    name: str,
    mode: int,
    steps: int,
    fault_step: int,
) -> LoopResult:
    """Run one closed loop of ``planner`` on the standard problem in mode ``mode``."""
    settings = planner.settings
    ctrl = NMPCController(name, planner, fault_model="true", estimator=False)
    accel = getattr(getattr(planner.planner, "params", None), "max_wheel_accel", None)
    res = sim.run(standard_scenario(mode, steps, fault_step, settings, accel), controller=ctrl,
                  stop_at_goal=False)
    if res.n_steps != steps:
        raise RuntimeError(f"{name} mode {mode}: the loop ended after {res.n_steps} of {steps} "
                           f"steps ({res.status})")
    recs = planner.records
    out = LoopResult(solver=name, mode=mode, N=settings.horizon,
                     waypoints=res.metrics.waypoints_total)
    out.times_ms = [float(v) for v in res.solve_ms]
    out.iterations = [r.iterations for r in recs]
    for r in recs:
        out.statuses[r.status] = out.statuses.get(r.status, 0) + 1
    out.failures = sum(not r.ok for r in recs) + sum(not r.finite for r in recs)
    out.max_plan_violation_m = max([0.0, *(r.plan_violation_m for r in recs)])
    score_closed_loop(res, settings, out)
    out.reached = res.metrics.waypoints_reached
    t_goal = res.metrics.time_to_goal_s
    out.done_step = None if t_goal is None else int(round(t_goal / res.dt))
    return out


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


def compile_time_s(params: RobotParams, settings: NMPCSettings) -> float:
    """Wall time [s] to build the structured SQP in an empty cache directory (code generation,
    gcc compile, loading)."""
    with tempfile.TemporaryDirectory() as tmp:
        s = settings.model_copy(deep=True)
        s.solver.method = "sqp"
        s.solver.cache_dir = tmp
        t0 = time.perf_counter()
        NMPC(params, s, FOOTPRINT)
        return time.perf_counter() - t0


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
        Subset of :data:`SOLVERS`, optionally with the other CasADi solver choices of
        :data:`ALTERNATIVES` (slow; not run by default).
    horizons : sequence of int, optional
        Horizons of the scaling study (structured SQP only, all four modes).
    out : path, optional
        JSON file to write.
    max_wheel_accel : float, optional
        Wheel acceleration limit [rad/s^2] of the robot: hard rate constraints in the NMPC and
        the plant's motors limited the same way (the do-mpc formulation has none: refused).
    """
    if max_wheel_accel is not None and "do-mpc" in solvers:
        raise ValueError("max_wheel_accel: the do-mpc planner has no rate limit; leave out do-mpc")
    for s in solvers:
        if s not in SOLVERS + ALTERNATIVES:
            raise ValueError(f"unknown solver {s!r}; allowed: {', '.join(SOLVERS + ALTERNATIVES)}")
    say = log or (lambda _msg: None)
    steps, fault_step = (60, 20) if quick else (300, 100)
    if horizons is None:
        horizons = (10, 30) if quick else (10, 20, 30, 50, 100)
    params = RobotParams(max_wheel_accel=max_wheel_accel)
    base = NMPCSettings(horizon=30, dt=0.1)
    sim = Simulator()
    result: dict[str, Any] = {
        "problem": {
            "max_wheel_accel": max_wheel_accel,
            "horizon": 30,
            "dt": 0.1,
            "max_wheel_speed": params.max_wheel_speed,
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
            "loadavg_start": list(os.getloadavg()),
            "casadi": str(getattr(ca, "__version__", "?")),
        },
        "quick": quick,
        "solvers": {},
        "per_mode": [],
    }

    if "sqp" in solvers and not quick:
        result["compile_time_s"] = compile_time_s(params, base)
        say(f"structured SQP: code generation + gcc compile {result['compile_time_s']:.2f} s "
            "(cached afterwards)")

    rows: dict[str, list[LoopResult]] = {}
    for name in solvers:
        try:
            t0 = time.perf_counter()
            planner = RecordingPlanner(make_planner(name, params, base, FOOTPRINT))
            build_s = time.perf_counter() - t0
        except ImportError as exc:
            say(f"{name}: skipped ({exc})")
            result["solvers"][name] = {"skipped": str(exc)}
            continue
        rows[name] = []
        for mode in range(4):
            r = closed_loop(sim, planner, name, mode, steps, fault_step)
            rows[name].append(r)
            result["per_mode"].append(r.summary())
        pooled = _pooled(rows[name])
        pooled["setup_s"] = build_s
        result["solvers"][name] = pooled

    result["ratios"] = _ratios(result, rows)

    scaling = []
    if "sqp" in solvers:
        for N in horizons:
            sN = base.model_copy(update={"horizon": int(N)}, deep=True)
            planner = RecordingPlanner(make_planner("sqp", params, sN, FOOTPRINT))
            rs = [closed_loop(sim, planner, "sqp", mode, steps, fault_step) for mode in range(4)]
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


def _ratios(result: dict[str, Any], rows: dict[str, list[LoopResult]]) -> dict[str, Any]:
    """Timing ratios to the structured SQP and its closed-loop cost against Ipopt's, all
    measured in this run."""
    ratios: dict[str, Any] = {}
    if "sqp" not in rows:
        return ratios
    ours = result["solvers"]["sqp"]
    for other in ("ipopt", "do-mpc"):
        if other in rows:
            theirs = result["solvers"][other]
            ratios[f"{other}_over_sqp_median"] = theirs["median_ms"] / ours["median_ms"]
            ratios[f"{other}_over_sqp_p99"] = theirs["p99_ms"] / ours["p99_ms"]
    if "ipopt" in rows:
        ratios["cost_sqp_vs_ipopt_per_mode"] = [
            a.cost / b.cost - 1.0 for a, b in zip(rows["sqp"], rows["ipopt"], strict=True)
        ]
        ratios["cost_sqp_vs_ipopt_total"] = (
            ours["closed_loop_cost"] / result["solvers"]["ipopt"]["closed_loop_cost"] - 1.0
        )
    return ratios


def format_report(result: dict[str, Any]) -> list[str]:
    """Plain-text tables of a :func:`run_nmpc_benchmark` result."""
    lines = []
    pr = result["problem"]
    lines.append(
        f"NMPC benchmark: N={pr['horizon']}, dt={pr['dt']} s, {len(pr['obstacles'])} obstacles, "
        f"{pr['steps_per_mode']} steps x modes 0-3, fault after {pr['fault_step']} steps"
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


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short run (60 steps per mode)")
    ap.add_argument("--out", default="benchmarks/results/nmpc.json", help="JSON output file")
    ap.add_argument(
        "--solvers",
        default=",".join(SOLVERS),
        help=f"comma-separated subset of {', '.join(SOLVERS + ALTERNATIVES)}",
    )
    ap.add_argument("--horizons", default="", help="comma-separated N for the scaling study")
    ap.add_argument("--max-wheel-accel", type=float, default=None,
                    help="wheel acceleration limit [rad/s^2] (not with do-mpc)")
    args = ap.parse_args(argv)
    if args.max_wheel_accel is not None:
        if not args.max_wheel_accel > 0:
            ap.error("--max-wheel-accel must be > 0 rad/s^2")
        if "do-mpc" in args.solvers.split(","):
            ap.error("--max-wheel-accel: the do-mpc planner has no rate limit; leave out do-mpc")
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    if not solvers or any(s not in SOLVERS + ALTERNATIVES for s in solvers):
        ap.error(f"--solvers {args.solvers!r}: allowed are {', '.join(SOLVERS + ALTERNATIVES)}")
    try:
        horizons = [int(h) for h in args.horizons.split(",") if h.strip()] or None
    except ValueError:
        ap.error(f"--horizons {args.horizons!r}: give comma-separated integers")
    if horizons is not None and any(h < 1 for h in horizons):
        ap.error(f"--horizons {args.horizons!r}: every horizon must be >= 1")
    return run_nmpc_benchmark(quick=args.quick, solvers=solvers, horizons=horizons, out=args.out,
                              max_wheel_accel=args.max_wheel_accel)


if __name__ == "__main__":
    main()
