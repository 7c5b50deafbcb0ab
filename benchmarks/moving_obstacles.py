"""Moving obstacles: the built-in campaign with and without prediction, solve time, unavoidable.

The same as ``omnifault bench moving-obstacles``. Four parts, all through the package's public
API (campaigns through :mod:`omnifault.campaign`, every closed loop the package's
:class:`omnifault.sim.Simulator`):

1. **campaign** -- the built-in campaign ``moving-obstacles`` (a mover at 0-0.6 m/s in any
   direction passing near the path around when the robot gets there, a random locked wheel at
   6-14 s), run twice on the same draws and seeds: as written (``obstacle_prediction:
   constant-velocity``) and with ``controller.obstacle_prediction: none`` (the reactive
   baseline: the current estimate at every stage). Completion, collisions (avoidable and
   unavoidable), clearance, solver failures and fallbacks; the reactive collisions by mover
   speed and for faults within 2 s before the encounter.
2. **solve time** -- the NMPC benchmark's standard problem (``benchmarks/nmpc.py``: L-shaped
   path, three static obstacles, 300 steps in each of modes 0-3, perfect state) against the
   same closed loops with eight moving obstacles crossing the path (tracked from noisy
   samples, predicted at constant velocity) and with the eight frozen where they start. The
   three are interleaved and repeated; each step's time is its minimum over the repeats (the
   machine is shared). Failed steps are ``failed`` and ``fallback`` statuses.
3. **unavoidable** -- designed encounters the robot cannot win: cornered in a pocket of static
   obstacles by a mover slower than itself, and a mover at 5 m/s against a robot with a locked
   wheel; and one it can (a 0.9 m/s mover from behind): the contacts and their classification.
4. **built-ins** -- the eight moving-obstacle scenarios with both predictions.
5. **CBF** (``--cbf``) -- the discrete-time control-barrier-function form of the obstacle
   constraint, ``h_{k+1} >= (1 - lambda) h_k`` with ``h`` the stage's clearance to the slot's
   disc, against the distance form ``h_k >= 0`` of the package, both solved by CasADi + Ipopt
   (the NLP with the rows replaced, :class:`CbfIpoptBackend`; the package keeps the distance
   form) on the built-ins and the first campaign draws, with prediction.

Usage::

    python benchmarks/moving_obstacles.py                  # everything (~12 min on 2 cores)
    python benchmarks/moving_obstacles.py --runs 60        # a shorter campaign
    python benchmarks/moving_obstacles.py --skip-campaign --repeats 1
    python benchmarks/moving_obstacles.py --skip-campaign --skip-solve-time --cbf
    python benchmarks/moving_obstacles.py --skip-campaign --figures out/moving  # + figures

Prints the tables and writes every figure to ``benchmarks/results/moving_obstacles.json``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pandas as pd
from drivers import RecordingPlanner
from nmpc import standard_scenario
from output import write_report

from omnifault.config import Scenario, load_scenario, scenario_from_dict
from omnifault.control import NMPC, NMPCSettings
from omnifault.control.ipopt_backend import IpoptBackend, nlpsol_options
from omnifault.control.problem import DIST_EPS, OCPFunctions, build_nlp
from omnifault.estimation import ObstacleTracker
from omnifault.sim import NMPCController, Simulator

#: The built-in campaign of part 1.
CAMPAIGN = "moving-obstacles"
PREDICTIONS = ("constant-velocity", "none")
#: Eight movers crossing the standard problem's L-shaped path, constant velocity:
#: (x, y) [m] where each is at ``at_time`` [s], (vx, vy) [m/s].
MOVERS = (
    (1.0, 0.0, 0.0, 0.4, 3.0), (2.0, 0.0, 0.3, 0.3, 6.5), (2.5, 0.8, -0.4, 0.1, 8.0),
    (2.5, 1.8, -0.35, -0.2, 11.0), (2.0, 2.5, 0.1, -0.45, 14.0), (1.0, 2.5, 0.2, 0.35, 17.0),
    (0.3, 2.5, -0.1, -0.5, 20.0), (1.5, 1.2, 0.5, 0.1, 10.0),
)  # fmt: skip
MOVER_RADIUS = 0.25
BUILTINS = ("crossing", "crossing-fault", "head-on", "head-on-fault", "overtaking",
            "overtaking-fault", "crowd", "crowd-fault")  # fmt: skip

Log = Callable[[str], None]


# --------------------------------------------------------------------------- 1. campaign
def campaign_variant(prediction: str) -> Any:
    """The built-in campaign with ``controller.obstacle_prediction`` set (same draws)."""
    from omnifault.campaign import campaign_from_dict, load_campaign

    spec = load_campaign(CAMPAIGN).spec.to_file_dict()
    spec["name"] = f"{CAMPAIGN}-{prediction}"
    spec["set"] = {**(spec.get("set") or {}), "controller.obstacle_prediction": prediction}
    return campaign_from_dict(spec, source=f"{CAMPAIGN} ({prediction})")


def _speed(df: pd.DataFrame) -> pd.Series:
    return np.hypot(df["param.obstacles[0].vx"], df["param.obstacles[0].vy"])


def campaign_stats(df: pd.DataFrame) -> dict[str, Any]:
    """Outcome figures of one prediction's rows."""
    coll = df["collisions"] > 0
    unav = coll & (df["collisions"] == df["collisions_unavoidable"])
    clear = df["min_clearance_m"].astype(float)
    onset = df["param.faults[0].time"] - df["param.obstacles[0].at_time"]
    late = (onset >= -2.0) & (onset <= 0.0)  # the wheel fails within 2 s before the encounter
    speed = _speed(df)
    bins = [0.0, 0.2, 0.4, 0.61]
    by_speed = {
        f"{lo:.1f}-{min(hi, 0.6):.1f} m/s": {
            "runs": int(((speed >= lo) & (speed < hi)).sum()),
            "collisions": int((coll & (speed >= lo) & (speed < hi)).sum()),
        }
        for lo, hi in zip(bins[:-1], bins[1:], strict=True)
    }
    n = len(df)
    return {
        "runs": n,
        "completed": int((df["status"] == "completed").sum()),
        "completed_rate": float((df["status"] == "completed").mean()) if n else math.nan,
        "collision_runs": int(coll.sum()),
        "collision_rate": float(coll.mean()) if n else math.nan,
        "collision_runs_unavoidable": int(unav.sum()),
        "collision_runs_avoidable": int((coll & ~unav).sum()),
        "contacts": int(df["encounters_contacts"].sum()),
        "contacts_unavoidable": int(df["encounters_contacts_unavoidable"].sum()),
        "min_clearance_m": float(clear.min()),
        "clearance_p01_m": float(clear.quantile(0.01)),
        "clearance_median_m": float(clear.median()),
        "fault_just_before_encounter": {"runs": int(late.sum()),
                                        "collisions": int((coll & late).sum())},
        "by_mover_speed": by_speed,
        "solver_failures": int(df["solver_failures"].sum()),
        "solver_fallbacks": int(df["solver_fallbacks"].sum()),
        "solve_median_ms": float(df["solver_median_ms"].median()),
        "statuses": {str(k): int(v) for k, v in df["status"].value_counts().items()},
    }


def run_campaigns(
    runs: int | None, workers: int, out_dir: Path, log: Log = print
) -> dict[str, Any]:
    """Part 1: both predictions on the same draws; figures per prediction and paired."""
    from omnifault.campaign import run_campaign

    tables: dict[str, pd.DataFrame] = {}
    out: dict[str, Any] = {"campaign": CAMPAIGN, "workers": workers}
    for pred in PREDICTIONS:
        t0 = time.perf_counter()
        res = run_campaign(campaign_variant(pred), out_dir / pred, workers=workers, runs=runs,
                           progress=False, figures=False)  # fmt: skip
        df = res.results
        df = df[df["status"] != "error"].sort_values("run").reset_index(drop=True)
        tables[pred] = df
        out[pred] = {**campaign_stats(df), "errors": int((res.results["status"] == "error").sum()),
                     "wall_s": time.perf_counter() - t0}  # fmt: skip
    cv, rx = (tables[p].set_index("run") for p in PREDICTIONS)
    common = cv.index.intersection(rx.index)
    c_cv, c_rx = cv.loc[common, "collisions"] > 0, rx.loc[common, "collisions"] > 0
    same_draws = bool(
        (cv.loc[common, "params_json"] == rx.loc[common, "params_json"]).all()
    )
    out["paired"] = {
        "runs": int(len(common)),
        "same_draws": same_draws,
        "reactive_only_collisions": int((c_rx & ~c_cv).sum()),
        "prediction_only_collisions": int((c_cv & ~c_rx).sum()),
        "clearance_gain_median_m": float(
            (cv.loc[common, "min_clearance_m"] - rx.loc[common, "min_clearance_m"]).median()
        ),
    }
    log(format_campaign(out))
    return out


def format_campaign(r: dict[str, Any]) -> str:
    lines = [f"== 1. campaign {r['campaign']} ({r[PREDICTIONS[0]]['runs']} runs, same draws "
             f"for both predictions: {r['paired']['same_draws']})"]  # fmt: skip
    head = (f"{'prediction':<19}{'completed':>11}{'collisions':>12}{'unavoid.':>9}"
            f"{'min clear':>10}{'p1 clear':>9}{'fallbk':>7}{'failed':>7}{'solve ms':>9}")
    lines += [head, "-" * len(head)]
    for p in PREDICTIONS:
        s = r[p]
        lines.append(
            f"{p:<19}{s['completed']:>5} ({100 * s['completed_rate']:5.1f}%)"
            f"{s['collision_runs']:>4} ({100 * s['collision_rate']:4.1f}%)"
            f"{s['collision_runs_unavoidable']:>9}{s['min_clearance_m']:>10.3f}"
            f"{s['clearance_p01_m']:>9.3f}{s['solver_fallbacks']:>7}{s['solver_failures']:>7}"
            f"{s['solve_median_ms']:>9.3f}"
        )
    for p in PREDICTIONS:
        s = r[p]
        speeds = ", ".join(f"{k}: {v['collisions']}/{v['runs']}"
                           for k, v in s["by_mover_speed"].items())  # fmt: skip
        late = s["fault_just_before_encounter"]
        lines.append(f"  {p}: collisions by mover speed {speeds}; wheel failing within 2 s "
                     f"before the encounter: {late['collisions']}/{late['runs']}")
    pr = r["paired"]
    lines.append(f"  paired: {pr['reactive_only_collisions']} runs collide only without "
                 f"prediction, {pr['prediction_only_collisions']} only with it; median "
                 f"clearance gain {pr['clearance_gain_median_m']:+.3f} m")
    cv = r[PREDICTIONS[0]]
    ok = cv["collision_runs"] == 0 and cv["completed_rate"] >= 0.98 and cv["runs"] >= 300
    lines.append(f"targets (prediction): >= 300 runs, 0 collisions, >= 98 % completed: "
                 f"{'met' if ok else 'MISSED'}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- 2. solve time
def solve_time_scenario(mode: int, kind: str, steps: int = 300, fault_step: int = 100) -> Scenario:
    """The standard problem (``static``), with the eight :data:`MOVERS` instead of its
    obstacles (``moving``; sensed with 5 cm noise), or with the movers frozen where they are at
    t = 0 (``frozen``)."""
    settings = NMPCSettings(horizon=30, dt=0.1)
    d = standard_scenario(mode, steps, fault_step, settings).model_dump(mode="json")
    if kind == "moving":
        d["obstacles"] = [{"x": x, "y": y, "radius": MOVER_RADIUS, "vx": vx, "vy": vy,
                           "at_time": t} for x, y, vx, vy, t in MOVERS]  # fmt: skip
        d["noise"]["obstacle_std"] = 0.05
    elif kind == "frozen":
        d["obstacles"] = [{"x": x - vx * t, "y": y - vy * t, "radius": MOVER_RADIUS}
                          for x, y, vx, vy, t in MOVERS]  # fmt: skip
    elif kind != "static":
        raise ValueError(f"kind must be static, moving or frozen, got {kind!r}")
    d["name"] = f"solve-time-{kind}-mode{mode}"
    return scenario_from_dict(d)


def _loop(sim: Simulator, sc: Scenario) -> tuple[np.ndarray, list[Any], Any]:
    mpc = sim.nmpc_for(sc.robot_params(), sc.controller, sc.robot.footprint_radius)
    planner = RecordingPlanner(mpc)
    ctrl = NMPCController("perfect-state", planner, fault_model="true", estimator=False)
    res = sim.run(sc, controller=ctrl, stop_at_goal=False)
    return np.asarray(res.solve_ms, dtype=float), planner.records, res.metrics


def tracker_cost_us(count: int = len(MOVERS), steps: int = 2000) -> float:
    """Mean wall time [us] of one tracker step and forecast (N = 30) for ``count`` obstacles."""
    trk = ObstacleTracker(np.full(count, MOVER_RADIUS), 0.1, 0.05, 0.3)
    rng = np.random.default_rng(0)
    z = rng.normal(size=(steps, count, 2))
    trk.step(z[0])
    t0 = time.perf_counter()
    for k in range(1, steps):
        trk.step(z[k])
        trk.forecast(30)
    return (time.perf_counter() - t0) / (steps - 1) * 1e6


def run_solve_time(repeats: int, log: Log = print) -> dict[str, Any]:
    """Part 2: static, moving and frozen closed loops, interleaved, per-step minimum."""
    sim = Simulator()
    kinds = ("static", "moving", "frozen")
    times: dict[str, list[np.ndarray]] = {k: [] for k in kinds}
    stats: dict[str, dict[str, Any]] = {k: {"failed_steps": 0, "collisions": 0,
                                            "unavoidable": 0, "iterations": [],
                                            "min_clearance_m": math.inf} for k in kinds}
    for rep in range(repeats):
        for mode in range(4):
            for kind in kinds:
                ms, recs, m = _loop(sim, solve_time_scenario(mode, kind))
                if rep == 0:
                    times[kind].append(ms)
                    st = stats[kind]
                    st["failed_steps"] += sum(r.status in ("failed", "fallback") for r in recs)
                    st["collisions"] += m.collisions
                    st["unavoidable"] += m.collisions_unavoidable
                    st["iterations"] += [r.iterations for r in recs]
                    st["min_clearance_m"] = min(st["min_clearance_m"], m.min_clearance_m)
                else:
                    times[kind][mode] = np.minimum(times[kind][mode], ms)
    out: dict[str, Any] = {"repeats": repeats, "movers": len(MOVERS)}
    for kind in kinds:
        t = np.concatenate(times[kind])
        it = np.asarray(stats[kind].pop("iterations"))
        out[kind] = {"steps": int(t.size), "median_ms": float(np.median(t)),
                     "p95_ms": float(np.percentile(t, 95)), "p99_ms": float(np.percentile(t, 99)),
                     "max_ms": float(t.max()), "iterations_mean": float(it.mean()),
                     "iterations_median": float(np.median(it)), **stats[kind]}  # fmt: skip
    out["ratio_moving_static"] = out["moving"]["median_ms"] / out["static"]["median_ms"]
    out["ratio_moving_frozen"] = out["moving"]["median_ms"] / out["frozen"]["median_ms"]
    out["tracker_us_per_step"] = tracker_cost_us()
    log(format_solve_time(out))
    return out


def format_solve_time(r: dict[str, Any]) -> str:
    lines = [f"== 2. solve time, N = 30, modes 0-3 x 300 steps, per-step minimum of "
             f"{r['repeats']} runs (make_step wall time)"]  # fmt: skip
    head = (f"{'obstacles':<28}{'median':>8}{'p95':>8}{'p99':>8}{'max':>8}{'SQP it':>8}"
            f"{'failed':>8}{'coll.':>7}{'clear':>8}   [ms]")
    lines += [head, "-" * len(head)]
    names = {"static": "3 static (standard problem)", "moving": f"{r['movers']} moving (tracked)",
             "frozen": f"{r['movers']} static (movers frozen)"}
    for k, label in names.items():
        s = r[k]
        lines.append(f"{label:<28}{s['median_ms']:>8.3f}{s['p95_ms']:>8.3f}{s['p99_ms']:>8.3f}"
                     f"{s['max_ms']:>8.2f}{s['iterations_mean']:>8.2f}{s['failed_steps']:>8}"
                     f"{s['collisions']:>7}{s['min_clearance_m']:>8.3f}")
    ok = r["ratio_moving_static"] <= 1.5 and r["moving"]["failed_steps"] == 0
    lines.append(f"median moving / static {r['ratio_moving_static']:.2f} (target <= 1.5), "
                 f"moving / frozen {r['ratio_moving_frozen']:.2f}; tracker + forecast of "
                 f"{r['movers']} obstacles {r['tracker_us_per_step']:.0f} us per step (outside "
                 f"make_step); targets: {'met' if ok else 'MISSED'}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- 3. unavoidable
#: A pocket of three static obstacles around the start (open towards +x).
POCKET = ({"x": -0.75, "y": 0.0, "radius": 0.4}, {"x": -0.25, "y": 0.78, "radius": 0.4},
          {"x": -0.25, "y": -0.78, "radius": 0.4})  # fmt: skip


def encounter_scenarios() -> dict[str, dict[str, Any]]:
    """Designed encounters: two the robot cannot win, one it can."""
    base = {"dt": 0.1, "duration": 25.0, "start": [0.0, 0.0, 0.0], "noise": {"seed": 0}}
    return {
        "cornered": {**base, "name": "cornered", "waypoints": [[4.0, 0.0]],
                     "obstacles": [*POCKET, {"x": 1.0, "y": 0.0, "radius": 0.35, "vx": -0.4,
                                             "vy": 0.0}]},
        "outrun": {**base, "name": "outrun", "waypoints": [[6.0, 0.0]],
                   "faults": [{"wheel": 3, "time": 0.5}],
                   "obstacles": [{"x": 3.5, "y": 0.0, "radius": 0.3, "vx": -5.0, "vy": 0.0}]},
        "chased": {**base, "name": "chased", "waypoints": [[6.0, 0.0]],
                   "faults": [{"wheel": 3, "time": 0.5}],
                   "obstacles": [{"x": -1.5, "y": 0.0, "radius": 0.3, "vx": 0.9, "vy": 0.0}]},
    }  # fmt: skip


def run_unavoidable(log: Log = print) -> dict[str, Any]:
    """Part 3: the designed encounters with both predictions, contacts classified."""
    sim = Simulator()
    out: dict[str, Any] = {}
    lines = ["== 3. unavoidable encounters (contacts: time, closing speed / robot's escape "
             "speed [m/s], class)"]
    for name, d in encounter_scenarios().items():
        for pred in PREDICTIONS:
            sc = scenario_from_dict({**d, "controller": {"obstacle_prediction": pred}})
            res = sim.run(sc, controller="fault-aware")
            m = res.metrics
            contacts = [{"time_s": c.time_s, "closing_mps": c.closing_speed_mps,
                         "escape_mps": c.escape_speed_mps, "unavoidable": c.unavoidable}
                        for c in res.contacts]  # fmt: skip
            out[f"{name}/{pred}"] = {"status": m.status, "collisions": m.collisions,
                                     "collisions_unavoidable": m.collisions_unavoidable,
                                     "contacts": contacts}  # fmt: skip
            text = "; ".join(f"{c['time_s']:.2f} s {c['closing_mps']:.2f}/{c['escape_mps']:.2f} "
                             f"{'unavoidable' if c['unavoidable'] else 'avoidable'}"
                             for c in contacts) or "none"  # fmt: skip
            lines.append(f"{name:<9} {pred:<18} {m.status:<10} collision steps {m.collisions} "
                         f"({m.collisions_unavoidable} unavoidable); contacts: {text}")
    log("\n".join(lines))
    return out


# --------------------------------------------------------------------------- 4. built-ins
def run_builtins(names: Sequence[str] = BUILTINS, log: Log = print) -> dict[str, Any]:
    """Part 4: the built-in moving-obstacle scenarios with both predictions."""
    sim = Simulator()
    out: dict[str, Any] = {}
    lines = ["== 4. built-in scenarios, fault-aware (min clearance [m], collision steps)",
             f"{'scenario':<18}" + "".join(f"{p:>26}" for p in PREDICTIONS)]
    for name in names:
        row = f"{name:<18}"
        for pred in PREDICTIONS:
            d = load_scenario(name).model_dump(mode="json")
            d["controller"]["obstacle_prediction"] = pred
            m = sim.run(scenario_from_dict(d), controller="fault-aware").metrics
            out[f"{name}/{pred}"] = {"status": m.status, "min_clearance_m": m.min_clearance_m,
                                     "collisions": m.collisions,
                                     "time_to_goal_s": m.time_to_goal_s}  # fmt: skip
            row += f"{m.status:>12} {m.min_clearance_m:6.3f} {m.collisions:>3}    "
        lines.append(row)
    log("\n".join(lines))
    return out


def write_figures(out_dir: Path, name: str = "crossing-fault", log: Log = print) -> list[Path]:
    """``name`` with both predictions on one map, and the figures and animation of the run
    with prediction (``omnifault.viz``)."""
    from matplotlib.figure import Figure

    from omnifault.viz import animate, plot_comparison, save_figures

    sim = Simulator()
    runs = []
    for pred in PREDICTIONS:
        d = load_scenario(name).model_dump(mode="json")
        d["controller"]["obstacle_prediction"] = pred
        runs.append(sim.run(scenario_from_dict(d), controller="fault-aware"))
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(7.5, 6.5), layout="constrained")
    plot_comparison(runs, fig.add_subplot(), labels=[f"prediction: {p}" for p in PREDICTIONS])
    both = out_dir / f"{name}-predictions.png"
    fig.savefig(both, dpi=150)
    files = [both, *save_figures(runs[0], out_dir / name), *animate(runs[0], out_dir / name)]
    log("figures: " + ", ".join(str(f) for f in files))
    return files


# --------------------------------------------------------------------------- 5. CBF
def cbf_nlp(fns: OCPFunctions, N: int, decay: float) -> dict[str, ca.SX]:
    """The package's NLP (:func:`omnifault.control.problem.build_nlp`) with each obstacle row
    of stage ``k = 1..N`` replaced by ``h_k - (1 - decay) h_{k-1} >= -s`` (``h_k`` the
    clearance of ``x_k`` to the slot's disc of stage ``k``; ``decay = 1``: the distance form)."""
    nlp, lay, _, _ = build_nlp(fns, N)
    nx, nu, m = fns.nx, fns.nu, fns.max_obstacles
    w, p = nlp["x"], nlp["p"]
    X = ca.reshape(w[: (N + 1) * nx], nx, N + 1)
    S = w[(N + 1) * nx + N * nu :]
    start = nx + 6 * (N + 1) + 2 * nu  # p = [x0, ref, qw, gamma, offset, obs, ...]
    obs = ca.reshape(p[start : start + 3 * m * (N + 1)], 3, m * (N + 1))

    def h(k: int) -> ca.SX:
        o = obs[:, k * m : (k + 1) * m]
        return ca.vertcat(*[ca.sqrt((X[0, k] - o[0, j]) ** 2 + (X[1, k] - o[1, j]) ** 2
                                    + DIST_EPS**2) - o[2, j] for j in range(m)])  # fmt: skip

    rows = ca.vertcat(*[h(k) - (1.0 - decay) * h(k - 1) for k in range(1, N + 1)])
    n_eq = nx + N * nx
    g = nlp["g"]
    nlp["g"] = ca.vertcat(g[:n_eq], rows + S[: N * m], g[n_eq + N * m :])
    return nlp


class CbfIpoptBackend(IpoptBackend):
    """:class:`IpoptBackend` on :func:`cbf_nlp` (same variables, rows, bounds and warm start)."""

    def __init__(self, fns: OCPFunctions, settings: NMPCSettings, decay: float) -> None:
        super().__init__(fns, settings)
        self.name = f"ipopt-cbf{decay:g}"
        _, _, _, hess = build_nlp(fns, settings.horizon)
        nlp = cbf_nlp(fns, settings.horizon, decay)
        self.solver = ca.nlpsol("omf_nlp_cbf", "ipopt", nlp,
                                nlpsol_options(settings, "ipopt", "qrqp", hess))  # fmt: skip


def cbf_scenarios(draws: int) -> list[Scenario]:
    """The built-ins and the first ``draws`` runs of the campaign (prediction)."""
    from omnifault.campaign import load_campaign

    out = [load_scenario(n) for n in BUILTINS]
    camp = load_campaign(CAMPAIGN)
    out += [scenario_from_dict(camp.sample(i).scenario) for i in range(draws)]
    return out


def run_cbf(draws: int, decays: Sequence[float] = (1.0, 0.5, 0.2), log: Log = print
            ) -> dict[str, Any]:  # fmt: skip
    """Part 5: distance form (decay 1) against CBF forms, Ipopt, same scenarios."""
    sim = Simulator()
    scenarios = cbf_scenarios(draws)
    out: dict[str, Any] = {"scenarios": len(scenarios), "draws": draws}
    lines = [f"== 5. obstacle rows: distance form (decay 1) vs CBF h_k+1 >= (1 - decay) h_k, "
             f"CasADi + Ipopt, {len(scenarios)} missions ({len(BUILTINS)} built-ins, {draws} "
             "campaign draws)",
             f"{'form':<14}{'completed':>10}{'collisions':>11}{'min clear':>10}{'p10 clear':>10}"
             f"{'time to goal':>13}{'solve ms':>9}{'fallbk':>7}"]  # fmt: skip
    for decay in decays:
        rows = []
        for sc in scenarios:
            settings = sc.controller.model_copy(update={"solver": sc.controller.solver.model_copy(
                update={"method": "ipopt"})})  # fmt: skip
            mpc = NMPC(sc.robot_params(), settings, sc.robot.footprint_radius,
                       backend_factory=lambda f, st, d=decay: CbfIpoptBackend(f, st, d))
            m = sim.run(sc, controller=NMPCController("fault-aware", mpc, "estimated")).metrics
            rows.append(m)
        clear = np.array([m.min_clearance_m for m in rows])
        ttg = [m.time_to_goal_s for m in rows if m.time_to_goal_s is not None]
        key = "distance" if decay == 1.0 else f"cbf {decay:g}"
        out[key] = {
            "completed": sum(m.status == "completed" for m in rows),
            "collision_runs": sum(m.collisions > 0 for m in rows),
            "min_clearance_m": float(clear.min()),
            "clearance_p10_m": float(np.quantile(clear, 0.1)),
            "time_to_goal_mean_s": float(np.mean(ttg)) if ttg else None,
            "solve_median_ms": float(np.median([m.solver.median_ms for m in rows])),
            "fallbacks": sum(m.solver.fallbacks for m in rows),
        }
        r = out[key]
        lines.append(f"{key:<14}{r['completed']:>6}/{len(rows):<3}{r['collision_runs']:>11}"
                     f"{r['min_clearance_m']:>10.3f}{r['clearance_p10_m']:>10.3f}"
                     f"{r['time_to_goal_mean_s'] or math.nan:>13.2f}{r['solve_median_ms']:>9.2f}"
                     f"{r['fallbacks']:>7}")
    log("\n".join(lines))
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=None, help="campaign runs (default: the file's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3, help="solve-time repeats (per-step min)")
    ap.add_argument("--campaign-dir", default=None,
                    help="keep the two campaign directories here (default: a temporary one)")
    ap.add_argument("--skip-campaign", action="store_true")
    ap.add_argument("--skip-solve-time", action="store_true")
    ap.add_argument("--cbf", action="store_true", help="also part 5: the CBF form (Ipopt)")
    ap.add_argument("--cbf-draws", type=int, default=40, help="campaign draws of part 5")
    ap.add_argument("--figures", default=None,
                    help="write the crossing with both predictions and its figures here")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" /
                                         "moving_obstacles.json"))  # fmt: skip
    args = ap.parse_args(argv)
    report: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                    "platform": platform.platform(), "loadavg_start": os.getloadavg()},
    }
    t0 = time.perf_counter()
    if not args.skip_campaign:
        if args.campaign_dir:
            report["campaign"] = run_campaigns(args.runs, args.workers, Path(args.campaign_dir))
        else:
            with tempfile.TemporaryDirectory() as tmp:
                report["campaign"] = run_campaigns(args.runs, args.workers, Path(tmp))
    if not args.skip_solve_time:
        report["solve_time"] = run_solve_time(args.repeats)
    report["unavoidable"] = run_unavoidable()
    report["builtins"] = run_builtins()
    if args.cbf:
        report["cbf"] = run_cbf(args.cbf_draws)
    if args.figures:
        report["figures"] = [str(f) for f in write_figures(Path(args.figures))]
    report["machine"]["loadavg_end"] = os.getloadavg()
    report["wall_s"] = time.perf_counter() - t0
    print(f"load average start {report['machine']['loadavg_start'][0]:.2f}, end "
          f"{report['machine']['loadavg_end'][0]:.2f} on {os.cpu_count()} cores; "
          f"{report['wall_s']:.0f} s")
    write_report(report, args.out)
    return report


if __name__ == "__main__":
    main()
