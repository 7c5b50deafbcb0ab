"""Missions, fault campaigns and wall time on the kinematic and the MuJoCo plant, side by side.

Sections (fault-aware controller throughout unless said otherwise):

1. **missions** -- every built-in scenario (:func:`omnifault.config.list_scenarios`):
   ``paper`` and ``paper-obstacles`` in modes 0-3 (mode ``j``: wheel ``j`` locked at 10 s), the
   others with their own faults; the same noise seed on both plants. Tracking RMSE, detection
   (wheel, delay, false alarms), clearance, collisions, wall time.
2. **free-spinning wheel** (not in the paper's model; the kinematic plant cannot simulate it) --
   ``paper`` and ``paper-obstacles`` with wheel ``j`` free-spinning from 10 s on the MuJoCo plant,
   with the detector's free-spinning test (default: an extra filter, ``g = 0`` and a fast
   offset, adopted by a CUSUM against the decided filter), without it
   (``estimator.watch_free_wheel: false``, the handling before it existed) and with the oracle
   controller (true wheel from the onset, modelled as locked); then a random campaign of free
   faults on ``paper`` (wheel 1-3, onset uniform 5-30 s) with and without the hypothesis.
3. **campaign** -- :func:`omnifault.campaign.run_campaign` on ``paper`` with a locked wheel drawn
   from 1-3 and an onset uniform in 5-30 s, once per plant; run ``i`` draws its parameters and
   noise seed from ``SeedSequence(seed).spawn``, so both plants see the same draws.
4. **wall time** -- a 60 s mission (the paper's waypoints twice, wheel 3 locked at 10 s, 600
   control steps on every plant), kinematic and MuJoCo runs interleaved, median over repeats;
   also MuJoCo with the former 2 ms physics step (``plant.mujoco.timestep: 0.002``).

The machine's load average is recorded with the figures (timings on a shared machine).

Usage::

    python benchmarks/mujoco_missions.py [--out benchmarks/results/mujoco_missions.json]
        [--runs 50] [--free-runs 30] [--repeats 7] [--seed 2024] [--workers 0]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from missions import sixty_second_mission
from output import load_average, write_report

from omnifault.config import Scenario, list_scenarios, load_scenario, scenario_from_dict
from omnifault.sim import SimResult, Simulator
from omnifault.sim.metrics import format_value

PAPER = ("paper", "paper-obstacles")
PLANTS = ("kinematic", "mujoco")
CONTROLLER = "fault-aware"

_SIM = Simulator()


# --------------------------------------------------------------------------- scenarios
def variant(
    sc: Scenario | dict[str, Any],
    plant: str | None = None,
    faults: list[dict[str, Any]] | None = None,
    estimator: dict[str, Any] | None = None,
    mujoco: dict[str, Any] | None = None,
) -> Scenario:
    """A validated copy of ``sc`` on another plant, with other faults or detector settings."""
    data = sc.model_dump(mode="json") if isinstance(sc, Scenario) else json.loads(json.dumps(sc))
    if plant == "mujoco":
        data["plant"] = {"type": "mujoco", "mujoco": dict(mujoco or {})}
    elif plant == "kinematic":
        data["plant"] = {**data["plant"], "type": "kinematic", "mujoco": None}
    if faults is not None:
        data["faults"] = faults
    if estimator:
        data["estimator"] = {**data["estimator"], **estimator}
    return scenario_from_dict(data, f"{data['name']} variant")


def locked_at(mode: int, t: float = 10.0, kind: str = "locked") -> list[dict[str, Any]]:
    """Faults of mode ``mode`` (0: none, ``j``: wheel ``j``) from ``t`` [s]."""
    return [] if mode == 0 else [{"wheel": mode, "time": t, "kind": kind}]


def expected_status(sc: Scenario) -> str:
    """Two failed wheels leave the base uncontrollable: the right outcome is a safe stop."""
    active = [f for f in sc.faults if f.time < sc.duration]
    return "uncontrollable" if len(active) >= 2 else "completed"


def held_or_free(has_fault: bool, detected: bool | None, kind: str | None) -> str | None:
    """Kind the detector ended with: ``free`` if it adopted the free-spinning model, ``held``
    for the locked / stuck / partial model of a detected fault, None if nothing was detected."""
    if not has_fault:
        return None
    if kind == "free":
        return "free"
    return "held" if detected else None


def fault_kind(res: SimResult) -> str | None:
    """:func:`held_or_free` of a run."""
    det = res.metrics.detection
    return held_or_free(bool(res.faults), det.detected, det.kind)


def row_of(label: str, plant: str, sc: Scenario, res: SimResult, wall_s: float,
           variant_name: str = "") -> dict[str, Any]:
    m = res.metrics
    det = m.detection
    true_wheel = sc.faults[0].wheel if sc.faults else None
    return {
        "mission": label,
        "plant": plant,
        "variant": variant_name,
        "controller": res.controller,
        "seed": res.seed,
        "status": m.status,
        "expected_status": expected_status(sc),
        "ok": m.status == expected_status(sc) and m.collisions == 0,
        "waypoints": f"{m.waypoints_reached}/{m.waypoints_total}",
        "time_to_goal_s": m.time_to_goal_s,
        "tracking_rmse_m": m.tracking_rmse_m,
        "true_wheel": true_wheel,
        "detected": det.detected,
        "detected_wheel": det.wheel,
        "isolation_correct": (bool(det.detected) and det.wheel == true_wheel)
        if true_wheel else None,
        "delay_s": det.delay_s,
        "bound_s": det.bound_s,
        "false_alarms": det.false_alarms,
        "fault_kind": fault_kind(res),
        "min_clearance_m": m.min_clearance_m,
        "collisions": m.collisions,
        "steps": len(res.t),
        "wall_time_s": wall_s,
        "solver_failures": m.solver.failures,
    }


def run(label: str, plant: str, sc: Scenario, controller: str = CONTROLLER,
        variant_name: str = "", seed: int | None = None) -> dict[str, Any]:
    t0 = time.perf_counter()
    res = _SIM.run(sc, controller=controller, seed=seed, bound=True)
    return row_of(label, plant, sc, res, time.perf_counter() - t0, variant_name)


# --------------------------------------------------------------------------- printing
def fmt(v: Any, d: int = 2) -> str:
    return format_value(v, d, missing="-")


def print_rows(rows: list[dict[str, Any]], first: str = "plant") -> None:
    head = (f"{'mission':<22}{first:<14}{'status':<15}{'ok':>4}{'wp':>5}{'RMSE m':>8}"
            f"{'wheel':>7}{'delay s':>8}{'FA':>4}{'kind':>6}{'clear m':>8}{'coll':>5}"
            f"{'wall s':>8}")
    print(head)
    print("-" * len(head))
    for r in rows:
        det = (f"{r['detected_wheel']}/{r['true_wheel']}" if r["true_wheel"] else
               (str(r["detected_wheel"]) if r["detected_wheel"] else "-"))
        print(f"{r['mission']:<22}{r[first] or r['plant']:<14}{r['status']:<15}"
              f"{fmt(r['ok']):>4}{r['waypoints']:>5}{fmt(r['tracking_rmse_m'], 3):>8}"
              f"{det:>7}{fmt(r['delay_s']):>8}{r['false_alarms']:>4}{fmt(r['fault_kind']):>6}"
              f"{fmt(r['min_clearance_m'], 3):>8}{r['collisions']:>5}{r['wall_time_s']:>8.2f}")


# --------------------------------------------------------------------------- 1. missions
def missions() -> list[tuple[str, Scenario]]:
    out: list[tuple[str, Scenario]] = []
    for name in list_scenarios():
        base = load_scenario(name)
        if name in PAPER:
            out += [(f"{name} m{mode}", variant(base, faults=locked_at(mode))) for mode in range(4)]
        else:
            out.append((name, base))
    return out


def section_missions() -> dict[str, Any]:
    rows = []
    for label, sc in missions():
        for plant in PLANTS:
            rows.append(run(label, plant, variant(sc, plant)))
    print("\n== 1. built-in missions, fault-aware controller "
          "(wheel: detected/true; kind: held = locked/stuck/partial model)")
    print_rows(rows)
    summary: dict[str, Any] = {}
    for plant in PLANTS:
        rs = [r for r in rows if r["plant"] == plant]
        faulty = [r for r in rs if r["true_wheel"]]
        summary[plant] = {
            "missions": len(rs),
            "as_expected": sum(r["ok"] for r in rs),
            "completed": sum(r["status"] == "completed" for r in rs),
            "collision_steps": sum(r["collisions"] for r in rs),
            "isolation_correct": sum(bool(r["isolation_correct"]) for r in faulty),
            "faulty_missions": len(faulty),
            "false_alarms": sum(r["false_alarms"] for r in rs),
            "median_delay_s": _median([r["delay_s"] for r in faulty]),
            "median_rmse_m": _median([r["tracking_rmse_m"] for r in rs]),
        }
    pairs = _pairs(rows)
    diffs = [abs(p["mujoco"]["tracking_rmse_m"] - p["kinematic"]["tracking_rmse_m"])
             for p in pairs.values()]
    summary["max_rmse_difference_m"] = max(diffs)
    for plant in PLANTS:
        s = summary[plant]
        print(f"{plant:<10} {s['as_expected']}/{s['missions']} as expected "
              f"({s['completed']} completed), collision steps {s['collision_steps']}, isolation "
              f"{s['isolation_correct']}/{s['faulty_missions']}, false alarms "
              f"{s['false_alarms']}, median delay {fmt(s['median_delay_s'])} s, median RMSE "
              f"{fmt(s['median_rmse_m'], 3)} m")
    print(f"largest RMSE difference MuJoCo - kinematic: {summary['max_rmse_difference_m']:.4f} m")
    return {"rows": rows, "summary": summary}


def _pairs(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    pairs: dict[str, dict[str, dict[str, Any]]] = {}
    for r in rows:
        pairs.setdefault(r["mission"], {})[r["plant"]] = r
    return pairs


def _median(values: list[Any]) -> float | None:
    v = [x for x in values if x is not None]
    return float(statistics.median(v)) if v else None


def _p95(values: list[Any]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.percentile(v, 95)) if v else None


# --------------------------------------------------------------------------- 2. free wheel
FREE_VARIANTS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("hypothesis", CONTROLLER, {}),
    ("no hypothesis", CONTROLLER, {"watch_free_wheel": False}),
    ("oracle", "oracle", {}),
)


def free_draws(runs: int, seed: int) -> list[tuple[int, float, int]]:
    """``(wheel, onset [s], noise seed)`` of each free-fault run, from ``SeedSequence(seed)``."""
    out = []
    for child in np.random.SeedSequence(seed).spawn(runs):
        rng = np.random.default_rng(child)
        out.append((int(rng.integers(1, 4)), float(rng.uniform(5.0, 30.0)),
                    int(rng.integers(0, 2**31 - 1))))
    return out


def section_free(runs: int, seed: int) -> dict[str, Any]:
    rows = []
    for name in PAPER:
        base = variant(load_scenario(name), "mujoco")
        for wheel in (1, 2, 3):
            for label, controller, est in FREE_VARIANTS:
                sc = variant(base, faults=locked_at(wheel, kind="free"), estimator=est)
                rows.append(run(f"{name} free{wheel}", "mujoco", sc, controller, label))
    print("\n== 2a. free-spinning wheel from 10 s, MuJoCo plant")
    print_rows(rows, first="variant")
    camp: dict[str, Any] = {}
    base = variant(load_scenario("paper"), "mujoco")
    draws = free_draws(runs, seed)
    for label, controller, est in FREE_VARIANTS[:2]:
        rs = []
        for i, (wheel, onset, noise_seed) in enumerate(draws):
            sc = variant(base, faults=locked_at(wheel, onset, "free"), estimator=est)
            rs.append(run(f"paper free run {i}", "mujoco", sc, controller, label, noise_seed))
        camp[label] = _free_summary(rs)
        camp[label]["rows"] = rs
    print(f"\n== 2b. free-spinning wheel campaign on paper, MuJoCo plant: {runs} runs, wheel "
          "1-3, onset uniform 5-30 s, fault-aware")
    for label, c in camp.items():
        print(f"{label:<14} completed {c['completed']}/{c['runs']} ({_count(c['status_counts'])}),"
              f" collisions {c['collision_runs']}, isolated {c['isolation_correct']}/"
              f"{c['active']}, delay median/p95 {fmt(c['delay_median_s'])}/"
              f"{fmt(c['delay_p95_s'])} s, classified free {c['classified_free']}, RMSE median "
              f"{fmt(c['rmse_median_m'], 3)} m")
    return {"missions": rows, "campaign": {k: v for k, v in camp.items()},
            "campaign_draws": {"seed": seed, "runs": runs}}


def _count(d: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(d.items()))


def _free_summary(rs: list[dict[str, Any]]) -> dict[str, Any]:
    status: dict[str, int] = {}
    for r in rs:
        status[r["status"]] = status.get(r["status"], 0) + 1
    delays = [r["delay_s"] for r in rs if r["isolation_correct"]]
    return {
        "runs": len(rs),
        "completed": status.get("completed", 0),
        "status_counts": status,
        "collision_runs": sum(r["collisions"] > 0 for r in rs),
        "active": len(rs),
        "isolation_correct": sum(bool(r["isolation_correct"]) for r in rs),
        "delay_median_s": _median(delays),
        "delay_p95_s": _p95(delays),
        "classified_free": sum(r["fault_kind"] == "free" for r in rs),
        "rmse_median_m": _median([r["tracking_rmse_m"] for r in rs]),
        "false_alarm_runs": sum(r["false_alarms"] > 0 for r in rs),
    }


# --------------------------------------------------------------------------- 3. campaign
def final_fault_kinds(df: pd.DataFrame) -> dict[str, int]:
    """How many rows ended with each :func:`held_or_free` kind (rows with nothing detected are
    not counted)."""
    counts: dict[str, int] = {}
    for d, k in zip(df["detection_detected"], df["detection_kind"], strict=True):
        kind = held_or_free(True, None if pd.isna(d) else bool(d), None if pd.isna(k) else str(k))
        if kind is not None:
            counts[kind] = counts.get(kind, 0) + 1
    return counts


def section_campaign(runs: int, seed: int, workers: int) -> dict[str, Any]:
    from omnifault.campaign import campaign_from_dict, run_campaign

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="omnifault-mujoco-campaign-") as tmp:
        for plant in PLANTS:
            spec = {
                "name": f"paper-locked-{plant}",
                "scenario": "paper",
                "runs": runs,
                "seed": seed,
                "controllers": [CONTROLLER],
                "set": {"plant": {"type": plant}},
                "vary": {
                    "faults[0].wheel": {"choice": [1, 2, 3]},
                    "faults[0].time": {"uniform": [5.0, 30.0]},
                },
            }
            camp = campaign_from_dict(spec, f"campaign on the {plant} plant")
            t0 = time.perf_counter()
            res = run_campaign(camp, Path(tmp) / plant, workers=workers, progress=False,
                               report=True, figures=False)
            wall = time.perf_counter() - t0
            s = res.summary["per_controller"][CONTROLLER]
            kinds = final_fault_kinds(res.results)
            out[plant] = {
                "runs": runs,
                "errors": s["errors"],
                "success": s["success"],
                "status_counts": s["status_counts"],
                "collisions": s["collisions"],
                "detection": {k: v for k, v in s["detection"].items() if k != "ecdf"},
                "isolation": s["isolation"],
                "false_alarms": s["false_alarms"],
                "tracking_rmse_m": s["tracking_rmse_m"],
                "wall_time_s": s["wall_time_s"],
                "final_fault_kind": kinds,
                "campaign_wall_s": wall,
                "spec": spec,
            }
    print(f"\n== 3. campaign on paper: {runs} runs per plant, locked wheel 1-3, onset uniform "
          f"5-30 s, seed {seed} (same draws on both plants), fault-aware")
    head = (f"{'plant':<10}{'success':>16}{'coll runs':>10}{'detected':>10}{'isolated':>10}"
            f"{'delay med':>10}{'delay p95':>10}{'bound med':>10}{'FA':>4}{'RMSE med':>10}"
            f"{'free?':>6}{'wall s':>8}")
    print(head)
    print("-" * len(head))
    for plant, c in out.items():
        d = c["detection"]
        sr = c["success"]
        n_free = c["final_fault_kind"].get("free", 0)
        ci = sr["ci95"] or [float("nan")] * 2
        print(f"{plant:<10}{sr['k']:>3}/{sr['n']:<3}[{ci[0]:.2f},{ci[1]:.2f}]"
              f"{c['collisions']['k']:>10}{d['detected_k']:>6}/{d['detected_n']:<3}"
              f"{c['isolation']['correct']['k']:>6}/{c['isolation']['correct']['n']:<3}"
              f"{fmt(d['delay_s']['median']):>10}{fmt(d['delay_s']['p95']):>10}"
              f"{fmt(d['vs_bound']['bound_s']['median']):>10}{c['false_alarms']['total']:>4}"
              f"{fmt(c['tracking_rmse_m']['median'], 3):>10}"
              f"{fmt(n_free):>6}"
              f"{c['campaign_wall_s']:>8.1f}")
    return out


# --------------------------------------------------------------------------- 4. wall time
def section_wall(repeats: int) -> dict[str, Any]:
    base = sixty_second_mission()
    plants = {
        "kinematic": variant(base, "kinematic"),
        "mujoco": variant(base, "mujoco"),
        "mujoco 2 ms": variant(base, "mujoco", mujoco={"timestep": 0.002}),
    }
    for sc in plants.values():  # warm-up: solver built, caches filled
        _SIM.run(sc, controller=CONTROLLER)
    walls: dict[str, list[float]] = {k: [] for k in plants}
    steps: dict[str, int] = {}
    load0 = load_average()
    for _ in range(repeats):
        for name, sc in plants.items():
            t0 = time.perf_counter()
            res = _SIM.run(sc, controller=CONTROLLER)
            walls[name].append(time.perf_counter() - t0)
            steps[name] = len(res.t)
    med = {k: statistics.median(v) for k, v in walls.items()}
    out = {
        "mission": "paper waypoints x2, wheel 3 locked at 10 s, 60 s (600 steps)",
        "repeats": repeats,
        "steps": steps,
        "wall_s": walls,
        "median_s": med,
        "ratio_median": med["mujoco"] / med["kinematic"],
        "ratio_2ms_median": med["mujoco 2 ms"] / med["kinematic"],
        "target_ratio": 2.0,
        "load_before": load0,
        "load_after": load_average(),
    }
    print(f"\n== 4. wall time of a 60 s mission ({repeats} repeats, interleaved; load average "
          f"{load0} -> {out['load_after']})")
    for k in plants:
        print(f"{k:<12} median {med[k]:.3f} s  ({steps[k]} steps, "
              f"{med[k] / steps[k] * 1e3:.2f} ms/step; min {min(walls[k]):.3f}, max "
              f"{max(walls[k]):.3f})")
    print(f"ratio MuJoCo / kinematic: {out['ratio_median']:.2f} (default 2.5 ms physics step), "
          f"{out['ratio_2ms_median']:.2f} (2 ms); target <= 2")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="benchmarks/results/mujoco_missions.json")
    ap.add_argument("--runs", type=int, default=50, help="campaign runs per plant")
    ap.add_argument("--free-runs", type=int, default=30, help="free-wheel campaign runs")
    ap.add_argument("--repeats", type=int, default=7, help="repeats of the 60 s timing mission")
    ap.add_argument("--seed", type=int, default=2024, help="root seed of the campaigns")
    ap.add_argument("--workers", type=int, default=0,
                    help="campaign worker processes (0: in this process, one core)")
    args = ap.parse_args()
    if args.runs < 1 or args.free_runs < 1 or args.repeats < 1:
        ap.error("--runs, --free-runs and --repeats must be >= 1")
    t0 = time.perf_counter()
    load0 = load_average()
    print(f"load average at start: {load0} ({os.cpu_count()} CPUs)")
    result: dict[str, Any] = {"controller": CONTROLLER, "load_start": load0}
    result["missions"] = section_missions()
    result["free_spinning"] = section_free(args.free_runs, args.seed + 1)
    result["campaign"] = section_campaign(args.runs, args.seed, args.workers)
    result["wall_time"] = section_wall(args.repeats)
    result["load_end"] = load_average()
    result["total_wall_s"] = time.perf_counter() - t0
    print(f"\ntotal {result['total_wall_s']:.0f} s; load average at end {result['load_end']}")
    write_report(result, args.out)


if __name__ == "__main__":
    main()
