"""The passive-roller wheel model against the capsule model, side by side.

Sections:

1. **validation** -- :func:`validate_mujoco` (slip, error against the commanded kinematics,
   settling, overshoot, twist ripple, fault rows) on ``wheel_model: capsule`` and ``rollers``,
   the same commands, durations and sampling for both.
2. **ride** -- chassis height (peak to peak) and tilt rate at constant commands from rest: what
   the roller hand-overs do to the base.
3. **missions** -- built-in scenarios through :class:`omnifault.sim.Simulator` with the
   fault-aware controller on both wheel models (``paper`` and ``paper-obstacles`` in modes 0-3,
   mode ``j`` = wheel ``j`` locked at 10 s; ``paper`` with wheel ``j`` free-spinning from 10 s;
   every other built-in scenario with its own faults). Off-model checks: the detector and the
   controller were tuned on the kinematic model. ``--stiff`` also runs both wheel models with
   stiff servos (``kv`` 5 N m s/rad, 3 N m).
4. **cost** -- one plant step per 0.1 s control period on both wheel models
   (:func:`time_plants`), interleaved, median over repeats.

``--compare`` adds one summary line per roller variant (physics step, roller friction, one row,
more rollers, capsule-shaped rollers).

Usage::

    python benchmarks/mujoco_rollers.py [--out benchmarks/results/mujoco_rollers.json]
        [--repeats 5] [--compare] [--stiff] [--no-missions]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Any

import numpy as np
from mujoco_validation import time_plants, twist_command, validate_mujoco
from output import load_average, write_report

from omnifault.config import Scenario, list_scenarios, load_scenario, scenario_from_dict
from omnifault.model import FaultSchedule, RobotParams
from omnifault.sim import Simulator
from omnifault.sim.metrics import format_value
from omnifault.sim.mujoco_plant import MujocoPlant, MujocoSettings

MODELS: dict[str, dict[str, Any]] = {"capsule": {}, "rollers": {"wheel_model": "rollers"}}
#: Servos ten times stiffer with three times the torque (``--stiff``), on both wheel models.
STIFF: dict[str, Any] = {"kv": 5.0, "torque_limit": 3.0}
PAPER = ("paper", "paper-obstacles")
CONTROLLER = "fault-aware"

VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("timestep 1 ms", {"timestep": 0.001}),
    ("timestep 5 ms", {"timestep": 0.005}),
    ("no roller friction", {"roller_frictionloss": 0.0, "roller_damping": 0.0}),
    ("12 rollers, 0.18 r", {"roller_count": 12, "roller_radius_ratio": 0.18}),
    ("1 row of 6, 0.2 r", {"roller_rows": 1, "roller_count": 6, "roller_radius_ratio": 0.2}),
    ("capsule rollers", {"roller_shape": "capsule"}),
)

RIDE_TWISTS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("forward 0.5 m/s", (0.5, 0.0, 0.0)),
    ("spin 2 rad/s", (0.0, 0.0, 2.0)),
    ("mixed", (-0.2, 0.3, -1.5)),
)


def fmt(v: Any, d: int = 2) -> str:
    return format_value(v, d, missing="-")


# --------------------------------------------------------------------------- 1. validation
def side_by_side(names: list[str], label_head: str, head: str, rows: list[list[dict[str, Any]]],
                 label: Any, cell: Any) -> None:
    """Print one line per row: its label, then one cell per model."""
    width = len(head)
    print(f"  {'':<{len(label_head)}}" + " | ".join(f"{k:^{width}}" for k in names))
    print(f"  {label_head}" + " | ".join(head for _ in names))
    for per_model in zip(*rows, strict=True):
        print(f"  {label(per_model[0]):<{len(label_head)}}"
              + " | ".join(cell(r) for r in per_model))


def section_validation(settings: dict[str, MujocoSettings]) -> dict[str, Any]:
    res = {k: validate_mujoco(settings=s, timing=False) for k, s in settings.items()}
    names = list(res)
    print("\n== 1. steady state from rest, healthy (slip, err, over(shoot), ripple in %, "
          "settle in s)")
    side_by_side(
        names, f"{'command':<18}", f"{'slip':>6}{'err':>6}{'settle':>7}{'over':>6}{'ripple':>7}",
        [res[k]["steady_state"] for k in names],
        lambda r: r["name"].replace("wheel limit", "limit"),
        lambda r: (f"{r['slip_pct']:>6.2f}{r['error_pct']:>6.2f}{r['settling_time_s']:>7.2f}"
                   f"{r['overshoot_pct']:>6.1f}{r['ripple_pct']:>7.2f}"),
    )
    print(f"\n   faults on wheel {res[names[0]]['faults'][0]['wheel']}, command 'mixed' (err %, "
          "wheel rad/s, rim m/s, distance from the locked run m)")
    side_by_side(
        names, f"{'fault':<8}{'model':<8}", f"{'err':>6}{'wheel':>8}{'rim':>8}{'lock':>7}",
        [res[k]["faults"] for k in names],
        lambda r: f"{r['fault']:<8}{r['model']}",
        lambda r: (f"{r['model_error_pct']:>6.2f}{r['wheel_speed_radps']:>8.3f}"
                   f"{r['rim_speed_mps']:>8.4f}{r['distance_from_locked_m']:>7.3f}"),
    )
    for k in names:
        s = res[k]["summary"]
        failed = [c for c, ok in s["fault_checks"].items() if not ok]
        print(f"{k:<8} max slip {s['max_slip_pct']:.2f} %, max error {s['max_error_pct']:.2f} % "
              f"(tolerance {s['steady_tolerance_pct']} %: "
              f"{'passed' if s['steady_state_passed'] else 'FAILED'}), fault checks "
              + ("passed" if not failed else "FAILED: " + ", ".join(failed)))
    return res


# --------------------------------------------------------------------------- 2. ride
def ride(settings: MujocoSettings, xi: tuple[float, float, float], seconds: float = 2.0,
         dt: float = 0.01, params: RobotParams | None = None) -> dict[str, float]:
    """Chassis height peak to peak [mm] and largest tilt rate [rad/s] over the last second of a
    constant command from rest, and the fastest roller [rad/s]."""
    p = params if params is not None else RobotParams()
    plant = MujocoPlant(p, FaultSchedule(n_wheels=p.n_wheels), dt, settings=settings)
    omega = twist_command(p, xi)
    n = int(round(seconds / dt))
    z, tilt, roller = np.empty(n), np.empty(n), np.zeros(n)
    for k in range(n):
        plant.step(omega, k * dt)
        z[k] = plant.data.qpos[2]
        tilt[k] = float(np.hypot(*plant.data.qvel[3:5]))
        rs = plant.roller_speeds()
        roller[k] = float(np.max(np.abs(rs))) if rs.size else 0.0
    tail = slice(n - int(round(1.0 / dt)), n)
    return {
        "height_pp_mm": 1e3 * float(np.ptp(z[tail])),
        "height_mean_mm": 1e3 * float(np.mean(z[tail])),
        "tilt_rate_max_radps": float(np.max(tilt[tail])),
        "roller_speed_max_radps": float(np.max(roller[tail])),
    }


def section_ride(settings: dict[str, MujocoSettings]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    print("\n== 2. ride over the last 1 s of a constant command from rest")
    print(f"{'command':<18}{'model':<9}{'height mm':>10}{'p-p mm':>8}{'tilt rad/s':>11}"
          f"{'roller rad/s':>13}")
    for name, xi in RIDE_TWISTS:
        for k, s in settings.items():
            r = ride(s, xi)
            out[f"{name} / {k}"] = r
            print(f"{name:<18}{k:<9}{r['height_mean_mm']:>10.2f}{r['height_pp_mm']:>8.3f}"
                  f"{r['tilt_rate_max_radps']:>11.4f}{r['roller_speed_max_radps']:>13.1f}")
    return out


# --------------------------------------------------------------------------- 3. missions
def on_model(sc: Scenario, mujoco: dict[str, Any], faults: list[dict[str, Any]] | None = None
             ) -> Scenario:
    """A validated copy of ``sc`` on the MuJoCo plant with these settings (and faults)."""
    data = sc.model_dump(mode="json")
    data["plant"] = {"type": "mujoco", "mujoco": dict(mujoco)}
    if faults is not None:
        data["faults"] = faults
    return scenario_from_dict(data, f"{data['name']} on the MuJoCo plant")


def fault_at(mode: int, kind: str = "locked", t: float = 10.0) -> list[dict[str, Any]]:
    return [] if mode == 0 else [{"wheel": mode, "time": t, "kind": kind}]


def missions() -> list[tuple[str, Scenario, list[dict[str, Any]] | None]]:
    out: list[tuple[str, Scenario, list[dict[str, Any]] | None]] = []
    for name in list_scenarios():
        base = load_scenario(name)
        if name in PAPER:
            out += [(f"{name} m{j}", base, fault_at(j)) for j in range(4)]
        else:
            out.append((name, base, None))
    paper = load_scenario("paper")
    out += [(f"paper free{j}", paper, fault_at(j, "free")) for j in (1, 2, 3)]
    return out


def section_missions(settings: dict[str, dict[str, Any]]) -> dict[str, Any]:
    sim = Simulator()
    rows: list[dict[str, Any]] = []
    print("\n== 3. closed-loop missions, fault-aware controller (wheel: detected/true)")
    head = (f"{'mission':<24}{'model':<15}{'status':<15}{'wp':>5}{'RMSE m':>8}{'wheel':>7}"
            f"{'kind':>8}{'delay s':>8}{'FA':>4}{'coll':>5}{'wall s':>7}")
    print(head)
    print("-" * len(head))
    for label, base, faults in missions():
        for k, kw in settings.items():
            sc = on_model(base, kw, faults)
            t0 = time.perf_counter()
            m = sim.run(sc, controller=CONTROLLER).metrics
            wall = time.perf_counter() - t0
            det = m.detection
            true = sc.faults[0].wheel if sc.faults else None
            rows.append({
                "mission": label, "model": k, "status": m.status,
                "waypoints": f"{m.waypoints_reached}/{m.waypoints_total}",
                "tracking_rmse_m": m.tracking_rmse_m, "true_wheel": true,
                "true_kind": sc.faults[0].kind.value if sc.faults else None,
                "detected": det.detected, "detected_wheel": det.wheel, "kind": det.kind,
                "delay_s": det.delay_s, "false_alarms": det.false_alarms,
                "collisions": m.collisions, "wall_time_s": wall,
            })
            r = rows[-1]
            wheel = f"{fmt(det.wheel)}/{true}" if true else fmt(det.wheel)
            print(f"{label:<24}{k:<15}{m.status:<15}{r['waypoints']:>5}"
                  f"{m.tracking_rmse_m:>8.3f}{wheel:>7}{fmt(det.kind):>8}{fmt(det.delay_s):>8}"
                  f"{det.false_alarms:>4}{m.collisions:>5}{wall:>7.2f}")
    summary = {}
    for k in settings:
        rs = [r for r in rows if r["model"] == k]
        faulty = [r for r in rs if r["true_wheel"]]
        summary[k] = {
            "missions": len(rs),
            "completed": sum(r["status"] == "completed" for r in rs),
            "isolated": sum(r["detected_wheel"] == r["true_wheel"] for r in faulty),
            "faulty": len(faulty),
            "false_alarms": sum(r["false_alarms"] for r in rs),
            "collision_steps": sum(r["collisions"] for r in rs),
            "wall_s": sum(r["wall_time_s"] for r in rs),
        }
        s = summary[k]
        print(f"{k:<14} completed {s['completed']}/{s['missions']}, isolated {s['isolated']}/"
              f"{s['faulty']}, false alarms {s['false_alarms']}, collision steps "
              f"{s['collision_steps']}, wall {s['wall_s']:.1f} s")
    return {"rows": rows, "summary": summary}


# --------------------------------------------------------------------------- 4. cost
def section_cost(settings: dict[str, MujocoSettings], repeats: int) -> dict[str, Any]:
    p = RobotParams()
    ms: dict[str, list[float]] = {k: [] for k in settings}
    load0 = load_average()
    for _ in range(repeats):
        for k, s in settings.items():
            ms[k].append(time_plants(p, s, steps=300)["mujoco_step_ms"])
    med = {k: statistics.median(v) for k, v in ms.items()}
    print(f"\n== 4. cost of one 0.1 s control period (300 steps, {repeats} repeats, "
          f"interleaved; load average {load0} -> {load_average()})")
    for k in settings:
        print(f"{k:<8} median {med[k]:.3f} ms (min {min(ms[k]):.3f}, max {max(ms[k]):.3f})")
    names = list(settings)
    if len(names) == 2:
        print(f"ratio {names[1]} / {names[0]}: {med[names[1]] / med[names[0]]:.2f}")
    return {"step_ms": ms, "median_ms": med, "load_before": load0, "load_after": load_average()}


# --------------------------------------------------------------------------- variants
def section_compare(base: MujocoSettings) -> list[dict[str, Any]]:
    print("\n== variants of the roller model (worst over the commands)")
    print(f"{'variant':<22}{'slip %':>7}{'err %':>7}{'ripple %':>9}{'lock err %':>11}"
          f"{'free rad/s':>11}{'fwd p-p mm':>11}{'step ms':>8}")
    out = []
    p = RobotParams()
    for name, kw in (("default", {}),) + VARIANTS:
        s = MujocoSettings(**{**base.model_dump(), **kw})
        r = validate_mujoco(settings=s, timing=False)
        by = {f["fault"]: f for f in r["faults"]}
        row = {
            "variant": name, "settings": kw,
            "max_slip_pct": r["summary"]["max_slip_pct"],
            "max_error_pct": r["summary"]["max_error_pct"],
            "max_ripple_pct": max(x["ripple_pct"] for x in r["steady_state"]),
            "locked_error_pct": by["locked"]["model_error_pct"],
            "free_wheel_radps": by["free"]["wheel_speed_radps"],
            "forward_height_pp_mm": ride(s, (0.5, 0.0, 0.0))["height_pp_mm"],
            "step_ms": time_plants(p, s, steps=300)["mujoco_step_ms"],
        }
        out.append(row)
        print(f"{name:<22}{row['max_slip_pct']:>7.2f}{row['max_error_pct']:>7.2f}"
              f"{row['max_ripple_pct']:>9.2f}{row['locked_error_pct']:>11.2f}"
              f"{row['free_wheel_radps']:>11.3f}{row['forward_height_pp_mm']:>11.3f}"
              f"{row['step_ms']:>8.3f}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="benchmarks/results/mujoco_rollers.json")
    ap.add_argument("--repeats", type=int, default=5, help="repeats of the cost measurement")
    ap.add_argument("--compare", action="store_true", help="also run the roller variants")
    ap.add_argument("--stiff", action="store_true", help="missions with stiff servos too")
    ap.add_argument("--no-missions", action="store_true", help="skip the closed-loop missions")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    t0 = time.perf_counter()
    settings = {k: MujocoSettings(**kw) for k, kw in MODELS.items()}
    result: dict[str, Any] = {"load_start": load_average(), "cpus": os.cpu_count(),
                              "settings": {k: s.model_dump(mode="json")
                                           for k, s in settings.items()}}
    result["validation"] = section_validation(settings)
    result["ride"] = section_ride(settings)
    if not args.no_missions:
        models = dict(MODELS)
        if args.stiff:
            models.update({f"{k} stiff": {**kw, **STIFF} for k, kw in MODELS.items()})
        result["missions"] = section_missions(models)
    result["cost"] = section_cost(settings, args.repeats)
    if args.compare:
        result["variants"] = section_compare(settings["rollers"])
    result["total_wall_s"] = time.perf_counter() - t0
    print(f"\ntotal {result['total_wall_s']:.0f} s")
    write_report(result, args.out)


if __name__ == "__main__":
    main()
