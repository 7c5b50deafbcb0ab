"""Active diagnosis: the self-test in place over a fault and plant grid, and a blind start.

Usage::

    python benchmarks/active_diagnosis.py [--quick] [--seeds 20] [--profiles default,fast]
        [--mujoco-seeds 0] [--blind-seeds 10] [--probe-runs 207] [--probe-plants nominal]
        [--probe-variants default] [--preset omni3] [--other-seeds 3]
        [--healthy-seeds 20] [--cost-variant default] [--repeats 5] [--skip-cost]
        [--out benchmarks/results/active_diagnosis.json]

A count of 0 (``--seeds``, ``--blind-seeds``, ``--probe-runs``, ``--other-seeds``,
``--healthy-seeds``) leaves that section out.

Every self-test is :func:`omnifault.sim.self_test` (the self-test that ``navigator:
{self_test: true}`` runs before departure) on the scenario ``healthy`` with the fault and the
plant of the cell:

* faults (at t = 0): none, and each wheel locked, stuck at 1 rad/s, partial at gamma = 0.5;
* plants: ``nominal`` (the kinematic plant with the scenario's noise), ``calibration``
  (every wheel radius and the body radius off by a random -5..5 % per seed), ``lag`` (motor
  lag drawn in 80..150 ms per seed), and ``mujoco`` (the physics plant) with
  ``--mujoco-seeds`` > 0;
* profiles: ``default`` (the default probe: 3 s, three periods per leg, the detector as it
  is, with its allowance for 150 ms of motor lag and, on three wheels, the motor-lag
  identification), ``fast`` (1 s, one period per leg, the detector without that allowance:
  ``estimator.command_change_noise: 0``) and ``lag-on`` (the default with the motor-lag
  identification on whatever the number of wheels: ``estimator.identify_motor_lag: true``).

Per profile and cell: decided correctly (healthy for no fault, the right wheel for a fault;
the kind separately), the time to the verdict (median / p95 / max of the runs that reached
one), and the largest true displacement and heading change.

The blind start (passive, no self-test): wheel 1 locked at t = 0 on a mission whose first leg
runs along the body x axis, which wheel 1 (at 0 deg, driving along y) does not turn: the
detection delay and the time the blindness measure counted wheel 1 blind before the
decision, against the self-test's verdict before departure on the same robot.

Probing inside missions (:func:`probing_blind_start`, ``navigator: {probing: auto}`` against
``probing: off`` on the same seed): each wheel locked, stuck or partial at t = 0 on a mission
whose first leg runs along that wheel's axle (the leg that does not turn it; the second leg
turns 90 deg), seeds spread over the nine cases, with the detector of each profile (``fast``:
without the allowance for motor lag): the diagnosis time after onset (median / p95), right
wheel and right kind, the time spent probing and the probe's open-loop excursion; on the
plant cells of ``--probe-plants`` (``nominal`` by default; ``calibration``, ``lag``,
``mujoco`` drawn per run as in the self-test grid) and with the probe designs of
``--probe-variants`` (:data:`PROBE_VARIANTS`), on the robot of ``--preset`` (``omni3``;
``omni4-x``, ``omni4-plus``, ``mecanum4``; report keys
``[preset/]profile[/plant][/variant]``). Its cost on healthy missions (:func:`probing_cost`):
the same blind-start missions without a fault and the ``healthy`` scenario, with and without
probing: arrival time ratio, false alarms, simulated hours, the largest distance of the probing
run's true path from the passive run's (beside it, the same distance between two passive runs
of different seeds: the noise floor of that measure) and the largest heading difference at
the same times. What a spell costs the decision on another wheel that fails during it
(:func:`probing_other_wheel`). Last, what the blindness watch costs per control step
(:func:`blindness_cost`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from output import load_average, write_report  # noqa: E402

from omnifault.config import NavigatorSettings, load_scenario, scenario_from_dict  # noqa: E402
from omnifault.estimation import FaultDetector  # noqa: E402
from omnifault.estimation.blindness import detector_forecast, rollout  # noqa: E402
from omnifault.model import PRESETS, RobotParams  # noqa: E402
from omnifault.sim import Simulator, self_test  # noqa: E402

KINDS = ("locked", "stuck", "partial")
STUCK_SPEED = 1.0
PARTIAL_GAMMA = 0.5
PLANTS = ("nominal", "calibration", "lag", "mujoco")
PROFILES: dict[str, dict[str, Any]] = {
    "default": {"probe": {}, "estimator": {}},
    "fast": {"probe": {"duration_s": 1.0, "hold_steps": 1},
             "estimator": {"command_change_noise": 0.0}},
    "lag-on": {"probe": {}, "estimator": {"identify_motor_lag": True}},
}
#: Probe designs of the blind start with probing (``navigator.mission_probe`` overrides):
#: the default, the default within 5 deg and within 45 deg (the largest heading bound the
#: settings allow), and the wave on the blind wheel alone within 5 deg over two periods (the
#: design before the corner wave).
PROBE_VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "heading-5": {"max_heading_deg": 5.0},
    "heading-45": {"max_heading_deg": 45.0},
    "wheel-5": {"direction": "wheel", "max_heading_deg": 5.0, "half_period_steps": 2},
}
#: The blind start: first leg along the body x axis (wheel 1 does not turn), then along y.
BLIND_WAYPOINTS = [[3.0, 0.0], [3.0, 2.0]]


def fault_cases(n: int = 3) -> list[tuple[str, list[dict[str, Any]]]]:
    """``(label, faults)``: healthy, then every wheel in every kind, at t = 0."""
    out: list[tuple[str, list[dict[str, Any]]]] = [("healthy", [])]
    for kind in KINDS:
        for j in range(1, n + 1):
            f: dict[str, Any] = {"wheel": j, "time": 0.0, "kind": kind}
            if kind == "stuck":
                f["value"] = STUCK_SPEED
            if kind == "partial":
                f["gamma"] = PARTIAL_GAMMA
            out.append((f"wheel {j} {kind}", [f]))
    return out


def plant_for(cell: str, rng: np.random.Generator) -> dict[str, Any]:
    """The ``plant`` block of a cell, drawn for one seed."""
    if cell == "nominal":
        return {"type": "kinematic"}
    if cell == "calibration":
        return {"type": "kinematic", "mismatch": {
            "wheel_radius_pct": [round(float(x), 2) for x in rng.uniform(-5, 5, 3)],
            "body_radius_pct": round(float(rng.uniform(-5, 5)), 2)}}
    if cell == "lag":
        return {"type": "kinematic", "motor_tau": round(float(rng.uniform(0.08, 0.15)), 3)}
    if cell == "mujoco":
        return {"type": "mujoco"}
    raise ValueError(f"plant cell must be one of {', '.join(PLANTS)}, got {cell!r}")


def scenario(faults: list[dict[str, Any]], plant: dict[str, Any], profile: str, seed: int) -> Any:
    d = load_scenario("healthy").model_dump(mode="json")
    p = PROFILES[profile]
    d["faults"] = faults
    d["plant"] = plant
    d["noise"]["seed"] = seed
    d["navigator"]["probe"].update(p["probe"])
    d["estimator"].update(p["estimator"])
    return scenario_from_dict(d)


def correct(label: str, r: Any) -> tuple[bool, bool]:
    """``(decided correctly, kind right)`` of one report against its case."""
    if label == "healthy":
        return r.verdict == "healthy", r.verdict == "healthy"
    wheel, kind = int(label.split()[1]), label.split()[2]
    right = r.verdict == "fault" and r.wheel == wheel
    return right, right and r.kind == kind


def cell_stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates, times to the verdict and largest excursions of one cell's runs."""
    t = np.array([r["decided_s"] for r in rows if r["decided_s"] is not None])
    return {
        "runs": len(rows),
        "correct": float(np.mean([r["correct"] for r in rows])),
        "kind_right": float(np.mean([r["kind_right"] for r in rows])),
        "verdicts": {v: sum(r["verdict"] == v for r in rows)
                     for v in sorted({r["verdict"] for r in rows})},  # fmt: skip
        "decided_median_s": float(np.median(t)) if t.size else None,
        "decided_p95_s": float(np.percentile(t, 95)) if t.size else None,
        "decided_max_s": float(t.max()) if t.size else None,
        "displacement_max_m": max(r["displacement_m"] for r in rows),
        "heading_max_deg": max(r["heading_deg"] for r in rows),
    }


def run_grid(profile: str, plants: list[str], seeds: int) -> dict[str, Any]:
    """Every fault case on every plant cell, ``seeds`` seeds each."""
    out: dict[str, Any] = {}
    for cell in plants:
        for label, faults in fault_cases():
            rows = []
            for seed in range(seeds):
                rng = np.random.default_rng([seed, PLANTS.index(cell)])
                r = self_test(scenario(faults, plant_for(cell, rng), profile, seed))
                ok, kind_ok = correct(label, r)
                rows.append({
                    "seed": seed, "verdict": r.verdict, "wheel": r.wheel, "kind": r.kind,
                    "decided_s": r.decided_s, "correct": ok, "kind_right": kind_ok,
                    "displacement_m": r.true_max_displacement_m,
                    "heading_deg": r.true_max_heading_deg,
                })
            out[f"{cell}/{label}"] = cell_stats(rows) | {"rows": rows}
    return out


def blind_start(seeds: int, sim: Simulator | None = None) -> dict[str, Any]:
    """Wheel 1 locked at t = 0, first leg along body x: the passive detection delay and the
    time wheel 1 was counted blind, and the self-test's verdict on the same robot."""
    sim = sim or Simulator()
    rows = []
    for seed in range(seeds):
        d = load_scenario("healthy").model_dump(mode="json")
        d.update(waypoints=BLIND_WAYPOINTS, start=[0.0, 0.0, 0.0], duration=40.0)
        d["faults"] = [{"wheel": 1, "time": 0.0, "kind": "locked"}]
        d["navigator"]["self_test"] = True
        d["navigator"]["probing"] = "off"
        res = sim.run(scenario_from_dict(d), seed=seed)
        det = res.metrics.detection
        st = det.self_test or {}
        rows.append({
            "seed": seed, "status": res.metrics.status, "detected_wheel": det.wheel,
            "delay_s": det.delay_s, "blind_s": (det.blind_s or {}).get("wheel 1"),
            "self_test": [st.get("verdict"), st.get("wheel"), st.get("kind")],
            "self_test_decided_s": st.get("decided_s"),
        })
    delays = np.array([r["delay_s"] for r in rows if r["delay_s"] is not None])
    blind = np.array([r["blind_s"] for r in rows if r["blind_s"] is not None])
    return {
        "runs": seeds,
        "detected_right": sum(r["detected_wheel"] == 1 for r in rows),
        "delay_median_s": float(np.median(delays)) if delays.size else None,
        "delay_max_s": float(delays.max()) if delays.size else None,
        "blind_median_s": float(np.median(blind)) if blind.size else None,
        "self_test_right": sum(r["self_test"][:2] == ["fault", 1] for r in rows),
        "rows": rows,
    }


def first_leg_along_axle(params: RobotParams, wheel: int) -> list[list[float]]:
    """Waypoints of a blind start for ``wheel`` (1-based) from the origin at heading 0: 3 m
    along the wheel's axle (the direction it does not turn: the normal of its row of the wheel
    matrix; for an omni wheel at angle ``a``, ``(cos a, sin a)``), then 2 m at 90 deg to it."""
    row = np.asarray(params.S_body, dtype=float)[wheel - 1]
    n = math.hypot(row[0], row[1])
    c, s = float(row[1] / n), float(-row[0] / n)
    p1 = [3.0 * c, 3.0 * s]
    return [[round(p1[0], 6), round(p1[1], 6)],
            [round(p1[0] - 2.0 * s, 6), round(p1[1] + 2.0 * c, 6)]]  # fmt: skip


def _blind_scenario(
    wheel: int, faults: list[dict[str, Any]], probing: str, seed: int,
    estimator: dict[str, Any] | None = None, plant: dict[str, Any] | None = None,
    probe: dict[str, Any] | None = None, preset: str = "omni3",
) -> Any:
    d = load_scenario("healthy").model_dump(mode="json")
    if preset != "omni3":
        d["robot"] = {"preset": preset}
    d["estimator"].update(estimator or {})
    d["navigator"]["mission_probe"].update(probe or {})
    if plant is not None:
        d["plant"] = plant
    params = scenario_from_dict(d).robot_params()
    d.update(waypoints=first_leg_along_axle(params, wheel), start=[0.0, 0.0, 0.0],
             duration=40.0, faults=faults)  # fmt: skip
    d["noise"]["seed"] = seed
    d["navigator"]["probing"] = probing
    return scenario_from_dict(d)


def _path_gap(q: np.ndarray, ref: np.ndarray) -> float:
    """Largest distance [m] from the points ``q`` (K, 2) to the polyline ``ref`` (M, 2)."""
    a, b = ref[:-1], ref[1:]
    ab = b - a
    L2 = np.maximum((ab**2).sum(axis=1), 1e-12)
    t = np.clip(((q[:, None, :] - a[None]) * ab[None]).sum(axis=2) / L2[None], 0.0, 1.0)
    near = a[None] + t[..., None] * ab[None]
    return float(np.sqrt(((q[:, None, :] - near) ** 2).sum(axis=2)).min(axis=1).max())


def _heading_gap_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Largest heading difference [deg] of two runs at the same times (over the shorter)."""
    n = min(len(a), len(b))
    return float(np.degrees(np.max(np.abs(np.remainder(a[:n] - b[:n] + np.pi, 2 * np.pi)
                                          - np.pi))))  # fmt: skip


def probing_blind_start(
    runs: int, sim: Simulator | None = None, estimator: dict[str, Any] | None = None,
    plant: str = "nominal", probe: dict[str, Any] | None = None, preset: str = "omni3",
) -> dict[str, Any]:
    """Each wheel locked / stuck / partial at t = 0 on its blind first leg, ``runs`` runs
    spread over the nine cases (seed = run index), each with and without probing; the
    ``estimator`` block changed by ``estimator`` (a profile's), on the ``plant`` cell (drawn
    per run as in the self-test grid), the probe's settings changed by ``probe``, on the robot
    ``preset``."""
    sim = sim or Simulator()
    n = RobotParams.preset(preset).n_wheels
    cases = [(label, faults[0]) for label, faults in fault_cases(n) if faults]
    rows = []
    for i in range(runs):
        label, f = cases[i % len(cases)]
        block = plant_for(plant, np.random.default_rng([i, PLANTS.index(plant), 1]))
        for probing in ("auto", "off"):
            sc = _blind_scenario(f["wheel"], [f], probing, i, estimator, block, probe, preset)
            m = sim.run(sc, seed=i).metrics
            det = m.detection
            rows.append({
                "seed": i, "case": label, "probing": probing, "status": m.status,
                "wheel": det.wheel, "kind": det.kind, "delay_s": det.delay_s,
                "right_wheel": det.wheel == f["wheel"],
                "right_kind": det.wheel == f["wheel"] and det.kind == f["kind"],
                "false_alarms": det.false_alarms, "probing_s": det.probing_s,
                "excursion_m": det.probe_excursion_m, "collisions": m.collisions,
            })

    def stats(rs: list[dict[str, Any]]) -> dict[str, Any]:
        d = np.array([r["delay_s"] if r["delay_s"] is not None else np.inf for r in rs])
        fin = d[np.isfinite(d)]
        return {
            "runs": len(rs),
            "delay_median_s": float(np.median(d)) if rs else None,
            "delay_p95_s": float(np.percentile(d, 95)) if rs else None,
            "undetected": int((~np.isfinite(d)).sum()),
            "delay_max_found_s": float(fin.max()) if fin.size else None,
            "right_wheel": float(np.mean([r["right_wheel"] for r in rs])),
            "right_kind": float(np.mean([r["right_kind"] for r in rs])),
            "within_1_5_s_right_kind": float(np.mean(
                [r["right_kind"] and r["delay_s"] is not None and r["delay_s"] <= 1.5
                 for r in rs])),  # fmt: skip
            "probing_median_s": float(np.median([r["probing_s"] or 0.0 for r in rs])),
            "excursion_max_m": max((r["excursion_m"] or 0.0) for r in rs),
        }

    out: dict[str, Any] = {"runs": runs, "by_case": {}, "rows": rows}
    for probing in ("auto", "off"):
        out[probing] = stats([r for r in rows if r["probing"] == probing])
    for label, _ in cases:
        out["by_case"][label] = {
            p: stats([r for r in rows if r["case"] == label and r["probing"] == p])
            for p in ("auto", "off")
        }
    return out


def probing_other_wheel(seeds: int, sim: Simulator | None = None) -> dict[str, Any]:
    """What a spell costs a fault it is not probing for: wheel 1's blind start (first leg along
    body x, probed for wheel 1) with wheel 2 or 3 locked at 0.3-2.4 s (every 0.3 s), ``seeds``
    seeds, without probing and with each probe design of :data:`PROBE_VARIANTS`: the delay
    of that (visible) wheel's decision, and its excess over the same run without probing."""
    sim = sim or Simulator()
    onsets = [round(0.3 * k, 1) for k in range(1, 9)]
    designs: dict[str, tuple[str, dict[str, Any]]] = {"off": ("off", {})}
    designs |= {v: ("auto", p) for v, p in PROBE_VARIANTS.items()}
    delays: dict[str, list[float]] = {k: [] for k in designs}
    for seed in range(seeds):
        for wheel in (2, 3):
            for t0 in onsets:
                f = [{"wheel": wheel, "time": t0, "kind": "locked"}]
                for name, (probing, probe) in designs.items():
                    sc = _blind_scenario(1, f, probing, seed, probe=probe)
                    det = sim.run(sc, seed=seed).metrics.detection
                    right = det.wheel == wheel and det.delay_s is not None
                    delays[name].append(det.delay_s if right else math.inf)
    off = np.array(delays["off"])
    out: dict[str, Any] = {"runs": len(off), "onsets_s": onsets}
    for name, d in delays.items():
        a = np.array(d)
        out[name] = {
            "delay_median_s": float(np.median(a)) if a.size else None,
            "delay_p95_s": float(np.percentile(a, 95)) if a.size else None,
            "missed": int((~np.isfinite(a)).sum()),
            "excess_median_s": float(np.median(a - off)) if a.size else None,
            "excess_max_s": float(np.max(a - off)) if a.size else None,
        }
    return out


def probing_cost(
    seeds: int, sim: Simulator | None = None, probe: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Healthy missions with and without probing (same seed): the three blind-start missions
    and the ``healthy`` scenario, ``seeds`` seeds each; the probe's settings changed by
    ``probe`` (a design of :data:`PROBE_VARIANTS`)."""
    sim = sim or Simulator()
    rows = []
    for seed in range(seeds):
        missions = [(f"blind start wheel {j}",
                     lambda p, j=j, seed=seed: _blind_scenario(j, [], p, seed, probe=probe))
                    for j in (1, 2, 3)]  # fmt: skip

        def healthy(p: str) -> Any:
            d = load_scenario("healthy").model_dump(mode="json")
            d["navigator"]["probing"] = p
            d["navigator"]["mission_probe"].update(probe or {})
            return scenario_from_dict(d)

        missions.append(("healthy", healthy))
        for name, make in missions:
            on, off = sim.run(make("auto"), seed=seed), sim.run(make("off"), seed=seed)
            mo, mf = on.metrics, off.metrics
            rows.append({
                "seed": seed, "mission": name, "completed": [mo.completed, mf.completed],
                "time_to_goal_s": [mo.time_to_goal_s, mf.time_to_goal_s],
                "false_alarms": [mo.detection.false_alarms, mf.detection.false_alarms],
                "collisions": [mo.collisions, mf.collisions],
                "probing_s": mo.detection.probing_s,
                "excursion_m": mo.detection.probe_excursion_m,
                "heading_deg": mo.detection.probe_heading_deg,
                "path_gap_m": _path_gap(on.q_true[:, :2], off.q_true[:, :2]),
                "heading_gap_deg": _heading_gap_deg(on.q_true[:, 2], off.q_true[:, 2]),
                "passive_gap_m": _path_gap(
                    off.q_true[:, :2],
                    sim.run(make("off"), seed=seed + 10_000).q_true[:, :2],
                ) if seed < 3 else None,
                "sim_s": [float(on.t[-1]), float(off.t[-1])],
            })
    if not rows:
        return {"missions": 0, "rows": []}
    ratio = [r["time_to_goal_s"][0] / r["time_to_goal_s"][1] for r in rows
             if None not in r["time_to_goal_s"]]  # fmt: skip
    return {
        "missions": len(rows),
        "completed": [sum(r["completed"][i] for r in rows) for i in (0, 1)],
        "arrival_ratio_median": float(np.median(ratio)) if ratio else None,
        "arrival_ratio_max": float(np.max(ratio)) if ratio else None,
        "false_alarms": [sum(r["false_alarms"][i] for r in rows) for i in (0, 1)],
        "collisions": [sum(r["collisions"][i] for r in rows) for i in (0, 1)],
        "sim_hours": [sum(r["sim_s"][i] for r in rows) / 3600 for i in (0, 1)],
        "probing_median_s": float(np.median([r["probing_s"] or 0.0 for r in rows])),
        "excursion_max_m": max((r["excursion_m"] or 0.0) for r in rows),
        "heading_max_deg": max((r["heading_deg"] or 0.0) for r in rows),
        "heading_gap_max_deg": max(r["heading_gap_deg"] for r in rows),
        "path_gap_max_m": max(r["path_gap_m"] for r in rows),
        "path_gap_p95_m": float(np.percentile([r["path_gap_m"] for r in rows], 95)),
        "passive_gap_max_m": max(r["passive_gap_m"] for r in rows
                                 if r["passive_gap_m"] is not None),  # fmt: skip
        "rows": rows,
    }


def blindness_cost(repeats: int, sim: Simulator | None = None) -> dict[str, Any]:
    """What the blindness watch costs: one forecast (a 20-step plan, three wheels) timed
    alone, and the 60 s ``paper`` mission's wall time per step with the forecast every step,
    every ``NavigatorSettings().blind_every`` periods (the default) and every 1000 (about
    never), medians of ``repeats`` runs."""
    sim = sim or Simulator()
    det = FaultDetector(RobotParams(), 0.1)
    det.reset(np.zeros(3))
    k = np.arange(20)[:, None]
    W = np.hstack([3 * np.sin(0.3 * k), 2 * np.cos(0.2 * k), np.ones((20, 1))])
    poses = rollout(det.params, np.zeros(3), W, 0.1)
    for _ in range(20):
        detector_forecast(det, W, poses, W[0])
    t0 = time.perf_counter()
    for _ in range(200):
        detector_forecast(det, W, poses, W[0])
    forecast_us = (time.perf_counter() - t0) / 200 * 1e6
    base = load_scenario("paper").model_dump(mode="json")
    sim.run("paper")  # compile and warm up
    per_step: dict[str, float] = {}
    default = NavigatorSettings().blind_every
    for every in (1, default, 1000):
        d = json.loads(json.dumps(base))
        d["navigator"]["blind_every"] = every
        sc = scenario_from_dict(d)
        walls = []
        for _ in range(repeats):
            m = sim.run(sc).metrics
            walls.append(m.wall_time_s / max(m.solver.steps, 1))
        per_step[str(every)] = float(np.median(walls) * 1e3)
    return {"forecast_us": forecast_us, "step_ms": per_step, "default_every": default,
            "added_us_per_step_default": (per_step[str(default)] - per_step["1000"]) * 1e3,
            "added_us_per_step_every": (per_step["1"] - per_step["1000"]) * 1e3}


def _fmt(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def print_grid(profile: str, grid: dict[str, Any]) -> None:
    print(f"\nself-test, profile {profile}")
    print(f"{'cell':34s} {'runs':>4s} {'correct':>7s} {'kind':>5s} {'t med':>6s} {'p95':>5s} "
          f"{'max':>5s} {'disp cm':>7s} {'head deg':>8s}")  # fmt: skip
    for name, s in grid.items():
        print(f"{name:34s} {s['runs']:4d} {s['correct']:7.2f} {s['kind_right']:5.2f} "
              f"{_fmt(s['decided_median_s'], 1):>6s} {_fmt(s['decided_p95_s'], 1):>5s} "
              f"{_fmt(s['decided_max_s'], 1):>5s} {100 * s['displacement_max_m']:7.1f} "
              f"{s['heading_max_deg']:8.1f}")  # fmt: skip


def print_probing(key: str, pb: dict[str, Any]) -> None:
    print(f"\nprobing inside the mission, blind start, {key} ([robot/]detector profile[/plant]"
          "[/probe design]), "
          f"{pb['runs']} runs (each wheel locked / stuck / partial at t = 0, first leg along "
          "its axle)")  # fmt: skip
    print(f"{'':8s} {'delay med':>9s} {'p95':>6s} {'undet':>5s} {'wheel':>6s} {'kind':>6s} "
          f"{'<=1.5s':>6s} {'probing':>7s} {'exc cm':>6s}")  # fmt: skip
    for p in ("auto", "off"):
        st = pb[p]
        print(f"{p:8s} {st['delay_median_s']:9.2f} {st['delay_p95_s']:6.2f} "
              f"{st['undetected']:5d} {st['right_wheel']:6.3f} {st['right_kind']:6.3f} "
              f"{st['within_1_5_s_right_kind']:6.3f} {st['probing_median_s']:7.1f} "
              f"{100 * st['excursion_max_m']:6.2f}")  # fmt: skip
    for label, byp in pb["by_case"].items():
        print(f"  {label:18s} " + "  ".join(
            f"{p}: med {byp[p]['delay_median_s']:.2f} p95 {byp[p]['delay_p95_s']:.2f} "
            f"kind {byp[p]['right_kind']:.2f}" for p in ("auto", "off")))  # fmt: skip


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="3 seeds, nominal and lag, 2 blind, 9 probing runs, 1 healthy seed")
    ap.add_argument("--seeds", type=int, default=20, help="seeds per cell (default 20)")
    ap.add_argument("--profiles", default="default,fast",
                    help="default, fast, lag-on (comma list)")
    ap.add_argument("--mujoco-seeds", type=int, default=0, help="seeds of the MuJoCo cells")
    ap.add_argument("--blind-seeds", type=int, default=10, help="seeds of the blind start")
    ap.add_argument("--probe-runs", type=int, default=207,
                    help="blind-start runs with and without probing (default 207)")
    ap.add_argument("--probe-plants", default="nominal",
                    help="plant cells of the blind start with probing (comma list of "
                    f"{', '.join(PLANTS)}; default nominal)")
    ap.add_argument("--probe-variants", default="default",
                    help="probe designs of the blind start with probing (comma list of "
                    f"{', '.join(PROBE_VARIANTS)}; default: default)")
    ap.add_argument("--preset", default="omni3", choices=sorted(PRESETS),
                    help="robot of the blind start with probing (default omni3)")
    ap.add_argument("--other-seeds", type=int, default=3,
                    help="seeds of another wheel failing during a spell (16 onsets each)")
    ap.add_argument("--healthy-seeds", type=int, default=20,
                    help="seeds of each healthy mission with and without probing")
    ap.add_argument("--repeats", type=int, default=5, help="missions per blindness cost")
    ap.add_argument("--skip-cost", action="store_true", help="do not time the blindness watch")
    ap.add_argument("--cost-variant", default="default",
                    help="probe design of the healthy missions (--healthy-seeds)")
    ap.add_argument("--out", default="benchmarks/results/active_diagnosis.json")
    a = ap.parse_args(argv)

    def names(option: str, value: str, allowed: Sequence[str]) -> list[str]:
        """The comma list ``value`` of ``option``, every name one of ``allowed``."""
        out = [v for v in value.split(",") if v]
        for v in out:
            if v not in allowed:
                ap.error(f"{option}: {v!r} is not one of {', '.join(allowed)}")
        return out

    profiles = names("--profiles", a.profiles, list(PROFILES))
    probe_plants = names("--probe-plants", a.probe_plants, PLANTS)
    variants = names("--probe-variants", a.probe_variants, list(PROBE_VARIANTS))
    names("--cost-variant", a.cost_variant, list(PROBE_VARIANTS))
    seeds = 3 if a.quick else a.seeds
    plants = ["nominal", "lag"] if a.quick else ["nominal", "calibration", "lag"]
    t0 = time.perf_counter()
    report: dict[str, Any] = {"load_average_start": load_average(), "seeds": seeds,
                              "profiles": {}}  # fmt: skip
    for p in profiles if seeds > 0 else []:
        grid = run_grid(p, plants, seeds)
        if a.mujoco_seeds > 0 and not a.quick:
            grid |= run_grid(p, ["mujoco"], a.mujoco_seeds)
        report["profiles"][p] = grid
        print_grid(p, grid)
    blind = blind_start(2 if a.quick else a.blind_seeds)
    report["blind_start"] = blind
    if blind["runs"]:
        print(f"\nblind start (wheel 1 locked at t = 0, first leg along body x), {blind['runs']} "
              f"runs: isolated {blind['detected_right']}, delay median "
              f"{_fmt(blind['delay_median_s'])} s (max {_fmt(blind['delay_max_s'])}), wheel 1 "
              f"blind {_fmt(blind['blind_median_s'])} s (median); self-test before departure "
              f"right {blind['self_test_right']}")  # fmt: skip
    report["probing_blind_start"] = {}
    for profile in profiles if (9 if a.quick else a.probe_runs) > 0 else []:
        for cell in probe_plants:
            for v in variants:
                pb = probing_blind_start(9 if a.quick else a.probe_runs,
                                         estimator=PROFILES[profile]["estimator"], plant=cell,
                                         probe=PROBE_VARIANTS[v], preset=a.preset)  # fmt: skip
                key = "/".join([a.preset] * (a.preset != "omni3") + [profile]
                               + [cell] * (cell != "nominal") + [v] * (v != "default"))  # fmt: skip
                report["probing_blind_start"][key] = pb
                print_probing(key, pb)
    ow = probing_other_wheel(1 if a.quick else a.other_seeds)
    report["probing_other_wheel"] = ow
    if ow["runs"]:
        print(f"\nanother wheel (2 or 3) locked during wheel 1's spell, {ow['runs']} runs: "
              "decision delay median / p95 [s], excess over the run without probing "
              "median / max [s]")
        for name in ["off", *PROBE_VARIANTS]:
            o = ow[name]
            print(f"  {name:10s} {o['delay_median_s']:5.2f} {o['delay_p95_s']:5.2f}   "
                  f"{o['excess_median_s']:5.2f} {o['excess_max_s']:5.2f}  missed {o['missed']}")
    pc = probing_cost(1 if a.quick else a.healthy_seeds, probe=PROBE_VARIANTS[a.cost_variant])
    report["probing_cost"] = pc
    if pc["missions"]:
        print(f"healthy missions with / without probing: {pc['missions']} pairs, "
              f"{pc['sim_hours'][0]:.2f} / {pc['sim_hours'][1]:.2f} h simulated, completed "
              f"{pc['completed'][0]} / {pc['completed'][1]}, false alarms "
              f"{pc['false_alarms'][0]} / {pc['false_alarms'][1]}, collisions "
              f"{pc['collisions'][0]} / {pc['collisions'][1]}, arrival ratio median "
              f"{_fmt(pc['arrival_ratio_median'], 3)} max {_fmt(pc['arrival_ratio_max'], 3)}, "
              f"probing {pc['probing_median_s']:.1f} s (median), path gap p95 "
              f"{100 * pc['path_gap_p95_m']:.1f} max {100 * pc['path_gap_max_m']:.1f} cm (two "
              "passive runs: "
              f"{100 * pc['passive_gap_max_m']:.1f} cm), heading at most "
              f"{pc['heading_gap_max_deg']:.1f} deg from the passive run's, excursion of the "
              f"extra commands max {100 * pc['excursion_max_m']:.1f} cm and "
              f"{pc['heading_max_deg']:.1f} deg")  # fmt: skip
    if not a.skip_cost:
        cost = blindness_cost(1 if a.quick else a.repeats)
        report["blindness_cost"] = cost
        print(f"blindness forecast {cost['forecast_us']:.0f} us per call; paper mission "
              f"{cost['step_ms']['1000']:.3f} ms per step without, "
              f"+{cost['added_us_per_step_default']:.0f} us every {cost['default_every']} steps "
              f"(default), "
              f"+{cost['added_us_per_step_every']:.0f} us every step")  # fmt: skip
    report["wall_s"] = time.perf_counter() - t0
    report["load_average_end"] = load_average()
    print(f"wall {report['wall_s']:.0f} s, load average {report['load_average_end']}")
    if not a.quick or a.out != ap.get_default("out"):
        write_report(report, a.out)
    return report


if __name__ == "__main__":
    main()
