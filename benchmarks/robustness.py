"""Robustness off-model: calibration errors, slip, motor lag, late and glitching poses, other
plants (same as ``omnifault bench robustness``).

Every run goes through the package's own campaign machinery (``omnifault.campaign``: sampled
scenarios, seeds from ``SeedSequence``, a resumable journal per campaign, local workers), so the
benchmark can be interrupted and resumed, and any row replayed alone with
``omnifault campaign <dir>/campaign.yaml --replay RUN --out DIR``.

Grid. Each run draws one *error profile* (the cell) and, within it, random errors:

* ``nominal``      -- the controller's own model;
* ``calibration``  -- wheel radii off by U(-5, 5) % each (independent signs; on MuJoCo each
  wheel is built with its radius), body radius by U(-5, 5) %;
* ``actuators``    -- calibration, plus a motor lag U(0, 150) ms, random slip U(0, 2) % and
  directional slip U(0, 2) % (kinematic plant; the MuJoCo plants have their own servo dynamics
  and contact slip);
* ``sensing``      -- calibration, plus a pose latency of 0 or 1 period and pose glitches of
  10 cm in 0 or 1 % of the samples;
* ``all``          -- everything above at once.

Besides single faults and fault-free driving, each cell runs transient jams (the wheel blocks
for about 1 s, then turns again: the decision must be withdrawn within 1 s of the wheel turning
again) and 30 s fault-free runs whose final calibration estimate is compared with the sampled
errors.

Plants: ``kinematic``, ``mujoco`` (capsule wheels) and ``rollers`` (MuJoCo with passive roller
bodies, when the installed package has that wheel model). Missions: fault-free driving (the
paper's waypoints looped, 400 s) for the false-alarm rate, and single faults (locked, stuck,
partial, and free-spinning on the MuJoCo plants) on the paper's obstacle mission at a random
wheel and onset.

Figures, per cell and pooled: false alarms (a first decision in a fault-free run, and runs
stopped as uncontrollable without a second fault) per fault-free hour, missed detections,
delay median / p95, isolation rate, kind accuracy, mission success with its 95 % Wilson
interval. Targets (issue "Robust on a real robot"): 0 false alarms in >= 10 fault-free hours
pooled; single faults: success >= 99 % over >= 300 runs, isolation >= 99 %, kind accuracy
>= 95 %, delay median <= 0.5 s, p95 <= 1.5 s.

Usage::

    python benchmarks/robustness.py                       # the full grid (about an hour)
    python benchmarks/robustness.py --quick               # a few runs per campaign
    python benchmarks/robustness.py --plants kinematic --workers 2 --out DIR
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from omnifault.campaign import campaign_from_dict, run_campaign, wilson_interval
from omnifault.config import load_scenario

PROFILES = ("nominal", "calibration", "actuators", "sensing", "all")
#: a jam blocks the wheel at U(10, 10.2) s and releases it at 11.1 s (about 1 s)
JAM_START_S = [10.0, 10.2]
JAM_END_S = 11.1
PLANTS = ("kinematic", "mujoco", "rollers")
KINDS = ("locked", "stuck", "partial", "free")


def _calibration(n_wheels: int = 3) -> dict[str, Any]:
    return {f"plant.mismatch.wheel_radius_pct[{i}]": {"uniform": [-5.0, 5.0]}
            for i in range(n_wheels)} | {"plant.mismatch.body_radius_pct": {"uniform": [-5.0, 5.0]}}


def profile(name: str, plant: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(set, vary)`` of one error profile on one plant."""
    fixed: dict[str, Any] = {}
    vary: dict[str, Any] = {}
    if name != "nominal":
        fixed["plant.mismatch.wheel_radius_pct"] = [0.0, 0.0, 0.0]
        vary |= _calibration()
    if name in ("actuators", "all") and plant == "kinematic":
        vary |= {"plant.motor_tau": {"uniform": [0.0, 0.15]},
                 "plant.slip.random_pct": {"uniform": [0.0, 2.0]},
                 "plant.slip.directional_pct": {"uniform": [0.0, 2.0]}}
    if name in ("sensing", "all"):
        vary |= {"noise.latency_steps": {"choice": [0, 1]},
                 "noise.outlier_prob": {"choice": [0.0, 0.01]}}
        fixed["noise.outlier_position"] = 0.10
    return fixed, vary


def _plant_block(plant: str) -> dict[str, Any]:
    """``set`` entries that choose the plant."""
    if plant == "kinematic":
        return {"plant.type": "kinematic"}
    if plant == "mujoco":
        return {"plant.type": "mujoco"}
    return {"plant.type": "mujoco", "plant.mujoco": {"wheel_model": "rollers"}}


def rollers_available() -> bool:
    from omnifault.config import MujocoSettings

    return "wheel_model" in MujocoSettings.model_fields


def write_scenarios(out: Path) -> dict[str, Path]:
    """The two base missions as files the campaigns refer to."""
    out.mkdir(parents=True, exist_ok=True)
    free = load_scenario("paper").model_dump(mode="json")
    free.update(name="robustness-fault-free", duration=400.0, faults=[])
    free["waypoints"] = free["waypoints"] * 8
    faulty = load_scenario("paper-obstacles").model_dump(mode="json")
    faulty.update(name="robustness-fault", duration=70.0)
    faulty["faults"] = [{"wheel": 1, "time": 10.0, "kind": "locked"}]
    paths = {}
    for key, data in (("free", free), ("fault", faulty)):
        paths[key] = out / f"{data['name']}.yaml"
        paths[key].write_text(yaml.safe_dump(data, sort_keys=False))
    return paths


def campaigns(quick: bool, plants: list[str], hours: float, fault_runs: int,
              scenarios: dict[str, Path], jam_runs: int = 100,
              calibration_runs: int = 100) -> list[dict[str, Any]]:  # fmt: skip
    """Every campaign of the grid (one per plant, profile and mission)."""
    out = []
    per_free = max(1, math.ceil(hours * 3600.0 / 400.0 / len(PROFILES)))
    for p_i, plant in enumerate(plants):
        scale = 1.0 if plant == "kinematic" else 0.34
        for c_i, name in enumerate(PROFILES):
            fixed, vary = profile(name, plant)
            base_set = _plant_block(plant) | fixed
            out.append({
                "name": f"{plant}-{name}-fault-free", "scenario": str(scenarios["free"]),
                "runs": 1 if quick else max(1, round(per_free * scale)),
                "seed": 1000 + 100 * p_i + c_i, "controllers": ["fault-aware"],
                "set": base_set, "vary": vary, "store_paths": False,
            })
            for k_i, kind in enumerate(KINDS):
                if kind == "free" and plant == "kinematic":
                    continue  # the kinematic plant has no free-spinning physics
                fvary = dict(vary) | {"faults[0].wheel": {"choice": [1, 2, 3]},
                                      "faults[0].time": {"uniform": [5.0, 25.0]}}  # fmt: skip
                fault: dict[str, Any] = {"wheel": 1, "time": 10.0, "kind": kind}
                if kind == "stuck":
                    fault["value"] = 2.0
                    fvary["faults[0].value"] = {"choice": [-4.0, -2.0, 2.0, 4.0]}
                if kind == "partial":
                    fault["gamma"] = 0.5
                    fvary["faults[0].gamma"] = {"uniform": [0.2, 0.7]}
                fset = dict(base_set) | {"faults": [fault]}
                runs = max(1, round(fault_runs / len(PROFILES) * scale))
                out.append({
                    "name": f"{plant}-{name}-{kind}", "scenario": str(scenarios["fault"]),
                    "runs": 2 if quick else runs, "seed": 2000 + 100 * p_i + 10 * c_i + k_i,
                    "controllers": ["fault-aware"], "set": fset, "vary": fvary,
                    "store_paths": False,
                })
            # a transient jam: the wheel blocks for about a second, then turns again
            jam = {"wheel": 1, "time": 10.0, "kind": "locked", "until": JAM_END_S}
            out.append({
                "name": f"{plant}-{name}-jam", "scenario": str(scenarios["fault"]),
                "runs": 2 if quick else max(1, round(jam_runs / len(PROFILES) * scale)),
                "seed": 3000 + 100 * p_i + c_i, "controllers": ["fault-aware"],
                "set": base_set | {"faults": [jam]}, "store_paths": False,
                "vary": dict(vary) | {"faults[0].wheel": {"choice": [1, 2, 3]},
                                      "faults[0].time": {"uniform": JAM_START_S}},
            })
            # the calibration estimate after 30 s of fault-free driving
            if name != "nominal":
                out.append({
                    "name": f"{plant}-{name}-calibration30", "scenario": str(scenarios["free"]),
                    "runs": 1 if quick else max(1, round(calibration_runs / 4 * scale)),
                    "seed": 4000 + 100 * p_i + c_i, "controllers": ["fault-aware"],
                    "set": base_set | {"duration": 30.0}, "vary": vary, "store_paths": False,
                })
    return out


def run_all(specs: list[dict[str, Any]], out: Path, workers: int) -> pd.DataFrame:
    frames = []
    for i, spec in enumerate(specs):
        camp = campaign_from_dict(spec, f"campaign {spec['name']}")
        target = out / spec["name"]
        print(f"[{i + 1}/{len(specs)}] {spec['name']}: {spec['runs']} runs", file=sys.stderr,
              flush=True)  # fmt: skip
        outcome = run_campaign(camp, target, workers=workers, progress=sys.stderr.isatty(),
                               report=False, figures=False)  # fmt: skip
        df = outcome.results.copy()
        plant, profile_name, *mission = spec["name"].split("-")
        df["plant"], df["profile"], df["mission"] = plant, profile_name, "-".join(mission)
        frames.append(df)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _num(df: pd.DataFrame, col: str) -> pd.Series:
    return pd.to_numeric(df[col], errors="coerce") if col in df else pd.Series(np.nan, df.index)


def _rate(k: int, n: int) -> dict[str, Any]:
    ci = wilson_interval(k, n) if n else None
    return {"k": k, "n": n, "rate": k / n if n else None, "ci95": list(ci) if ci else None}


def _events(cell: Any) -> list[dict[str, Any]]:
    if isinstance(cell, str) and cell:
        return list(json.loads(cell))
    return list(cell) if isinstance(cell, list) else []


def jam_recovery(jams: pd.DataFrame) -> dict[str, Any]:
    """Decided jams withdrawn ("recovered") within 1 s of the wheel turning again."""
    lat = []
    decided = 0
    for _, row in jams.iterrows():
        events = _events(row.get("detection_decisions"))
        if not any(e.get("event") == "decided" for e in events):
            continue
        decided += 1
        faults = json.loads(row["faults_json"]) if isinstance(row.get("faults_json"), str) else []
        until = faults[0].get("until_s") if faults else None
        rec = [e["time_s"] for e in events if e.get("event") == "recovered"]
        lat.append(rec[0] - until if rec and until is not None else math.inf)
    a = np.asarray(lat, dtype=float)
    within = int(np.sum(a <= 1.0 + 1e-9))
    finite = a[np.isfinite(a)]
    return {
        "runs": len(jams), "decided": decided, "recovered_within_1s": _rate(within, decided),
        "never_recovered": int(np.sum(~np.isfinite(a))),
        "latency_median_s": float(np.median(finite)) if finite.size else None,
        "latency_p95_s": float(np.percentile(finite, 95)) if finite.size else None,
        "completed": _rate(int((jams["status"].astype(str) == "completed").sum()), len(jams)),
    }


def calibration_error(rows: pd.DataFrame) -> dict[str, Any]:
    """|estimated - true| of the wheel radius scales and the body scale at the end of the
    30 s runs (true: 1 + the sampled percent / 100)."""
    wheel, body = [], []
    for _, row in rows.iterrows():
        cal = row.get("detection_calibration")
        cal = json.loads(cal) if isinstance(cal, str) and cal else cal
        if not isinstance(cal, dict):
            continue
        true_w = [1.0 + float(row.get(f"param.plant.mismatch.wheel_radius_pct[{i}]", 0.0)) / 100
                  for i in range(len(cal["wheel_scale"]))]  # fmt: skip
        true_b = 1.0 + float(row.get("param.plant.mismatch.body_radius_pct", 0.0)) / 100
        wheel += [abs(a - b) for a, b in zip(cal["wheel_scale"], true_w, strict=True)]
        body.append(abs(cal["body_scale"] - true_b))
    w, b = np.asarray(wheel), np.asarray(body)
    return {
        "runs": len(body),
        "wheel_error_median_pct": float(100 * np.median(w)) if w.size else None,
        "wheel_error_p95_pct": float(100 * np.percentile(w, 95)) if w.size else None,
        "body_error_median_pct": float(100 * np.median(b)) if b.size else None,
        "body_error_p95_pct": float(100 * np.percentile(b, 95)) if b.size else None,
    }


def summarize(df: pd.DataFrame) -> dict[str, Any]:
    """The figures of one group of rows (a cell, a plant, or everything)."""
    ok = df[df["status"].astype(str) != "error"]
    free = ok[ok["mission"] == "fault-free"]
    faulty = ok[~ok["mission"].isin(["fault-free", "jam", "calibration30"])]
    hours = float((_num(free, "time_to_goal_s").fillna(_num(free, "solver_steps") * 0.1)).sum()
                  / 3600.0)  # fmt: skip
    fa = int(_num(free, "detection_false_alarms").fillna(0).sum())
    stopped = int((free["status"].astype(str) == "uncontrollable").sum())
    det = faulty[faulty["detection_detected"].astype(str).str.lower() == "true"]
    wheel_ok = _num(det, "detection_wheel") == _num(det, "fault_wheel")
    delays = _num(det[wheel_ok], "detection_delay_s").dropna()
    kind_ok = det[wheel_ok]["detection_kind"].astype(str) == det[wheel_ok]["fault_kind"].astype(str)
    completed = int((faulty["status"].astype(str) == "completed").sum())
    return {
        "fault_free_runs": len(free), "fault_free_hours": hours, "false_alarms": fa,
        "false_alarms_per_hour": fa / hours if hours else None,
        "fault_free_stopped": stopped,
        "fault_free_success": _rate(int((free["status"].astype(str) == "completed").sum()),
                                    len(free)),  # fmt: skip
        "fault_runs": len(faulty),
        "detected": _rate(len(det), len(faulty)),
        "isolation": _rate(int(wheel_ok.sum()), len(det)),
        "kind_accuracy": _rate(int(kind_ok.sum()), int(wheel_ok.sum())),
        "delay_median_s": float(delays.median()) if len(delays) else None,
        "delay_p95_s": float(delays.quantile(0.95)) if len(delays) else None,
        "success": _rate(completed, len(faulty)),
        "errors": int((df["status"].astype(str) == "error").sum()),
    }


def report(df: pd.DataFrame) -> dict[str, Any]:
    rep: dict[str, Any] = {"pooled": summarize(df), "per_plant": {}, "per_cell": {},
                           "per_kind": {}, "jams": {}, "calibration_30s": {}}  # fmt: skip
    ok = df[df["status"].astype(str) != "error"]
    rep["jams"]["pooled"] = jam_recovery(ok[ok["mission"] == "jam"])
    rep["calibration_30s"]["pooled"] = calibration_error(ok[ok["mission"] == "calibration30"])
    for plant, g in ok.groupby("plant"):
        rep["jams"][str(plant)] = jam_recovery(g[g["mission"] == "jam"])
        rep["calibration_30s"][str(plant)] = calibration_error(g[g["mission"] == "calibration30"])
    for plant, g in df.groupby("plant"):
        rep["per_plant"][str(plant)] = summarize(g)
    for (plant, prof), g in df.groupby(["plant", "profile"]):
        rep["per_cell"][f"{plant}/{prof}"] = summarize(g)
    for kind, g in df[df["mission"].isin(KINDS)].groupby("mission"):
        rep["per_kind"][str(kind)] = summarize(g)
    return rep


def _fmt(x: Any, spec: str = "{:.2f}") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else spec.format(x)


def _pct(r: dict[str, Any]) -> str:
    if not r["n"]:
        return "-"
    lo = r["ci95"][0] if r["ci95"] else float("nan")
    return f"{100 * r['rate']:.1f}% ({r['k']}/{r['n']}, >= {100 * lo:.1f}%)"


def format_report(rep: dict[str, Any]) -> str:
    head = (f"{'group':<24}{'h':>6}{'FA':>4}{'stop':>5}{'det':>8}{'isol':>22}{'kind':>22}"
            f"{'delay med/p95 [s]':>19}{'success':>24}")  # fmt: skip
    lines = [head, "-" * len(head)]

    def row(name: str, s: dict[str, Any]) -> None:
        d = s["detected"]
        lines.append(
            f"{name:<24}{s['fault_free_hours']:>6.2f}{s['false_alarms']:>4d}"
            f"{s['fault_free_stopped']:>5d}{(str(d['k']) + '/' + str(d['n'])):>8}"
            f"{_pct(s['isolation']):>22}{_pct(s['kind_accuracy']):>22}"
            f"{_fmt(s['delay_median_s']) + ' / ' + _fmt(s['delay_p95_s']):>19}"
            f"{_pct(s['success']):>24}"
        )

    for name, s in rep["per_cell"].items():
        row(name, s)
    lines.append("-" * len(head))
    for name, s in rep["per_kind"].items():
        row(f"kind {name}", s)
    for name, s in rep["per_plant"].items():
        row(f"plant {name}", s)
    row("pooled", rep["pooled"])
    lines.append("")
    lines.append("transient jams (about 1 s): decided, withdrawn within 1 s of the wheel turning "
                 "again, latency median / p95, missions completed")
    for name, j in rep["jams"].items():
        lines.append(
            f"  {name:<10} {j['decided']}/{j['runs']} decided, {_pct(j['recovered_within_1s'])}"
            f", {_fmt(j['latency_median_s'])} / {_fmt(j['latency_p95_s'])} s, "
            f"{_pct(j['completed'])}"
        )
    lines.append("calibration after 30 s fault-free: |error| of wheel radius scales and body "
                 "scale, median / p95 [%]")
    for name, c in rep["calibration_30s"].items():
        lines.append(
            f"  {name:<10} {c['runs']} runs: wheels {_fmt(c['wheel_error_median_pct'])} / "
            f"{_fmt(c['wheel_error_p95_pct'])}, body {_fmt(c['body_error_median_pct'])} / "
            f"{_fmt(c['body_error_p95_pct'])}"
        )
    p = rep["pooled"]
    lines.append("")
    lines.append(
        "targets: false alarms 0 in >= 10 fault-free h: "
        f"{'met' if p['false_alarms'] == 0 and p['fault_free_hours'] >= 10 else 'MISSED'} "
        f"({p['false_alarms']} in {p['fault_free_hours']:.1f} h); success >= 99 % over >= 300: "
        f"{_pct(p['success'])}; isolation >= 99 %: {_pct(p['isolation'])}; kind >= 95 %: "
        f"{_pct(p['kind_accuracy'])}; delay median <= 0.5 s: {_fmt(p['delay_median_s'])}, "
        f"p95 <= 1.5 s: {_fmt(p['delay_p95_s'])}"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few runs per campaign")
    ap.add_argument("--plants", default=",".join(PLANTS),
                    help=f"comma-separated subset of {', '.join(PLANTS)}")
    ap.add_argument("--hours", type=float, default=10.0,
                    help="fault-free hours on the kinematic plant (a third on each MuJoCo one)")
    ap.add_argument("--fault-runs", type=int, default=300,
                    help="single-fault runs per kind on the kinematic plant")
    ap.add_argument("--jam-runs", type=int, default=100,
                    help="transient-jam runs on the kinematic plant (a third on each MuJoCo one)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", default="benchmarks/results/robustness",
                    help="directory of the campaigns (resumed if present) and robustness.json")
    args = ap.parse_args(argv)
    plants = [p.strip() for p in args.plants.split(",") if p.strip()]
    for p in plants:
        if p not in PLANTS:
            ap.error(f"--plants: {p!r} is not one of {', '.join(PLANTS)}")
    if "rollers" in plants and not rollers_available():
        print("rollers: this omnifault has no roller wheel model; skipped", file=sys.stderr)
        plants.remove("rollers")
    if args.hours <= 0 or args.fault_runs < 1 or args.workers < 0:
        ap.error("--hours must be > 0, --fault-runs >= 1 and --workers >= 0")
    out = Path(args.out)
    t0 = time.perf_counter()
    specs = campaigns(args.quick, plants, args.hours, args.fault_runs,
                      write_scenarios(out / "scenarios"), jam_runs=args.jam_runs)  # fmt: skip
    df = run_all(specs, out, args.workers)
    rep = report(df)
    rep["wall_time_s"] = time.perf_counter() - t0
    rep["load_average"] = list(os.getloadavg())
    rep["quick"] = args.quick
    print(format_report(rep))
    (out / "robustness.json").write_text(json.dumps(rep, indent=1, default=float) + "\n")
    print(f"wrote {out / 'robustness.json'} ({rep['wall_time_s']:.0f} s, load "
          f"{rep['load_average'][0]:.2f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
