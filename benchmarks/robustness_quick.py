"""Quick off-model check of the fault detector over a grid of plant and sensor errors.

Usage::

    python benchmarks/robustness_quick.py [--hours H] [--faults N] [--jams N] [--cells a,b]
        [--workers 2] [--seed 0] [--preset NAME] [--out benchmarks/results/robustness_quick.json]

Every run is one :meth:`omnifault.sim.Simulator.run` of the fault-aware controller (the
project's one closed loop). Cells are plant/sensor error sets: calibration (per-wheel radius,
body radius), motor lag, slip, pose latency, pose glitches, and the MuJoCo plant. Per cell:

* fault-free missions of 300 s (the paper's waypoints looped): false alarms (first or second
  decision) per fault-free hour, missions stopped as uncontrollable;
* single faults (locked, stuck, partial, free) on a random wheel at a random time: isolation,
  kind accuracy, delay median / p95, second-fault decisions, mission completion;
* transient jams (wheel locked for 1 s): recovered, and time from release to recovery.

A smaller sibling of ``benchmarks/robustness.py`` (the full benchmark); this one is for
iterating on the detector. Cells are drawn reproducibly from ``--seed``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from typing import Any

import numpy as np

PAPER_LOOP = [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2], [0, 0]]
KINDS = ("locked", "stuck", "partial", "free")


def cells(seed: int) -> dict[str, dict[str, Any]]:
    """Named plant/sensor error sets. ``grid-*`` are drawn over the benchmark's ranges."""
    out: dict[str, dict[str, Any]] = {
        "nominal": {},
        "issue": {"radius": [4.0, 4.0, 4.0], "body": 3.0, "tau": 0.08},
        "worst": {"radius": [5.0, -5.0, 5.0], "body": -5.0, "tau": 0.15, "slip": 2.0,
                  "latency": 1, "outliers": 0.01},
        "mujoco": {"plant": "mujoco", "radius": [3.0, 3.0, 3.0], "body": -3.0, "latency": 1,
                   "outliers": 0.01},
    }
    rng = np.random.default_rng(seed)
    for i in range(6):
        out[f"grid-{i}"] = {
            "radius": [float(x) for x in rng.uniform(-5, 5, 3).round(2)],
            "body": round(float(rng.uniform(-5, 5)), 2),
            "tau": round(float(rng.uniform(0, 0.15)), 3),
            "slip": round(float(rng.uniform(0, 2)), 2),
            "latency": int(rng.integers(0, 2)),
            "outliers": float(rng.choice([0.0, 0.005, 0.01])),
        }
    return out


ESTIMATOR: dict[str, Any] = {}
#: the robot's preset (``--preset``; None: the paper's three-wheel robot as written below)
PRESET: dict[str, Any] = {"name": None, "n": 3}


def scenario(cell: dict[str, Any], *, duration: float, waypoints: list[list[float]],
             faults: list[dict[str, Any]], name: str) -> dict[str, Any]:
    n = PRESET["n"]
    radius = list(cell.get("radius", [0.0, 0.0, 0.0]))
    # more wheels than the cell's three errors: the fourth gets the first one's, mirrored
    radius += [-radius[i % 3] for i in range(3, n)]
    mujoco = cell.get("plant") == "mujoco"
    plant: dict[str, Any] = {
        "type": "mujoco" if mujoco else "kinematic",
        "mismatch": {"wheel_radius_pct": radius[0] if mujoco else radius,
                     "body_radius_pct": cell.get("body", 0.0)},
    }
    if not mujoco:
        plant["motor_tau"] = cell.get("tau", 0.0)
        plant["slip"] = {"random_pct": cell.get("slip", 0.0)}
    robot: dict[str, Any] = (
        {"wheel_radius": 0.05, "body_radius": 0.20, "wheel_angles_deg": [0, 120, 240],
         "max_wheel_speed": 20.0, "footprint_radius": 0.25}
        if PRESET["name"] is None else {"preset": PRESET["name"], "footprint_radius": 0.25}
    )  # fmt: skip
    return {
        "name": name,
        "robot": robot,
        "dt": 0.1,
        "duration": duration,
        "start": [0.0, 0.0, 0.0],
        "waypoints": waypoints,
        "waypoint_tolerance": 0.10,
        "faults": faults,
        "noise": {"pose_std": [0.01, 0.01, 0.01], "wheel_std": 0.05, "seed": 0,
                  "latency_steps": cell.get("latency", 0),
                  "outlier_prob": cell.get("outliers", 0.0), "outlier_position": 0.10},
        "plant": plant,
        "estimator": dict(ESTIMATOR),
    }


def jobs(args: argparse.Namespace) -> list[dict[str, Any]]:
    all_cells = cells(args.seed)
    names = args.cells.split(",") if args.cells else list(all_cells)
    out = []
    ss = np.random.SeedSequence(args.seed)
    n_free = max(1, round(args.hours * 3600 / 300 / len(names)))
    for name in names:
        cell = all_cells[name]
        rng = np.random.default_rng(ss.spawn(1)[0])
        mj = cell.get("plant") == "mujoco"
        for i in range(n_free if not mj else max(1, n_free // 3)):
            sc = scenario(cell, duration=300.0, waypoints=PAPER_LOOP * 8, faults=[],
                          name=f"{name}-ff-{i}")
            out.append({"cell": name, "type": "fault-free", "scenario": sc,
                        "seed": int(rng.integers(2**31))})
        for i in range(args.faults if not mj else (max(1, args.faults // 2) if args.faults else 0)):
            kind = KINDS[i % len(KINDS)]
            f: dict[str, Any] = {"wheel": int(rng.integers(1, PRESET["n"] + 1)),
                                 "time": round(float(rng.uniform(5.0, 35.0)), 2), "kind": kind}
            if kind == "stuck":
                f["value"] = round(float(rng.choice([-1, 1]) * rng.uniform(1.0, 4.0)), 2)
            if kind == "partial":
                f["gamma"] = round(float(rng.uniform(0.3, 0.7)), 2)
            sc = scenario(cell, duration=120.0, waypoints=PAPER_LOOP, faults=[f],
                          name=f"{name}-{kind}-{i}")
            out.append({"cell": name, "type": kind, "scenario": sc,
                        "seed": int(rng.integers(2**31))})
        for i in range(args.jams if not mj else (max(1, args.jams // 2) if args.jams else 0)):
            t0 = round(float(rng.uniform(5.0, 35.0)), 2)
            f = {"wheel": int(rng.integers(1, PRESET["n"] + 1)), "time": t0, "kind": "locked",
                 "until": t0 + 1.0}
            sc = scenario(cell, duration=120.0, waypoints=PAPER_LOOP, faults=[f],
                          name=f"{name}-jam-{i}")
            out.append({"cell": name, "type": "jam", "scenario": sc,
                        "seed": int(rng.integers(2**31))})
    return out


_SIM: Any = None


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    global _SIM
    from omnifault.sim import Simulator

    if _SIM is None:
        _SIM = Simulator()
    t0 = time.perf_counter()
    res = _SIM.run(job["scenario"], controller="fault-aware", seed=job["seed"])
    m = res.metrics
    det = m.detection
    decisions = [d.to_dict() for d in res_detector_decisions(res)]
    events = getattr(det, "decisions", None)
    row = {
        "cell": job["cell"], "type": job["type"], "seed": job["seed"],
        "name": job["scenario"]["name"], "status": m.status,
        "completed": m.completed, "waypoints": [m.waypoints_reached, m.waypoints_total],
        "sim_time_s": float(res.t[-1]) if len(res.t) else 0.0,
        "detected": det.detected, "wheel": det.wheel, "delay_s": det.delay_s,
        "false_alarms": det.false_alarms, "kind": det.kind,
        "kind_confidence": getattr(det, "kind_confidence", None),
        "rejected": getattr(det, "rejected_samples", None),
        "calibration": getattr(det, "calibration", None),
        "events": events, "decisions": decisions,
        "uncontrollable": m.status == "uncontrollable",
        "wall_s": time.perf_counter() - t0,
    }
    faults = job["scenario"]["faults"]
    if faults:
        row["true_wheel"] = faults[0]["wheel"]
        row["onset_s"] = faults[0]["time"]
        row["until_s"] = faults[0].get("until")
    return row


def res_detector_decisions(res: Any) -> list[Any]:
    """Decisions of the run from the trace (first decision, second fault) when the metrics do
    not list them: mode changes of the decided mode."""
    from omnifault.estimation import FaultDecision

    out = []
    prev = 0
    for t, mode in zip(res.t, res.decided_mode, strict=True):
        if mode != prev:
            out.append(FaultDecision(float(t), int(mode), "", np.ones(3), np.zeros(3), 1.0))
            prev = mode
    return out


def _pct(v: list[float], q: float) -> float | None:
    return float(np.percentile(v, q)) if v else None


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def block(rs: list[dict[str, Any]]) -> dict[str, Any]:
        free = [r for r in rs if r["type"] == "fault-free"]
        hours = sum(r["sim_time_s"] for r in free) / 3600.0
        fa = sum(r["false_alarms"] for r in free)
        # decisions before the onset of faulty runs are false alarms too
        pre = [r for r in rs if r["type"] != "fault-free"]
        pre_hours = sum(min(r["onset_s"], r["sim_time_s"]) for r in pre) / 3600.0
        pre_fa = sum(r["false_alarms"] for r in pre)
        faulty = [r for r in rs if r["type"] in KINDS]
        det = [r for r in faulty if r["detected"]]
        iso = [r for r in det if r["wheel"] == r["true_wheel"]]
        kind_ok = [r for r in iso if r["kind"] == r["type"]
                   or (r["type"] == "free" and r["kind"] == "locked" and r.get("kinematic"))]
        delays = [r["delay_s"] for r in iso]
        second = [r for r in faulty if r["uncontrollable"] or _second(r)]
        jams = [r for r in rs if r["type"] == "jam"]
        rec = [r for r in jams if _recovery_s(r) is not None and _recovery_s(r) <= 1.0]
        out = {
            "fault_free_hours": hours, "false_alarms": fa,
            "false_alarms_per_h": fa / hours if hours else None,
            "pre_onset_hours": pre_hours, "pre_onset_false_alarms": pre_fa,
            "fault_free_stopped": sum(r["uncontrollable"] for r in free),
            "faulty_runs": len(faulty), "isolated": len(iso), "kind_ok": len(kind_ok),
            "isolation": len(iso) / len(faulty) if faulty else None,
            "kind_accuracy": len(kind_ok) / len(iso) if iso else None,
            "delay_median_s": _pct(delays, 50), "delay_p95_s": _pct(delays, 95),
            "second_faults": len(second),
            "completed": sum(r["completed"] for r in faulty) / len(faulty) if faulty else None,
            "jams": len(jams), "recovered_1s": len(rec),
            "rejected_per_h": (sum(r["rejected"] or 0 for r in free) / hours
                               if hours else None),
        }
        for k in KINDS:
            ks = [r for r in faulty if r["type"] == k]
            ok = [r for r in ks if r["detected"] and r["wheel"] == r["true_wheel"]]
            out[f"{k}_isolated"] = f"{len(ok)}/{len(ks)}"
            out[f"{k}_kinds"] = [r["kind"] for r in ok]
        return out

    by_cell: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_cell.setdefault(r["cell"], []).append(r)
    summary = {c: block(rs) for c, rs in by_cell.items()}
    summary["pooled-kinematic"] = block([r for r in rows if r["cell"] != "mujoco"])
    summary["pooled"] = block(rows)
    return summary


def _second(r: dict[str, Any]) -> bool:
    ev = r.get("events")
    if ev:
        return any(e["event"] == "second fault" for e in ev)
    return False


def _recovery_s(r: dict[str, Any]) -> float | None:
    ev = r.get("events") or []
    for e in ev:
        if e["event"] == "recovered" and r.get("until_s") is not None:
            return float(e["time_s"]) - float(r["until_s"])
    return None


def fmt(summary: dict[str, Any]) -> str:
    def f(x: Any, d: int = 2) -> str:
        if x is None:
            return "-"
        if isinstance(x, float):
            return f"{x:.{d}f}"
        return str(x)

    lines = [f"{'cell':18s} {'ff h':>5s} {'FA':>3s} {'FA/h':>5s} {'stop':>4s} {'iso':>6s} "
             f"{'kind':>6s} {'d50':>5s} {'d95':>5s} {'2nd':>3s} {'done':>5s} {'jam':>5s} "
             f"{'rej/h':>6s} {'pre h/FA':>8s}  L/S/P/F isolated"]
    for c, s in summary.items():
        lines.append(
            f"{c:18s} {f(s['fault_free_hours'], 1):>5s} {s['false_alarms']:>3d} "
            f"{f(s['false_alarms_per_h']):>5s} {s['fault_free_stopped']:>4d} "
            f"{f(s['isolation']):>6s} {f(s['kind_accuracy']):>6s} "
            f"{f(s['delay_median_s']):>5s} {f(s['delay_p95_s']):>5s} {s['second_faults']:>3d} "
            f"{f(s['completed']):>5s} {s['recovered_1s']:>2d}/{s['jams']:<2d} "
            f"{f(s['rejected_per_h'], 0):>6s} "
            f"{f(s['pre_onset_hours'], 1):>5s}/{s['pre_onset_false_alarms']:<2d}  "
            + " ".join(s[f"{k}_isolated"] for k in KINDS)
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=2.0, help="fault-free hours in all")
    ap.add_argument("--faults", type=int, default=8, help="faulty runs per cell")
    ap.add_argument("--jams", type=int, default=4, help="transient jams per cell")
    ap.add_argument("--cells", default="", help="comma-separated cell names (default all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/robustness_quick.json")
    ap.add_argument("--estimator", default="{}", help="detector settings (JSON) for every run")
    ap.add_argument("--preset", default=None,
                    help="robot preset (omni4-x, mecanum4, ...; default the paper's robot)")
    args = ap.parse_args(argv)
    ESTIMATOR.update(json.loads(args.estimator))
    if args.preset is not None:
        from omnifault.model import PRESETS, RobotParams

        if args.preset not in PRESETS:
            ap.error(f"--preset must be one of {', '.join(PRESETS)}, got {args.preset!r}")
        PRESET.update(name=args.preset, n=RobotParams.preset(args.preset).n_wheels)
    js = jobs(args)
    for j in js:
        j["kinematic"] = j["scenario"]["plant"]["type"] == "kinematic"
    print(f"{len(js)} runs", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    rows = []
    with mp.get_context("fork").Pool(args.workers) as pool:
        for i, r in enumerate(pool.imap_unordered(run_job, js)):
            rows.append(r)
            if (i + 1) % 20 == 0:
                print(f"{i + 1}/{len(js)} {time.perf_counter() - t0:.0f} s", file=sys.stderr,
                      flush=True)
    kin = {j["scenario"]["name"]: j["kinematic"] for j in js}
    for r in rows:
        r["kinematic"] = kin[r["name"]]
    summary = summarise(rows)
    print(fmt(summary))
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump({"args": vars(args), "cells": cells(args.seed), "summary": summary,
                   "runs": rows}, fh, indent=1, default=str)
    print(f"wrote {args.out} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
