"""Four-wheel bases (omni4-x, mecanum4): single and double faults, healthy hours, solve time.

The same as ``omnifault bench four-wheels``.

Grid, per preset:

* every single fault: each wheel x locked / free / partial (gamma U(0.2, 0.7)) / stuck
  (+-U(2, 5) rad/s), onset U(5, 20) s;
* every double fault: each pair of wheels x locked / free for each, the first of the pair
  (drawn at random) at U(5, 20) s, the second U(3, 8) s later (before the mission ends);
* healthy missions (the waypoints looped for up to 600 s) for false alarms, and the same
  healthy missions with the three-wheel default robot (omni3) for the NMPC solve time.

Missions: the paper's (``paper``) and the one with obstacles (``paper-obstacles``), with the
robot of the preset, a jittered start (+-0.2 m, +-0.2 m, +-0.3 rad), two pose-noise levels and
a noise seed per run. Each double fault is classed by the package's Lie analysis
(:func:`omnifault.analysis.lie.controllability`): ``double-controllable`` or
``double-uncontrollable``. Every run goes through :func:`omnifault.sim.run_scenario` and is
recorded with its seed and what was drawn; :func:`scenario_of` rebuilds its scenario.

Figures per preset and case: runs, success (completed) with its Wilson 95 % lower bound for the
controllable cases, runs with collisions, for the uncontrollable ones the share stopped within
1 s of the uncontrollable decision (and the longest stop), detection delay median / p95,
isolation (decided wheel = first faulty wheel), kind correct; healthy: false alarms and
simulated hours; solve time median, four wheels against three (target <= 1.5x).

Usage::

    python benchmarks/four_wheels.py                 # full: 386 runs, about 13 min on 2 cores
    python benchmarks/four_wheels.py --quick         # about 20 runs
    python benchmarks/four_wheels.py --seed 3 --workers 1 --out benchmarks/results/four_wheels.json
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Iterable
from itertools import combinations
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from output import load_average, write_report  # noqa: E402

from omnifault.analysis.lie import controllability  # noqa: E402
from omnifault.campaign import wilson_interval  # noqa: E402
from omnifault.config import load_scenario, scenario_from_dict  # noqa: E402
from omnifault.sim import SimResult, run_scenario  # noqa: E402

PRESETS = ("omni4-x", "mecanum4")
#: The robot section of each preset (as in the built-in scenarios omni4x-fault, mecanum-fault).
ROBOTS: dict[str, dict[str, Any]] = {
    "omni4-x": {"preset": "omni4-x", "wheel_radius": 0.05, "body_radius": 0.20,
                "max_wheel_speed": 20.0, "footprint_radius": 0.25},
    "mecanum4": {"preset": "mecanum4", "lx": 0.20, "ly": 0.15, "wheel_radius": 0.05,
                 "max_wheel_speed": 20.0, "footprint_radius": 0.30},
}  # fmt: skip
MISSIONS = ("paper", "paper-obstacles")
SINGLE_KINDS = ("locked", "free", "partial", "stuck")
DOUBLE_KINDS = ("locked", "free")
CASES = ("single", "double-controllable", "double-uncontrollable")
FAULT_DURATION_S = 100.0
HEALTHY_DURATION_S = 600.0
FIRST_ONSET_S = (5.0, 20.0)
SECOND_AFTER_S = (3.0, 8.0)
START_JITTER = (0.2, 0.2, 0.3)
POSE_STD = ([0.01, 0.01, 0.01], [0.03, 0.03, 0.02])
#: at rest: the true pose moves slower than this [m/s] from then on
REST_SPEED = 0.01
#: the uncontrollable decision must bring the robot to rest within this [s]
STOP_TARGET_S = 1.0
SOLVE_RATIO_TARGET = 1.5
N_WHEELS = 4


# ------------------------------------------------------------------ the grid
def fault_case(preset: str, faults: list[dict[str, Any]]) -> str:
    """``none``, ``single``, ``double-controllable`` or ``double-uncontrollable`` (Lie rank
    condition of the failed wheels, locked or free, on the preset's geometry)."""
    if not faults:
        return "none"
    if len(faults) == 1:
        return "single"
    params = scenario_from_dict(_base("paper", preset)).robot.to_params()
    wheels = [int(f["wheel"]) for f in faults]
    free = [int(f["wheel"]) for f in faults if f["kind"] == "free"]
    ok = controllability(params, wheels, free).controllable
    return "double-controllable" if ok else "double-uncontrollable"


def grid(quick: bool, seed: int) -> list[dict[str, Any]]:
    """Every run of the benchmark (what to draw, not yet drawn), with its seed.

    The run's seed is a :class:`numpy.random.SeedSequence` child of ``seed``; the draws
    (onsets, start, noise level, noise seed) come from it alone.
    """
    cells: list[dict[str, Any]] = []
    singles = [(w, k) for w in range(1, N_WHEELS + 1) for k in SINGLE_KINDS]
    doubles = [(pair, kinds) for pair in combinations(range(1, N_WHEELS + 1), 2)
               for kinds in [(a, b) for a in DOUBLE_KINDS for b in DOUBLE_KINDS]]  # fmt: skip
    for preset in PRESETS:
        if quick:
            pick = np.random.default_rng([seed, len(cells)])
            sel_s = [singles[i] for i in pick.choice(len(singles), 4, replace=False)]
            # one double fault of each kind pair (adjacent and opposite wheels both appear)
            sel_d = [((1, 2), ("locked", "locked")), ((1, 3), ("locked", "free")),
                     ((2, 4), ("free", "locked")), ((3, 4), ("free", "free"))]  # fmt: skip
            reps_s, reps_d, healthy, duration = 1, 1, 2, 60.0
        else:
            sel_s, sel_d = singles, doubles
            reps_s, reps_d, healthy, duration = 2, 2, 30, HEALTHY_DURATION_S
        for m_i, mission in enumerate(MISSIONS):
            for rep in range(reps_s):
                for w, k in sel_s:
                    if quick and (rep + m_i + w) % 2:
                        continue  # quick: each fault on one mission only
                    cells.append({"preset": preset, "mission": mission, "kind": "fault",
                                  "wheels": [w], "kinds": [k]})  # fmt: skip
            for rep in range(reps_d):
                for pair, kinds in sel_d:
                    if quick and (rep + m_i + pair[0]) % 2:
                        continue
                    cells.append({"preset": preset, "mission": mission, "kind": "fault",
                                  "wheels": list(pair), "kinds": list(kinds)})  # fmt: skip
        for h in range(healthy):
            mission = MISSIONS[h % len(MISSIONS)]
            cells.append({"preset": preset, "mission": mission, "kind": "healthy",
                          "wheels": [], "kinds": [], "duration": duration, "match": h})
    # the three-wheel robot on the first healthy missions of the first preset (same draws)
    n3 = 2 if quick else 6
    first = [c for c in cells if c["kind"] == "healthy" and c["preset"] == PRESETS[0]][:n3]
    cells += [dict(c, preset="omni3") for c in first]
    for c in cells:  # the Lie analysis once, here, not in every worker
        faults = [{"wheel": w, "kind": k} for w, k in zip(c["wheels"], c["kinds"], strict=True)]
        c["case"] = "none" if c["preset"] == "omni3" else fault_case(c["preset"], faults)
    children = np.random.SeedSequence(seed).spawn(len(cells))
    for i, (cell, ss) in enumerate(zip(cells, children, strict=True)):
        # the omni3 twin draws what its four-wheel healthy run drew
        cell["run"] = i
        cell["seed"] = int(ss.generate_state(1, np.uint32)[0])
    by_key = {(c["mission"], c.get("match")): c["seed"] for c in cells
              if c["kind"] == "healthy" and c["preset"] == PRESETS[0]}  # fmt: skip
    for c in cells:
        if c["preset"] == "omni3":
            c["seed"] = by_key[(c["mission"], c["match"])]
    return _interleave(cells)


def _interleave(cells: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Round robin: a four-wheel healthy run, its omni3 twin (both see the same load), one run
    of each fault case in turn; the long healthy runs start early (they set the wall time)."""
    three = [c for c in cells if c["preset"] == "omni3"]
    four = [c for c in cells if c["kind"] == "healthy" and c["preset"] != "omni3"]
    by_case = [[c for c in cells if c["kind"] != "healthy" and c["case"] == case]
               for case in CASES]  # fmt: skip
    faults = [g[i] for i in range(max(map(len, by_case))) for g in by_case if i < len(g)]
    out: list[dict[str, Any]] = []
    for i in range(max(len(four), len(faults))):
        out += [c[i] for c in (four, three) if i < len(c)]
        if i < len(faults):
            out.append(faults[i])
    return out


def _base(mission: str, preset: str) -> dict[str, Any]:
    d = load_scenario(mission).model_dump(mode="json")
    d["robot"] = ({"wheel_radius": 0.05, "body_radius": 0.20, "wheel_angles_deg": [0, 120, 240],
                   "max_wheel_speed": 20.0, "footprint_radius": 0.25}
                  if preset == "omni3" else dict(ROBOTS[preset]))  # fmt: skip
    return d


def draw(cell: dict[str, Any]) -> dict[str, Any]:
    """What the run's seed draws: onsets, fault values, start, noise level and seed."""
    rng = np.random.default_rng(cell["seed"])
    t0 = float(rng.uniform(*FIRST_ONSET_S))
    order = list(rng.permutation(len(cell["wheels"])))
    faults: list[dict[str, Any]] = []
    t = t0
    for j in order:
        f: dict[str, Any] = {"wheel": cell["wheels"][j], "time": round(t, 2),
                             "kind": cell["kinds"][j]}  # fmt: skip
        if f["kind"] == "partial":
            f["gamma"] = round(float(rng.uniform(0.2, 0.7)), 3)
        if f["kind"] == "stuck":
            f["value"] = round(float(rng.choice([-1.0, 1.0]) * rng.uniform(2.0, 5.0)), 3)
        faults.append(f)
        t += float(rng.uniform(*SECOND_AFTER_S))
    start = [round(float(rng.uniform(-a, a)), 4) for a in START_JITTER]
    pose_std = POSE_STD[int(rng.integers(len(POSE_STD)))]
    return {"faults": faults, "start": start, "pose_std": pose_std,
            "noise_seed": int(rng.integers(2**31))}  # fmt: skip


def scenario_of(row: dict[str, Any]) -> dict[str, Any]:
    """The scenario of a recorded run (a row of the report's ``runs``)."""
    d = _base(row["mission"], row["preset"])
    d["name"] = f"four-wheels-{row['run']}"
    d["faults"] = row["faults"]
    d["start"] = row["start"]
    d["noise"] = dict(d["noise"], pose_std=row["pose_std"], seed=row["noise_seed"])
    if row["kind"] == "healthy":
        d["duration"] = row["duration"]
        laps = math.ceil(row["duration"] / 30.0)  # a lap takes at least 30 s
        d["waypoints"] = d["waypoints"] * laps
    else:
        d["duration"] = FAULT_DURATION_S
    return d


# ------------------------------------------------------------------ one run
def stop_after_decision(res: SimResult) -> float | None:
    """Time [s] from the uncontrollable decision until the true pose is at rest (slower than
    ``REST_SPEED`` from then on, up to the end of the run); ``None`` without such a decision
    or if the robot is still moving when the run ends."""
    k_dec = np.flatnonzero(np.asarray(res.decided_mode) == -1)
    if k_dec.size == 0:
        return None
    k0 = int(k_dec[0])
    dt = float(res.mission.dt)
    xy = np.vstack([np.asarray(res.q_true)[:, :2], np.asarray(res.q_end)[None, :2]])
    speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) / dt  # speed[k]: over period k
    moving = np.flatnonzero(speed[k0:] >= REST_SPEED)
    if moving.size and moving[-1] == speed.size - 1 - k0:
        return None  # still moving in the last period
    k_rest = k0 + (int(moving[-1]) + 1 if moving.size else 0)
    return round(max(0.0, k_rest * dt - float(res.t[k0])), 6)


def held_kind(decisions: list[dict[str, Any]], wheel: int | None) -> str | None:
    """The fault kind the detector last held for ``wheel`` before any second fault (the
    metrics' ``detection.kind`` follows the latest decision, of whichever wheel)."""
    kind = None
    for d in decisions:
        if d["event"] not in ("decided", "kind"):
            break
        if d["wheel"] == wheel:
            kind = d["kind"]
    return kind


def run_cell(cell: dict[str, Any]) -> dict[str, Any]:
    """Draw, run and score one cell; the row keeps everything to re-run it."""
    row = dict(cell) | draw(cell)
    if cell["kind"] == "healthy":
        row["faults"] = []
    res = run_scenario(scenario_of(row), controller="fault-aware")
    m = res.metrics.to_dict()
    det = m["detection"]
    solve = np.asarray(res.solve_ms, dtype=float)
    solve = solve[np.isfinite(solve)]
    first = row["faults"][0] if row["faults"] else None
    stop = m.get("stop_after_decision_s")
    row.update({
        "package_fault_case": m.get("fault_case"),
        "status": m["status"],
        "waypoints_reached": m["waypoints_reached"],
        "waypoints_total": m["waypoints_total"],
        "collisions": m["collisions"],
        "min_clearance_m": m["min_clearance_m"],
        "detected": bool(det["detected"]),
        "decided_wheel": det["wheel"],
        "decided_kind": held_kind(det["decisions"], det["wheel"]),
        "detection_kind": det["kind"],
        "delay_s": det["delay_s"],
        "false_alarms": det["false_alarms"],
        "decisions": det["decisions"],
        "isolated": first is not None and det["wheel"] == first["wheel"],
        "kind_correct": first is not None
        and held_kind(det["decisions"], det["wheel"]) == first["kind"],
        "stop_after_decision_s": stop if "stop_after_decision_s" in m
        else stop_after_decision(res),
        "stop_from_package": "stop_after_decision_s" in m,
        "simulated_s": float(res.t[-1] + res.mission.dt) if len(res.t) else 0.0,
        "solve_median_ms": float(np.median(solve)) if solve.size else None,
        "solve_ms": solve.tolist() if cell["kind"] == "healthy" else [],
        "solver_failures": m["solver"]["failures"],
        "last_fault_reached": not row["faults"] or res.t[-1] >= row["faults"][-1]["time"],
    })
    return row


# ------------------------------------------------------------------ figures
def _quantile(v: Iterable[float | None], q: float) -> float | None:
    a = np.array([x for x in v if x is not None], dtype=float)
    return float(np.quantile(a, q)) if a.size else None


def _share(k: int, n: int) -> float | None:
    return k / n if n else None


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Figures per preset and case, healthy driving and the solve-time ratio."""
    out: dict[str, Any] = {"cases": {}, "single_by_kind": {}, "healthy": {}, "solve": {}}
    for preset in PRESETS:
        for case in CASES:
            rs = [r for r in rows if r["preset"] == preset and r["case"] == case]
            n = len(rs)
            ok = sum(r["status"] == "completed" for r in rs)
            cell: dict[str, Any] = {
                "runs": n,
                "completed": ok,
                "success": _share(ok, n),
                "runs_with_collision": sum(r["collisions"] > 0 for r in rs),
                "detected": sum(r["detected"] for r in rs),
                "delay_median_s": _quantile((r["delay_s"] for r in rs), 0.5),
                "delay_p95_s": _quantile((r["delay_s"] for r in rs), 0.95),
                "isolation": _share(sum(r["isolated"] for r in rs), n),
                "kind_correct": _share(sum(r["kind_correct"] for r in rs), n),
                "last_fault_not_reached": sum(not r["last_fault_reached"] for r in rs),
                "solver_failures": sum(r["solver_failures"] for r in rs),
                "statuses": {s: sum(r["status"] == s for r in rs)
                             for s in sorted({r["status"] for r in rs})},  # fmt: skip
            }
            if case != "single":
                second = [r for r in rs if _second_decided(r)]
                cell |= {"second_fault_decided": len(second),
                         "completed_second_fault_decided": sum(r["status"] == "completed"
                                                               for r in second)}  # fmt: skip
            if case == "double-uncontrollable":
                stops = [r["stop_after_decision_s"] for r in rs]
                quick = sum(s is not None and s <= STOP_TARGET_S for s in stops)
                cell |= {
                    "decided_uncontrollable": sum(r["status"] == "uncontrollable" for r in rs),
                    "stopped_within_1s": quick,
                    "stopped_within_1s_share": _share(quick, n),
                    "stop_max_s": max((s for s in stops if s is not None), default=None),
                }
            else:
                ci = wilson_interval(ok, n)
                cell["success_wilson95_low"] = None if ci is None else ci[0]
            out["cases"][f"{preset}/{case}"] = cell
        for kind in SINGLE_KINDS:
            rs = [r for r in rows if r["preset"] == preset and r["case"] == "single"
                  and r["faults"][0]["kind"] == kind]  # fmt: skip
            n = len(rs)
            out["single_by_kind"][f"{preset}/{kind}"] = {
                "runs": n,
                "completed": sum(r["status"] == "completed" for r in rs),
                "detected": sum(r["detected"] for r in rs),
                "isolation": _share(sum(r["isolated"] for r in rs), n),
                "kind_correct": _share(sum(r["kind_correct"] for r in rs), n),
                "kinds_held": {k: sum(str(r["decided_kind"]) == k for r in rs)
                               for k in sorted({str(r["decided_kind"]) for r in rs})},
                "delay_median_s": _quantile((r["delay_s"] for r in rs), 0.5),
            }
        hs = [r for r in rows if r["preset"] == preset and r["kind"] == "healthy"]
        hours = sum(r["simulated_s"] for r in hs) / 3600.0
        fa = sum(r["false_alarms"] for r in hs)
        out["healthy"][preset] = {
            "runs": len(hs), "simulated_h": hours, "false_alarms": fa,
            "runs_with_false_alarm": sum(r["false_alarms"] > 0 or r["detected"] for r in hs),
            "false_alarms_per_h": fa / hours if hours else None,
            # a looped mission ends at its duration: "timeout" is the healthy outcome
            "stopped": sum(r["status"] not in ("completed", "timeout") for r in hs),
            "runs_with_collision": sum(r["collisions"] > 0 for r in hs),
        }
    three = [r for r in rows if r["preset"] == "omni3"]
    med3 = _median_solve(three)
    out["solve"]["omni3"] = {"runs": len(three), "median_ms": med3}
    for preset in PRESETS:
        hs = [r for r in rows if r["preset"] == preset and r["kind"] == "healthy"]
        twins = {(r["mission"], r["match"]) for r in three}
        matched = [r for r in hs if (r["mission"], r.get("match")) in twins]
        med = _median_solve(hs)
        med_m = _median_solve(matched)
        out["solve"][preset] = {
            "runs": len(hs), "median_ms": med,
            "ratio_to_omni3": med / med3 if med and med3 else None,
            "matched_runs": len(matched), "matched_median_ms": med_m,
            "matched_ratio_to_omni3": med_m / med3 if med_m and med3 else None,
        }
    return out


def _second_decided(row: dict[str, Any]) -> bool:
    return any(d["event"] == "second fault" for d in row["decisions"])


def _median_solve(rows: list[dict[str, Any]]) -> float | None:
    v = [x for r in rows for x in r["solve_ms"]]
    return float(np.median(v)) if v else None


def _f(x: float | None, fmt: str = "{:.2f}") -> str:
    return "-" if x is None else fmt.format(x)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def format_report(rep: dict[str, Any]) -> str:
    s = rep["summary"]
    lines = [f"four-wheel bases: {rep['runs']} runs, seed {rep['seed']}, "
             f"{'quick' if rep['quick'] else 'full'}; wall {rep['wall_s']:.0f} s, "
             f"{rep['workers']} workers; load average {rep['load_average_start']} -> "
             f"{rep['load_average_end']}", ""]  # fmt: skip
    head = (f"{'preset / case':34s} {'runs':>5s} {'success':>8s} {'W95 low':>8s} {'coll':>5s} "
            f"{'stop<1s':>8s} {'stop max':>8s} {'delay med':>9s} {'p95':>6s} {'isol':>7s} "
            f"{'kind':>7s}")  # fmt: skip
    lines += [head, "-" * len(head)]
    for key, c in s["cases"].items():
        unc = key.endswith("double-uncontrollable")
        lines.append(
            f"{key:34s} {c['runs']:5d} {_pct(c['success']):>8s} "
            f"{'' if unc else _pct(c['success_wilson95_low']):>8s} "
            f"{c['runs_with_collision']:5d} "
            f"{_pct(c['stopped_within_1s_share']) if unc else '':>8s} "
            f"{_f(c['stop_max_s']) + ' s' if unc and c['stop_max_s'] is not None else '':>8s} "
            f"{_f(c['delay_median_s']):>7s} s {_f(c['delay_p95_s']):>6s} "
            f"{_pct(c['isolation']):>7s} {_pct(c['kind_correct']):>7s}"
        )
    lines += ["", "single faults by kind: runs, completed, detected, isolation, kind correct "
              "(kinds the detector held), delay median"]  # fmt: skip
    for key, c in s["single_by_kind"].items():
        held = ", ".join(f"{k} {v}" for k, v in c["kinds_held"].items())
        lines.append(f"  {key:18s} {c['runs']:3d} {c['completed']:3d} {c['detected']:3d} "
                     f"{_pct(c['isolation']):>7s} {_pct(c['kind_correct']):>7s} ({held}) "
                     f"{_f(c['delay_median_s'])} s")  # fmt: skip
    lines += ["", "double faults: runs whose second fault was decided (of them completed)"]
    for key, c in s["cases"].items():
        if "second_fault_decided" in c:
            lines.append(f"  {key:34s} {c['second_fault_decided']:3d} of {c['runs']:3d} "
                         f"({c['completed_second_fault_decided']} completed)")
    lines.append("")
    for preset, h in s["healthy"].items():
        lines.append(
            f"healthy {preset:9s}: {h['runs']} runs, {h['simulated_h']:.2f} h simulated, "
            f"{h['false_alarms']} false alarms ({h['runs_with_false_alarm']} runs), "
            f"{h['stopped']} stopped early, {h['runs_with_collision']} with collisions"
        )
    lines.append("")
    o3 = s["solve"]["omni3"]
    lines.append(f"NMPC solve median, healthy runs: omni3 {_f(o3['median_ms'], '{:.3f}')} ms "
                 f"({o3['runs']} runs)")  # fmt: skip
    for preset in PRESETS:
        p = s["solve"][preset]
        lines.append(
            f"  {preset:9s} {_f(p['median_ms'], '{:.3f}')} ms ({p['runs']} runs): "
            f"{_f(p['ratio_to_omni3'])}x; on the omni3 runs' missions "
            f"{_f(p['matched_median_ms'], '{:.3f}')} ms: {_f(p['matched_ratio_to_omni3'])}x "
            f"(target <= {SOLVE_RATIO_TARGET}x)"
        )
    lines.append(f"load average {rep['load_average_end']} ({os.cpu_count()} CPUs)")
    return "\n".join(lines)


# ------------------------------------------------------------------ main
def run_benchmark(quick: bool, seed: int, workers: int, limit: int | None = None,
                  progress: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Run the grid (the first ``limit`` runs when given) and return the report."""
    load0 = load_average()
    wall0 = time.perf_counter()
    cells = grid(quick, seed)
    if limit is not None:
        cells = cells[:limit]
    rows: list[dict[str, Any]] = []
    if workers > 1:
        with mp.get_context("spawn").Pool(workers) as pool:
            for row in pool.imap_unordered(run_cell, cells):
                rows.append(row)
                if progress:
                    progress(f"[{len(rows)}/{len(cells)}] run {row['run']} {row['preset']} "
                             f"{row['case']} {row['status']}")  # fmt: skip
    else:
        for cell in cells:
            rows.append(run_cell(cell))
            if progress:
                progress(f"[{len(rows)}/{len(cells)}] run {rows[-1]['run']}")
    rows.sort(key=lambda r: r["run"])
    return {
        "seed": seed, "quick": quick, "workers": workers, "runs": len(rows),
        "load_average_start": load0, "load_average_end": load_average(),
        "cpus": os.cpu_count(), "wall_s": time.perf_counter() - wall0,
        "summary": summarise(rows), "runs_detail": rows,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="about 20 runs (under 2 min)")
    ap.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes (default 2; 1: in this process)")
    ap.add_argument("--limit", type=int, default=None, help="run only the first N runs")
    ap.add_argument("--out", default="benchmarks/results/four_wheels.json",
                    help="JSON output file")
    args = ap.parse_args(argv)
    if args.seed < 0:
        ap.error(f"--seed must be >= 0, got {args.seed}")
    if args.workers < 1:
        ap.error(f"--workers must be >= 1, got {args.workers}")
    if args.limit is not None and args.limit < 1:
        ap.error(f"--limit must be >= 1, got {args.limit}")
    rep = run_benchmark(args.quick, args.seed, args.workers, args.limit,
                        progress=lambda m: print(m, file=sys.stderr, flush=True))
    print(format_report(rep))
    write_report(rep, args.out)
    return rep


if __name__ == "__main__":
    main()
