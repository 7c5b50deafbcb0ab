"""Validate the MuJoCo plant against the kinematic model; print tables and write JSON.

The same as ``omnifault validate-mujoco``.

:func:`validate_mujoco` drives the physics plant from rest with a set of constant wheel-speed
commands and compares what the base does with :func:`omnifault.model.body_twist`:

* **slip** -- steady-state body twist against the kinematics of the *measured* wheel joint speeds
  (what the contacts lose);
* **error** -- steady-state body twist against the kinematics of the *commanded* speeds (slip plus
  the velocity servos' droop under load);
* **speed and direction error** -- the steady twist's norm against the commanded one [%] and
  the angle between them [deg];
* **time constant** -- first time the twist reaches ``1 - 1/e`` of its steady value (along it);
* **settling time** -- first time after which the body twist stays within ``band`` of its steady
  value, and its overshoot.

Twists are compared in rim-speed units, ``[vx, vy, L w]`` [m/s], so translation and rotation
weigh alike; percentages are relative to the norm of the reference twist.

It then injects each fault kind on the last wheel and checks that the physics does what the fault
means (locked: rim speed ~0 and the base obeys the locked kinematics; free: the wheel turns
freely and the motion leaves the locked model; partial and stuck: the scaled / offset
kinematics), and times a plant step against the kinematic plant.

These are open-loop characterisations of the plant: they drive :class:`MujocoPlant` (and time
:class:`KinematicPlant`) directly with constant commands; missions on the physics plant go
through the simulator (``benchmarks/mujoco_missions.py``).

Usage::

    python benchmarks/mujoco_validation.py [--out benchmarks/results/mujoco_validation.json]
        [--preset omni3] [--timestep 0.0025] [--noslip 0] [--cone elliptic] [--duration 2.0]
        [--no-timing] [--compare]

``--preset`` picks the robot (:meth:`RobotParams.preset`: omni3, omni4-plus, omni4-x,
mecanum4).

``--compare`` also runs a few alternative settings (finer/coarser physics step, no-slip solver,
pyramidal cone) and prints one summary line for each. Bad settings end with a message naming
the field and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pydantic
from numpy.typing import NDArray

from omnifault.model import (
    PRESETS,
    Fault,
    FaultKind,
    FaultSchedule,
    RobotParams,
    body_twist,
    fault_twist_map,
    inverse_kinematics,
)
from omnifault.sim import KinematicPlant

try:
    import mujoco

    from omnifault.sim.mujoco_plant import MujocoPlant, MujocoSettings
except ImportError as err:  # the 'mujoco' extra is optional
    MISSING: str | None = f"needs the 'mujoco' extra (pip install omnifault[mujoco]): {err}"
else:
    MISSING = None

FloatArray = NDArray[np.float64]

#: Named body twists ``[vx, vy, w]`` [m/s, m/s, rad/s] whose wheel speeds are the test commands.
DEFAULT_TWISTS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("forward 0.5 m/s", (0.5, 0.0, 0.0)),
    ("sideways 0.5 m/s", (0.0, 0.5, 0.0)),
    ("diagonal", (0.35, -0.35, 0.0)),
    ("slow 0.05 m/s", (0.05, 0.0, 0.0)),
    ("spin 2 rad/s", (0.0, 0.0, 2.0)),
    ("arc", (0.4, 0.0, 1.0)),
    ("mixed", (-0.2, 0.3, -1.5)),
    ("fast (90 % wheel limit)", (0.6, 0.6, 0.0)),
)

#: Pass thresholds of the validation [%]: steady-state slip and error, fault-model agreement.
STEADY_TOLERANCE_PCT = 3.0
FAULT_TOLERANCE_PCT = 5.0


def _weights(params: RobotParams) -> FloatArray:
    return np.array([1.0, 1.0, params.body_radius])


def _rel_pct(a: FloatArray, ref: FloatArray, w: FloatArray) -> float:
    scale = float(np.linalg.norm(w * ref))
    return 100.0 * float(np.linalg.norm(w * (a - ref))) / max(scale, 1e-12)


def twist_command(params: RobotParams, xi: Sequence[float]) -> FloatArray:
    """Wheel speeds [rad/s] that drive the body twist ``xi = [vx, vy, w]`` (body frame)."""
    return np.asarray(inverse_kinematics(params, 0.0, np.asarray(xi, dtype=float)), dtype=float)


def _run_constant(
    params: RobotParams,
    omega: FloatArray,
    settings: MujocoSettings,
    faults: Sequence[Fault],
    duration: float,
    sample_dt: float,
) -> dict[str, FloatArray]:
    plant = MujocoPlant(params, FaultSchedule(faults, n_wheels=params.n_wheels), sample_dt,
                        settings=settings)
    plant.reset(np.zeros(3))
    steps = int(round(duration / sample_dt))
    t = np.arange(1, steps + 1, dtype=np.float64) * sample_dt
    xi = np.empty((steps, 3))
    w = np.empty((steps, params.n_wheels))
    q = np.empty((steps, 3))
    for k in range(steps):
        q[k] = plant.step(omega, k * sample_dt)
        xi[k] = plant.body_velocity()
        w[k] = plant.last_omega_actual
    return {"t": np.asarray(t, dtype=np.float64), "xi": xi, "omega": w, "q": q}


def _time_constant(t: FloatArray, xi: FloatArray, ss: FloatArray, wts: FloatArray) -> float:
    """First time [s] the twist's component along its steady value reaches ``1 - 1/e`` of it
    (linear interpolation between samples, from rest at ``t = 0``)."""
    scale = max(float(np.linalg.norm(wts * ss)), 1e-12)
    proj = np.concatenate([[0.0], (wts * xi) @ (wts * ss) / scale**2])
    tt = np.concatenate([[0.0], t])
    level = 1.0 - math.exp(-1.0)
    k = int(np.argmax(proj >= level))
    if proj[k] < level:
        return float("nan")
    return float(tt[k - 1] + (level - proj[k - 1]) / (proj[k] - proj[k - 1]) * (tt[k] - tt[k - 1]))


def _direction_deg(a: FloatArray, ref: FloatArray, w: FloatArray) -> float:
    """Angle [deg] between two twists in rim-speed units ``[vx, vy, L w]``."""
    u, v = w * a, w * ref
    c = float(u @ v) / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-300)
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def _settling(t: FloatArray, xi: FloatArray, ss: FloatArray, wts: FloatArray,
              band: float) -> tuple[float, float]:
    """Settling time [s] into ``band`` (fraction) of the steady twist and overshoot [%]."""
    scale = max(float(np.linalg.norm(wts * ss)), 1e-12)
    dev = np.linalg.norm(wts * (xi - ss), axis=1) / scale
    outside = np.nonzero(dev > band)[0]
    settle = 0.0 if outside.size == 0 else float(t[min(outside[-1] + 1, t.size - 1)])
    # overshoot: largest excursion beyond the steady value along its direction
    unit = wts * ss / scale
    proj = (wts * xi) @ unit / scale
    return settle, max(0.0, 100.0 * (float(proj.max()) - 1.0))


def _within_limits(params: RobotParams, omega: FloatArray) -> FloatArray:
    """``omega`` scaled down to 90 % of the wheel speed limit if it needs more."""
    peak = float(np.max(np.abs(omega)))
    if peak > 0.9 * params.max_wheel_speed:
        return omega * (0.9 * params.max_wheel_speed / peak)
    return omega


def steady_state_row(
    params: RobotParams,
    name: str,
    omega: FloatArray,
    settings: MujocoSettings,
    duration: float = 2.0,
    sample_dt: float = 0.01,
    window: float = 0.5,
    band: float = 0.02,
) -> dict[str, Any]:
    """Steady-state and transient figures of one constant command from rest (healthy robot)."""
    run = _run_constant(params, omega, settings, (), duration, sample_dt)
    wts = _weights(params)
    tail = run["t"] > run["t"][-1] - window + 1e-9
    xi_ss = run["xi"][tail].mean(axis=0)
    om_ss = run["omega"][tail].mean(axis=0)
    xi_cmd = np.asarray(body_twist(params, omega), dtype=float)
    xi_joint = np.asarray(body_twist(params, om_ss), dtype=float)
    settle, overshoot = _settling(run["t"], run["xi"], xi_ss, wts, band)
    rim = params.S_body @ xi_ss - params.wheel_radius * om_ss
    return {
        "name": name,
        "omega_cmd": omega.tolist(),
        "omega_ss": om_ss.tolist(),
        "twist_cmd": xi_cmd.tolist(),
        "twist_ss": xi_ss.tolist(),
        "slip_pct": _rel_pct(xi_ss, xi_joint, wts),
        "error_pct": _rel_pct(xi_ss, xi_cmd, wts),
        "speed_error_pct": 100.0 * (float(np.linalg.norm(wts * xi_ss))
                                    / max(float(np.linalg.norm(wts * xi_cmd)), 1e-12) - 1.0),
        "direction_error_deg": _direction_deg(xi_ss, xi_cmd, wts),
        "time_constant_s": _time_constant(run["t"], run["xi"], xi_ss, wts),
        "wheel_droop_pct": 100.0 * float(np.linalg.norm(om_ss - omega))
        / max(float(np.linalg.norm(omega)), 1e-12),
        "max_rim_slip_mps": float(np.max(np.abs(rim))),
        "settling_time_s": settle,
        "overshoot_pct": overshoot,
        "ripple_pct": max(_rel_pct(x, xi_ss, wts) for x in run["xi"][tail]),
    }


def fault_rows(
    params: RobotParams,
    settings: MujocoSettings,
    omega: FloatArray,
    duration: float = 2.0,
    sample_dt: float = 0.01,
    window: float = 0.5,
    stuck_value: float = 5.0,
    partial_gamma: float = 0.5,
) -> list[dict[str, Any]]:
    """Each fault kind on the last wheel from t = 0 under the constant command ``omega``.

    Every row compares the steady body twist with the kinematic model of the fault and records
    the failed wheel's joint speed and rim speed ``(S_b xi)_j`` [m/s]. On three wheels the
    models are the ``gamma`` / ``offset`` kinematics, ``free`` against the locked model (what the
    controller and detector assume). On more wheels a locked or free wheel is a constraint
    (:func:`omnifault.model.fault_twist_map`: the locked wheel's rolling constraint holds, the
    working wheels' mismatch is least; a free wheel constrains nothing) and ``free`` is
    compared with the free model; partial and stuck wheels still drive (least squares).
    """
    n = params.n_wheels
    j = n  # 1-based failed wheel
    wts = _weights(params)
    cases: list[tuple[str, Fault | None, FloatArray, FloatArray]] = []
    ones, zeros = np.ones(n), np.zeros(n)
    g_lock = ones.copy()
    g_lock[j - 1] = 0.0
    g_part = ones.copy()
    g_part[j - 1] = partial_gamma
    off_stuck = zeros.copy()
    off_stuck[j - 1] = stuck_value
    cases.append(("healthy", None, ones, zeros))
    cases.append(("locked", Fault(wheel=j, kind=FaultKind.LOCKED), g_lock, zeros))
    cases.append(("free", Fault(wheel=j, kind=FaultKind.FREE), g_lock, zeros))
    partial = Fault(wheel=j, kind=FaultKind.PARTIAL, gamma=partial_gamma)
    cases.append(("partial", partial, g_part, zeros))
    stuck = Fault(wheel=j, kind=FaultKind.STUCK, value=stuck_value)
    cases.append(("stuck", stuck, g_lock, off_stuck))
    rows: list[dict[str, Any]] = []
    finals: dict[str, FloatArray] = {}
    for kind, fault, gamma, offset in cases:
        run = _run_constant(params, omega, settings, () if fault is None else (fault,),
                            duration, sample_dt)
        tail = run["t"] > run["t"][-1] - window + 1e-9
        xi_ss = run["xi"][tail].mean(axis=0)
        om_ss = run["omega"][tail].mean(axis=0)
        xi_model = np.asarray(body_twist(params, omega, gamma, offset), dtype=float)
        if n > 3 and kind in ("locked", "free"):
            m = (fault_twist_map(params, locked=(j,)) if kind == "locked"
                 else fault_twist_map(params, free=(j,)))
            xi_model = m @ omega
        rim = params.S_body @ xi_ss
        finals[kind] = run["q"][-1]
        wheel_model = float(gamma[j - 1] * omega[j - 1] + offset[j - 1])
        if n > 3 and kind == "free":
            wheel_model = float(params.J[j - 1] @ xi_model)
        rows.append({
            "fault": kind,
            "wheel": j,
            "model": "locked" if kind == "free" and n == 3 else kind,
            "twist_ss": xi_ss.tolist(),
            "twist_model": xi_model.tolist(),
            "model_error_pct": _rel_pct(xi_ss, xi_model, wts),
            "wheel_speed_radps": float(om_ss[j - 1]),
            "wheel_speed_model_radps": wheel_model,
            "healthy_error_pct": _rel_pct(xi_ss, np.asarray(body_twist(params, omega)), wts),
            "rim_speed_mps": float(rim[j - 1]),
            "final_pose": run["q"][-1].tolist(),
        })
    for row in rows:
        d = finals[row["fault"]][:2] - finals["locked"][:2]
        row["distance_from_locked_m"] = float(np.hypot(*d))
    return rows


def time_plants(
    params: RobotParams,
    settings: MujocoSettings,
    dt: float = 0.1,
    steps: int = 600,
    seed: int = 0,
) -> dict[str, float]:
    """Mean cost of one plant step [ms] at control period ``dt``: MuJoCo and kinematic."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * dt
    # a smooth, varying command with a locked-wheel fault half-way
    base = twist_command(params, (0.3, 0.2, 0.5))
    cmds = base[None, :] * (1.0 + 0.5 * np.sin(0.5 * t))[:, None]
    faults = FaultSchedule([Fault(wheel=params.n_wheels, time=t[steps // 2])],
                           n_wheels=params.n_wheels)
    out: dict[str, float] = {}
    for name in ("mujoco", "kinematic"):
        if name == "mujoco":
            plant: Any = MujocoPlant(params, faults, dt, settings=settings, rng=rng,
                                     wheel_std=0.05)
        else:
            plant = KinematicPlant(params, faults, dt, rng, wheel_std=0.05)
        plant.reset(np.zeros(3))
        t0 = time.perf_counter()
        for k in range(steps):
            plant.step(cmds[k], float(t[k]))
        out[f"{name}_step_ms"] = 1e3 * (time.perf_counter() - t0) / steps
    out["mission_plant_s"] = out["mujoco_step_ms"] * 600 / 1e3
    # wall-clock seconds per simulated second of each plant
    out["mujoco_wall_per_sim_s"] = out["mujoco_step_ms"] / 1e3 / dt
    out["kinematic_wall_per_sim_s"] = out["kinematic_step_ms"] / 1e3 / dt
    out["dt"] = dt
    out["steps"] = steps
    return out


def validate_mujoco(
    params: RobotParams | None = None,
    settings: MujocoSettings | None = None,
    twists: Sequence[tuple[str, Sequence[float]]] = DEFAULT_TWISTS,
    duration: float = 2.0,
    sample_dt: float = 0.01,
    timing: bool = True,
) -> dict[str, Any]:
    """Steady-state, transient, fault and timing validation of :class:`MujocoPlant`.

    Parameters
    ----------
    params : RobotParams, optional
        Geometry (default :class:`RobotParams`).
    settings : MujocoSettings, optional
        Physics settings (defaults if ``None``).
    twists : sequence of (name, [vx, vy, w])
        Body twists whose wheel speeds are commanded from rest; a twist needing more than the
        wheel speed limit is scaled down to 90 % of it.
    duration : float
        Length of each run [s]; the steady state is the mean over its last 0.5 s.
    sample_dt : float
        Control period [s] of the runs (also the sampling of the transient).
    timing : bool
        Also time a plant step against the kinematic plant.

    Returns
    -------
    dict
        ``steady_state`` (one row per command), ``faults`` (one row per fault kind), ``timing``,
        ``summary`` (worst figures and ``passed`` flags with their thresholds), ``settings``,
        ``params`` and ``versions``.
    """
    params = params if params is not None else RobotParams()
    settings = settings if settings is not None else MujocoSettings()
    if not math.isfinite(duration) or duration < 1.0:
        raise ValueError(f"duration must be >= 1 s (0.5 s of it is averaged), got {duration}")
    if not math.isfinite(sample_dt) or not 0 < sample_dt <= 0.1:
        raise ValueError(f"sample_dt must be in (0, 0.1] s, got {sample_dt}")
    rows = []
    for name, xi in twists:
        omega = _within_limits(params, twist_command(params, xi))
        rows.append(steady_state_row(params, name, omega, settings, duration, sample_dt))
    mixed = _within_limits(params, twist_command(params, (-0.2, 0.3, -1.5)))
    frows = fault_rows(params, settings, mixed, duration, sample_dt)
    by = {r["fault"]: r for r in frows}
    rim_scale = float(np.max(np.abs(params.S_body @ np.asarray(by["healthy"]["twist_ss"]))))
    free_vs_locked = _rel_pct(np.asarray(by["free"]["twist_ss"]),
                              np.asarray(by["locked"]["twist_model"]), _weights(params))
    if params.n_wheels == 3:
        checks = {
            "locked_rim_speed_small": abs(by["locked"]["rim_speed_mps"])
            < FAULT_TOLERANCE_PCT / 100.0 * rim_scale,
            "locked_matches_model": by["locked"]["model_error_pct"] < FAULT_TOLERANCE_PCT,
            "free_wheel_turns": abs(by["free"]["wheel_speed_radps"]) > 0.5,
            "free_differs_from_locked": free_vs_locked > 2 * FAULT_TOLERANCE_PCT,
            "partial_matches_model": by["partial"]["model_error_pct"] < FAULT_TOLERANCE_PCT,
            "stuck_matches_model": by["stuck"]["model_error_pct"] < FAULT_TOLERANCE_PCT,
        }
    else:
        # over-actuated: the wheels that still drive push against the failed one (their soft
        # servos and the locked wheel's friction share the mismatch), so the base goes part of
        # the way from the healthy motion to the fault's model
        checks = {
            "locked_contact_slowed": abs(by["locked"]["rim_speed_mps"])
            < 0.5 * abs(by["healthy"]["rim_speed_mps"]),
            "free_wheel_turns": abs(by["free"]["wheel_speed_radps"]) > 0.5,
            "free_matches_model": by["free"]["model_error_pct"] < FAULT_TOLERANCE_PCT,
            "free_differs_from_locked": free_vs_locked > 2 * FAULT_TOLERANCE_PCT,
        }
        checks |= {
            f"{k}_towards_model": by[k]["model_error_pct"] < by[k]["healthy_error_pct"]
            for k in ("locked", "partial", "stuck")
        }
    summary = {
        "max_slip_pct": max(r["slip_pct"] for r in rows),
        "max_error_pct": max(r["error_pct"] for r in rows),
        "max_settling_time_s": max(r["settling_time_s"] for r in rows),
        "max_overshoot_pct": max(r["overshoot_pct"] for r in rows),
        "steady_tolerance_pct": STEADY_TOLERANCE_PCT,
        "fault_tolerance_pct": FAULT_TOLERANCE_PCT,
        "steady_state_passed": all(r["error_pct"] < STEADY_TOLERANCE_PCT for r in rows),
        "fault_checks": checks,
        "faults_passed": all(checks.values()),
    }
    result: dict[str, Any] = {
        "params": {
            "wheel_radius": params.wheel_radius,
            "body_radius": params.body_radius,
            "wheel_angles_deg": list(params.wheel_angles_deg),
            "max_wheel_speed": params.max_wheel_speed,
            "wheels": [[w.x, w.y, math.degrees(w.drive_angle), math.degrees(w.roller_angle),
                        w.radius] for w in params.as_wheels()],
        },
        "settings": settings.model_dump(mode="json"),
        "duration_s": duration,
        "sample_dt_s": sample_dt,
        "steady_state": rows,
        "faults": frows,
        "summary": summary,
        "versions": {"mujoco": mujoco.__version__, "python": platform.python_version()},
    }
    if timing:
        result["timing"] = time_plants(params, settings)
    return result


def format_validation(result: dict[str, Any]) -> str:
    """Plain-text tables of a :func:`validate_mujoco` result."""
    lines = ["steady state (healthy, from rest)",
             f"{'command':<26}{'slip %':>8}{'error %':>9}{'speed %':>9}{'dir deg':>9}"
             f"{'droop %':>9}{'rim slip mm/s':>15}{'tau s':>7}{'settle s':>10}"
             f"{'overshoot %':>13}"]
    for r in result["steady_state"]:
        lines.append(
            f"{r['name']:<26}{r['slip_pct']:>8.2f}{r['error_pct']:>9.2f}"
            f"{r['speed_error_pct']:>9.2f}{r['direction_error_deg']:>9.2f}"
            f"{r['wheel_droop_pct']:>9.2f}{1e3 * r['max_rim_slip_mps']:>15.2f}"
            f"{r['time_constant_s']:>7.3f}{r['settling_time_s']:>10.2f}"
            f"{r['overshoot_pct']:>13.1f}"
        )
    lines += ["", f"faults on wheel {result['faults'][0]['wheel']} (command 'mixed')",
              f"{'fault':<9}{'vs model':>10}{'error %':>9}{'vs healthy %':>14}{'wheel rad/s':>13}"
              f"{'model rad/s':>13}{'rim m/s':>9}{'from locked m':>15}"]
    for r in result["faults"]:
        lines.append(
            f"{r['fault']:<9}{r['model']:>10}{r['model_error_pct']:>9.2f}"
            f"{r['healthy_error_pct']:>14.2f}"
            f"{r['wheel_speed_radps']:>13.3f}{r['wheel_speed_model_radps']:>13.3f}"
            f"{r['rim_speed_mps']:>9.4f}{r['distance_from_locked_m']:>15.3f}"
        )
    s = result["summary"]
    lines += ["", f"max slip {s['max_slip_pct']:.2f} %, max error {s['max_error_pct']:.2f} % "
              f"(tolerance {s['steady_tolerance_pct']} %), max settling "
              f"{s['max_settling_time_s']:.2f} s; steady state "
              f"{'PASSED' if s['steady_state_passed'] else 'FAILED'}"]
    failed = [k for k, v in s["fault_checks"].items() if not v]
    lines.append("fault checks " + ("PASSED" if not failed else "FAILED: " + ", ".join(failed)))
    if "timing" in result:
        tm = result["timing"]
        lines.append(
            f"plant step at dt={tm['dt']} s: MuJoCo {tm['mujoco_step_ms']:.3f} ms, kinematic "
            f"{tm['kinematic_step_ms']:.4f} ms ({tm['steps']} steps); wall time per simulated "
            f"second: MuJoCo {tm['mujoco_wall_per_sim_s']:.4f} s, kinematic "
            f"{tm['kinematic_wall_per_sim_s']:.5f} s"
        )
    return "\n".join(lines)


def write_validation(result: dict[str, Any], path: str | Path) -> Path:
    """Write a :func:`validate_mujoco` result as JSON; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(result, indent=2))
    return p


VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("timestep 0.001 s", {"timestep": 0.001}),
    ("timestep 0.004 s", {"timestep": 0.004}),
    ("noslip 10", {"noslip_iterations": 10}),
    ("pyramidal cone", {"cone": "pyramidal"}),
    ("kv 1.0", {"kv": 1.0}),
)


def compare_variants(result: dict[str, Any], settings: MujocoSettings, duration: float,
                     timing: bool, params: RobotParams | None = None) -> list[dict[str, Any]]:
    """Summary of the default and of each of :data:`VARIANTS`; prints one line each."""
    rows = []
    print("\nvariants (worst over the commands; fault checks)")
    print(f"{'variant':<20}{'slip %':>8}{'error %':>9}{'settle s':>10}{'faults':>8}"
          f"{'step ms':>9}")
    for name, kw in (("default", {}),) + VARIANTS:
        r = result if not kw else validate_mujoco(
            params, settings=MujocoSettings(**{**settings.model_dump(), **kw}), duration=duration,
            timing=timing,
        )
        s = r["summary"]
        step = r["timing"]["mujoco_step_ms"] if "timing" in r else float("nan")
        rows.append({"variant": name, "settings": kw, "summary": s, "timing": r.get("timing")})
        print(f"{name:<20}{s['max_slip_pct']:>8.2f}{s['max_error_pct']:>9.2f}"
              f"{s['max_settling_time_s']:>10.2f}{'ok' if s['faults_passed'] else 'FAIL':>8}"
              f"{step:>9.3f}")
    return rows


def fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/mujoco_validation.json",
                    help="JSON output file")
    ap.add_argument("--preset", default="omni3", help=f"robot: {' | '.join(PRESETS)}")
    ap.add_argument("--timestep", type=float, default=None, help="physics step [s]")
    ap.add_argument("--noslip", type=int, default=None, help="no-slip solver iterations")
    ap.add_argument("--cone", default=None, help="friction cone: elliptic | pyramidal")
    ap.add_argument("--duration", type=float, default=2.0, help="length of each run [s] (>= 1)")
    ap.add_argument("--timing", action=argparse.BooleanOptionalAction, default=True,
                    help="time a plant step against the kinematic plant too")
    ap.add_argument("--compare", action="store_true", help="also run the variant settings")
    args = ap.parse_args(argv)
    if MISSING is not None:
        return fail(f"validate-mujoco {MISSING}")
    given = {"timestep": args.timestep, "noslip_iterations": args.noslip, "cone": args.cone}
    try:
        settings = MujocoSettings.model_validate({k: v for k, v in given.items() if v is not None})
    except pydantic.ValidationError as exc:
        e = exc.errors()[0]
        return fail(f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']} (got {e.get('input')!r})")
    t0 = time.perf_counter()
    try:
        params = RobotParams.preset(args.preset)
        result = validate_mujoco(params, settings=settings, duration=args.duration,
                                 timing=args.timing)
    except ValueError as exc:
        return fail(str(exc))
    result["preset"] = args.preset
    result["wall_time_s"] = time.perf_counter() - t0
    print(f"robot {args.preset}, {params.n_wheels} wheels")
    print(format_validation(result))
    print(f"validation wall time {result['wall_time_s']:.1f} s")
    if args.compare:
        result["variants"] = compare_variants(result, settings, args.duration, args.timing,
                                              params)
    print(f"wrote {write_validation(result, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
