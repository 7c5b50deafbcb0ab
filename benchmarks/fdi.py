"""Fault detection and isolation benchmark on scripted wheel-speed trajectories.

Locked, stuck and partial faults; the same as ``omnifault bench fdi``.

Every run is a mission of the package's :class:`omnifault.sim.Simulator` built in code: the
kinematic plant with the true fault (acting from its onset, also inside a control period) and
wheel-speed noise 0.05 rad/s (none on a wheel whose speed the fault sets), pose noise 0.01, and
a :class:`scripted.ScriptedController` that plays the commands and runs the mission's fault
detector. Decisions are scored by the package's scorer
(:func:`omnifault.estimation.score_detection`); the information bound is the simulator's
(``bound=True``). Every run is reproducible from its recorded seed.

The robot is a named geometry (``--preset``, :data:`omnifault.model.PRESETS`; ``omni3``, the
default three-wheel base, unless told): the missions carry it, the trajectories are its wheel
speeds and the faults cycle over its wheels.

Usage: ``python benchmarks/fdi.py [--quick] [--seed N] [--preset NAME] [--out FILE]``
(``FILE`` defaults to ``benchmarks/results/fdi.json`` for ``omni3``,
``benchmarks/results/fdi-NAME.json`` otherwise).
Prints the table and writes the JSON figures (including every run and its seed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scripted import ScriptedController, Trajectory, default_trajectories, figure_eight

from omnifault.config import Scenario, scenario_from_dict
from omnifault.estimation import DetectionScore, DetectorSettings, score_detection
from omnifault.model import PRESETS, Fault, FaultKind, RobotParams
from omnifault.sim import SimResult, Simulator

#: Commanded speed of the failed wheel at onset above which the delay targets apply [rad/s].
TARGET_WHEEL_SPEED = 2.0
DT = 0.1
POSE_STD = 0.01
WHEEL_STD = 0.05
#: The robot when none is named: the paper's three-wheel base, ``RobotParams()``.
DEFAULT_PRESET = "omni3"

_SIM = Simulator()


# ------------------------------------------------------------------ one run
def fdi_scenario(
    steps: int,
    fault: Fault | None,
    seed: int,
    settings: DetectorSettings,
    mismatch_pct: tuple[float, float] = (0.0, 0.0),
    dt: float = DT,
    preset: str = DEFAULT_PRESET,
) -> Scenario:
    """A mission of ``steps`` control periods of the robot ``preset``: kinematic plant with
    ``fault``, the benchmark's noise, the detector ``settings``; the plant's wheel and body radii
    off from the model by ``mismatch_pct`` [%]."""
    faults = [] if fault is None else [{
        "wheel": fault.wheel, "time": fault.time, "kind": fault.kind.value,
        "value": fault.value, "gamma": fault.gamma,
    }]
    return scenario_from_dict({
        "name": "fdi-benchmark",
        "dt": dt,
        "duration": steps * dt,
        "start": [0.0, 0.0, 0.0],
        "waypoints": [[0.0, 0.0]],
        "robot": {"preset": preset},
        "faults": faults,
        "noise": {"pose_std": [POSE_STD] * 3, "wheel_std": WHEEL_STD, "seed": int(seed)},
        "estimator": settings.model_dump(mode="json"),
        "plant": {"type": "kinematic", "mismatch": {
            "wheel_radius_pct": mismatch_pct[0], "body_radius_pct": mismatch_pct[1]}},
    }, "FDI benchmark mission")


def score(ctrl: ScriptedController, res: SimResult) -> DetectionScore:
    """The package's detection scorer on the run's decisions."""
    assert ctrl.detector is not None
    return score_detection(ctrl.detector.decisions, res.faults)


@dataclass
class RunResult:
    """One benchmark run (``fault`` None: fault-free)."""

    trajectory: str
    fault: dict[str, Any] | None
    seed: int
    steps: int
    decisions: list[dict[str, Any]]
    onset_wheel_speed: float | None = None
    delay_s: float | None = None
    wheel: int | None = None
    bound_s: float | None = None
    false_alarms: int = 0
    rest_steps: int = 0
    rest_undetermined: int = 0
    gamma_hat: float | None = None
    offset_hat: float | None = None
    speed_error: float | None = None
    step_us: float = 0.0


def run_once(
    preset: str,
    traj: Trajectory,
    duration: float,
    fault: Fault | None,
    seed: int,
    settings: DetectorSettings,
    dt: float = DT,
    bound: bool = True,
    mismatch_pct: tuple[float, float] = (0.0, 0.0),
) -> RunResult:
    """One mission of the robot ``preset`` on a scripted trajectory, its decisions scored
    against ``fault`` (``bound``: also the information bound, for a locked wheel)."""
    K = int(round(duration / dt))
    sc = fdi_scenario(K, fault, seed, settings, mismatch_pct, dt, preset)
    ctrl = ScriptedController(traj.for_robot(sc.robot_params()), name=traj.name)
    bound = bound and fault is not None and fault.kind is FaultKind.LOCKED
    res = _SIM.run(sc, controller=ctrl, bound=bound, stop_at_goal=False)
    det = ctrl.detector
    assert det is not None
    s = score(ctrl, res)
    omega = res.omega_cmd
    out = RunResult(
        trajectory=traj.name,
        fault=None if fault is None else {"wheel": fault.wheel, "time_s": fault.time,
                                          "kind": fault.kind.value, "value": fault.value,
                                          "gamma": fault.gamma},
        seed=seed,
        steps=res.n_steps,
        decisions=[d.to_dict() for d in det.decisions],
        false_alarms=s.false_alarms,
        rest_steps=ctrl.rest_steps,
        rest_undetermined=ctrl.rest_undetermined,
        step_us=float(np.mean(ctrl.step_s)) * 1e6 if ctrl.step_s else 0.0,
    )
    if fault is None:
        return out
    k_on = min(int(math.floor(fault.time / dt + 1e-9)), K - 1)
    out.onset_wheel_speed = float(abs(omega[k_on, fault.index]))
    out.bound_s = res.metrics.detection.bound_s
    if s.detected:
        out.delay_s = s.delay_s
        out.wheel = s.wheel
        if s.correct_wheel:
            o = det.output()
            j = fault.index
            out.gamma_hat = float(o.gamma_hat[j])
            out.offset_hat = float(o.offset_hat[j])
            w_end = omega[-1, j]
            out.speed_error = float(
                abs(o.gamma_hat[j] * w_end + o.offset_hat[j]
                    - (fault.effectiveness * w_end + fault.offset))
            )
    return out


# ------------------------------------------------------------------ model mismatch
def mismatch_sweep(
    settings: DetectorSettings,
    quick: bool,
    seed: int,
    rel_values: tuple[float, ...] = (0.0, 0.05, 0.15),
    mismatches_pct: tuple[tuple[float, float], ...] = ((1.0, 0.0), (3.0, 0.0), (3.0, -3.0)),
    preset: str = DEFAULT_PRESET,
) -> list[dict[str, Any]]:
    """False alarms and locked-wheel delays (each wheel of the robot ``preset`` in turn) when the
    plant's wheel radius and body radius are off from the detector's model by the given
    percentages, for several ``speed_error_rel``."""
    n = RobotParams.preset(preset).n_wheels
    names = ("line 45 deg 0.5 m/s", "line 100 deg 0.2 m/s", "rotate -1 rad/s", "figure-eight",
             "stop-and-go")
    trajs = {t.name: t for t in default_trajectories()}
    minutes = 1.0 if quick else 5.0
    rows = []
    for rel in rel_values:
        s = settings.model_copy(update={"speed_error_rel": rel})
        for mm in mismatches_pct:
            fa_runs, first_fa, delays, wrong = 0, [], [], 0
            for i, name in enumerate(names):
                tr = trajs[name]
                free = run_once(preset, tr, minutes * 60.0, None, _seed(seed, i, 1), s,
                                bound=False, mismatch_pct=mm)
                if free.decisions:
                    fa_runs += 1
                    first_fa.append(free.decisions[0]["time_s"])
                for w in range(1, n + 1):
                    f = Fault(wheel=w, time=20.0 + 0.037 * w)
                    r = run_once(preset, tr, 28.0, f, _seed(seed, i, 2, w), s, bound=False,
                                 mismatch_pct=mm)
                    if r.wheel == w and r.false_alarms == 0:
                        delays.append(r.delay_s)
                    elif (r.onset_wheel_speed or 0.0) >= TARGET_WHEEL_SPEED:
                        wrong += 1
            rows.append({
                "speed_error_rel": rel, "radius_pct": mm[0], "body_pct": mm[1],
                "fault_free_runs": len(names), "locked_runs": n * len(names),
                "run_minutes": minutes,
                "runs_with_false_alarm": fa_runs,
                "first_false_alarm_s": float(min(first_fa)) if first_fa else None,
                "locked_median_delay_s": (
                    float(np.median(np.asarray(delays, dtype=float))) if delays else None),
                "locked_missed_or_wrong": wrong,
            })
    return rows


def _seed(*entropy: int) -> int:
    """A run's noise seed from a tuple of integers."""
    return int(np.random.SeedSequence(list(entropy)).generate_state(1)[0])


# ------------------------------------------------------------------ design variants
def variant_comparison(
    quick: bool, seed: int, preset: str = DEFAULT_PRESET
) -> list[dict[str, Any]]:
    """The same locked-wheel runs and fault-free driving of the robot ``preset`` for a few
    design choices."""
    n = RobotParams.preset(preset).n_wheels
    moving = [t for t in default_trajectories() if t.name != "standing still"]
    variants = {
        "default: floor 1e-6, m = 1": DetectorSettings(),
        "confirm_samples m = 2": DetectorSettings(confirm_samples=2),
        "Markov switching 3e-6": DetectorSettings(probability_model="markov"),
        "fixed locked models (no gamma/offset)": DetectorSettings(
            estimate_gamma=False, estimate_offset=False),
        "no model-error allowance (speed_error_rel 0)": DetectorSettings(speed_error_rel=0.0),
    }
    n_runs = 12 if quick else 90
    free_min = 2.0 if quick else 7.5
    rng = np.random.default_rng([seed, 7])
    jobs = [(moving[i % len(moving)], 1 + i % n, float(rng.uniform(2, 40)),
             int(rng.integers(2**31))) for i in range(n_runs)]
    rows = []
    for name, s in variants.items():
        delays, n, ok = [], 0, 0
        for tr, w, on, sd in jobs:
            r = run_once(preset, tr, on + 8.0, Fault(wheel=w, time=on), sd, s, bound=False)
            if (r.onset_wheel_speed or 0.0) >= TARGET_WHEEL_SPEED:
                n += 1
                if r.wheel == w and r.false_alarms == 0:
                    ok += 1
                    delays.append(r.delay_s)
        fa = sum(
            run_once(preset, tr, free_min * 60.0, None, 500 + i, s, bound=False).false_alarms
            for i, tr in enumerate(moving[:8])
        )
        rows.append({"variant": name, "target_runs": n, "correct": ok,
                     "delay_s": _stats([d for d in delays if d is not None]),
                     "fault_free_hours": 8 * free_min / 60.0, "false_alarms": fa})
    return rows


# ------------------------------------------------------------------ the benchmark
def _stats(v: list[float]) -> dict[str, float | None]:
    if not v:
        return {"n": 0, "median": None, "p95": None, "max": None}
    a = np.asarray(v, dtype=float)
    return {"n": int(a.size), "median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max())}


def time_bank_update(
    settings: DetectorSettings, steps: int, preset: str = DEFAULT_PRESET
) -> dict[str, Any]:
    """Wall time of one :meth:`FaultDetector.step` (healthy + one hypothesis per wheel) of the
    robot ``preset`` on a fault-free figure-eight of ``steps`` periods; ``filters`` is the
    number of EKFs in the bank (the hypotheses and the watch filters)."""
    sc = fdi_scenario(steps, None, 0, settings, preset=preset)
    ctrl = ScriptedController(figure_eight().for_robot(sc.robot_params()))
    _SIM.run(sc, controller=ctrl, stop_at_goal=False)
    assert ctrl.detector is not None
    per = np.asarray(ctrl.step_s)
    return {
        "preset": preset,
        "hypotheses": len(ctrl.hypotheses),
        # no public attribute counts the bank's filters
        "filters": int(ctrl.detector._bank.B),
        "steps": int(per.size),
        "step_median_us": float(np.median(per) * 1e6),
        "step_p95_us": float(np.percentile(per, 95) * 1e6),
    }


def run_fdi_benchmark(
    quick: bool = False,
    seed: int = 0,
    settings: DetectorSettings | None = None,
    out: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    preset: str = DEFAULT_PRESET,
) -> dict[str, Any]:
    """Run the benchmark and return (and optionally write as JSON) its figures.

    Parameters
    ----------
    quick : bool
        A smoke test (a few runs, minutes of fault-free driving) instead of the full benchmark
        (>= 240 locked-wheel runs, 120 stuck/partial runs, > 10 h fault-free).
    seed : int
        Root seed; run ``i`` uses ``SeedSequence(seed).spawn``-derived seeds recorded in the runs.
    settings : DetectorSettings, optional
        Detector settings (defaults if omitted).
    out : path, optional
        JSON file to write.
    progress : callable, optional
        Called with a line of progress text.
    preset : str
        The robot (:data:`omnifault.model.PRESETS`); faults cycle over its wheels.
    """
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}; got {preset!r}")
    settings = settings or DetectorSettings()
    params = RobotParams.preset(preset)
    n = params.n_wheels
    dt = DT
    say = progress or (lambda _msg: None)
    trajs = default_trajectories()
    moving = [tr for tr in trajs if tr.name != "standing still"]
    still = [tr for tr in trajs if tr.name == "standing still"]
    n_locked = 24 if quick else 240
    n_other = 6 if quick else 60
    free_minutes = 3.0 if quick else 36.0
    n_pairs = 4 if quick else 30
    root = np.random.SeedSequence(seed)
    streams = root.spawn(6)
    wall0 = time.perf_counter()

    def seeds(ss: np.random.SeedSequence, k: int) -> list[int]:
        return [int(c.generate_state(1)[0]) for c in ss.spawn(k)]

    # locked wheel, each wheel, onset uniform in 2-40 s
    say(f"locked-wheel runs: {n_locked}")
    rng = np.random.default_rng(streams[0])
    locked: list[RunResult] = []
    pool = moving + still
    for i, sd in enumerate(seeds(streams[1], n_locked)):
        traj = pool[(i // n) % len(pool)]  # each trajectory with every wheel in turn
        wheel = 1 + i % n
        onset = float(rng.uniform(2.0, 40.0))
        f = Fault(wheel=wheel, time=onset, kind=FaultKind.LOCKED)
        locked.append(run_once(preset, traj, onset + 10.0, f, sd, settings, dt))
    # stuck and partial wheels
    say(f"stuck/partial runs: {2 * n_other}")
    other: list[RunResult] = []
    for i, sd in enumerate(seeds(streams[2], 2 * n_other)):
        traj = moving[i % len(moving)]
        wheel = 1 + i % n
        onset = float(rng.uniform(2.0, 40.0))
        if i < n_other:
            v = float(rng.uniform(1.5, 6.0) * rng.choice([-1.0, 1.0]))
            f = Fault(wheel=wheel, time=onset, kind=FaultKind.STUCK, value=v)
        else:
            f = Fault(wheel=wheel, time=onset, kind=FaultKind.PARTIAL,
                      gamma=float(rng.uniform(0.2, 0.8)))
        other.append(run_once(preset, traj, onset + 15.0, f, sd, settings, dt, bound=False))
    # same fault at 2 s and at 40 s on constant commands
    say(f"onset 2 s vs 40 s pairs: {n_pairs}")
    const = [tr for tr in moving if tr.name.startswith(("line", "rotate"))]
    pairs: list[tuple[RunResult, RunResult]] = []
    for i, sd in enumerate(seeds(streams[3], n_pairs)):
        traj = const[i % len(const)]
        w0 = traj.commands(params, np.zeros(1, dtype=float))[0]
        # the fastest wheel, or the second fastest (of three: the middle one; of four it is
        # not a wheel that the line leaves standing)
        wheel = int(np.argmax(np.abs(w0))) + 1 if i % 2 else int(np.argsort(np.abs(w0))[-2]) + 1
        frac = float(rng.uniform(0.0, dt))
        a = run_once(preset, traj, 12.0, Fault(wheel=wheel, time=2.0 + frac), sd, settings, dt)
        b = run_once(preset, traj, 50.0, Fault(wheel=wheel, time=40.0 + frac), sd + 1, settings,
                     dt)
        pairs.append((a, b))
    # the paper's plain product (no floor, fixed locked models) on the same pairs
    plain = DetectorSettings(probability_floor=0.0, estimate_gamma=False, estimate_offset=False,
                             freeze_kl=0.0)
    plain_pairs: list[tuple[RunResult, RunResult]] = []
    for (a, b) in pairs[: max(4, n_pairs // 3)]:
        traj = next(tr for tr in trajs if tr.name == a.trajectory)
        fa, fb = a.fault, b.fault
        assert fa is not None and fb is not None
        ra = run_once(preset, traj, 12.0, Fault(wheel=fa["wheel"], time=fa["time_s"]), a.seed,
                      plain, dt, bound=False)
        rb = run_once(preset, traj, 50.0, Fault(wheel=fb["wheel"], time=fb["time_s"]), b.seed,
                      plain, dt, bound=False)
        plain_pairs.append((ra, rb))
    # fault-free driving
    free: list[RunResult] = []
    say(f"fault-free: {len(trajs)} x {free_minutes:g} min")
    for tr, sd in zip(trajs, seeds(streams[4], len(trajs)), strict=True):
        free.append(run_once(preset, tr, free_minutes * 60.0, None, sd, settings, dt))
    say("design variants")
    variants = variant_comparison(quick, seed, preset)
    say("model mismatch sweep (not a target)")
    sweep = mismatch_sweep(settings, quick, seed, preset=preset)
    say("bank update cost")
    cost = time_bank_update(settings, 2000 if quick else 20000, preset)
    wall = time.perf_counter() - wall0
    report = {"preset": preset, "n_wheels": n}
    report.update(summarise(locked, other, pairs, plain_pairs, free, cost, dt, n))
    report["mismatch"] = sweep
    report["variants"] = variants
    report["settings"] = settings.model_dump()
    report["seed"] = seed
    report["quick"] = quick
    report["wall_time_s"] = wall
    report["runs"] = {
        "locked": [r.__dict__ for r in locked],
        "stuck_partial": [r.__dict__ for r in other],
        "pairs": [[a.__dict__, b.__dict__] for a, b in pairs],
        "fault_free": [{k: v for k, v in r.__dict__.items()} for r in free],
    }
    if out is not None:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report, indent=1, default=float))
    return report


def summarise(
    locked: list[RunResult],
    other: list[RunResult],
    pairs: list[tuple[RunResult, RunResult]],
    plain_pairs: list[tuple[RunResult, RunResult]],
    free: list[RunResult],
    cost: dict[str, Any],
    dt: float,
    n_wheels: int = 3,
) -> dict[str, Any]:
    """Figures and target checks from the runs of a robot with ``n_wheels`` wheels."""

    def fw(r: RunResult) -> Any:
        assert r.fault is not None
        return r.fault

    def target_set(r: RunResult) -> bool:
        return r.onset_wheel_speed is not None and r.onset_wheel_speed >= TARGET_WHEEL_SPEED

    tgt = [r for r in locked if target_set(r)]
    moving_slow = [r for r in locked if not target_set(r) and (r.onset_wheel_speed or 0) > 0]
    delays = [r.delay_s for r in tgt if r.delay_s is not None and r.wheel == fw(r)["wheel"]]
    ratios = [
        r.delay_s / r.bound_s
        for r in tgt
        if r.delay_s is not None and r.bound_s and r.wheel == fw(r)["wheel"]
    ]
    bounds = [r.bound_s for r in tgt if r.bound_s is not None]
    conf = np.zeros((n_wheels, n_wheels + 1), dtype=int)  # true x decided wheel (0 = none)
    for r in locked:
        conf[int(fw(r)["wheel"]) - 1, int(r.wheel or 0)] += 1
    detected = [r for r in locked if r.wheel is not None]
    correct = [r for r in detected if r.wheel == fw(r)["wheel"]]
    missed_moving = [r for r in tgt if r.wheel is None]
    missed_slow = [r for r in moving_slow if r.wheel is None]
    free_hours = sum(r.steps for r in free) * dt / 3600.0
    fa_free = sum(r.false_alarms for r in free)
    fa_before_onset = sum(r.false_alarms for r in locked + other)

    hours_before_onset = sum(fw(r)["time_s"] for r in locked + other) / 3600.0
    rest_steps = sum(r.rest_steps for r in free)
    rest_und = sum(r.rest_undetermined for r in free)
    still_fa = sum(r.false_alarms for r in free if r.trajectory == "standing still")
    d2 = [a.delay_s for a, _ in pairs if a.delay_s is not None]
    d40 = [b.delay_s for _, b in pairs if b.delay_s is not None]
    p2 = [a.delay_s for a, _ in plain_pairs]
    p40 = [b.delay_s for _, b in plain_pairs]

    def kind_stats(kind: str) -> dict[str, Any]:
        rs = [r for r in other if fw(r)["kind"] == kind]
        ok = [r for r in rs if r.wheel == fw(r)["wheel"]]
        out: dict[str, Any] = {
            "runs": len(rs),
            "isolated_correctly": len(ok),
            "wrong_wheel": sum(
                1 for r in rs if r.wheel is not None and r.wheel != fw(r)["wheel"]
            ),
            "missed": sum(1 for r in rs if r.wheel is None),
            "delay_s": _stats([r.delay_s for r in ok if r.delay_s is not None]),
            "speed_error_rad_s": _stats([r.speed_error for r in ok if r.speed_error is not None]),
        }
        if kind == "partial":
            exc = [r for r in ok if r.trajectory in ("figure-eight", "stop-and-go")
                   or r.trajectory.startswith("arc")]
            out["gamma_error_exciting"] = _stats(
                [abs(r.gamma_hat - fw(r)["gamma"]) for r in exc if r.gamma_hat is not None])
        else:
            out["offset_error_rad_s"] = _stats(
                [abs(r.offset_hat - fw(r)["value"]) for r in ok if r.offset_hat is not None])
        return out

    dstat = _stats(delays)
    med = dstat["median"]
    same = (
        abs(np.median(d40) - np.median(d2)) / np.median(d2) if d2 and d40 and np.median(d2) > 0
        else None
    )
    ratio_med = float(np.median(ratios)) if ratios else None
    iso = len(correct) / len(detected) if detected else None
    targets = {
        "delay_median_le_0.3s": med is not None and med <= 0.3 + 1e-9,
        "delay_p95_le_1.0s": dstat["p95"] is not None and dstat["p95"] <= 1.0 + 1e-9,
        "onset_2s_vs_40s_within_20pct": same is not None and same <= 0.2,
        "median_delay_le_2x_bound": ratio_med is not None and ratio_med <= 2.0,
        "isolation_ge_99pct": iso is not None and iso >= 0.99,
        "zero_missed_while_moving": len(missed_moving) == 0,
        "zero_false_alarms_fault_free": fa_free == 0 and free_hours >= 10.0,
        "zero_false_alarms_at_rest": still_fa == 0,
        "bank_update_le_0.2ms": cost["step_median_us"] <= 200.0,
    }
    return {
        "locked": {
            "runs": len(locked),
            "target_set_runs": len(tgt),
            "target_wheel_speed_rad_s": TARGET_WHEEL_SPEED,
            "delay_s": dstat,
            "delay_samples": _stats([d / dt for d in delays]),
            "bound_s": _stats(bounds),
            "delay_over_bound": _stats(ratios),
            "confusion_true_x_decided": conf.tolist(),
            "isolation_rate": iso,
            "missed_target_set": len(missed_moving),
            "missed_slow_wheel": len(missed_slow),
            "slow_wheel_runs": len(moving_slow),
            "missed_at_rest": sum(
                1 for r in locked if r.onset_wheel_speed == 0 and r.wheel is None
            ),
            "at_rest_runs": sum(1 for r in locked if r.onset_wheel_speed == 0),
            "all_detected_delay_s": _stats([r.delay_s for r in correct if r.delay_s is not None]),
        },
        "onset_2s_vs_40s": {
            "pairs": len(pairs),
            "median_delay_2s": float(np.median(d2)) if d2 else None,
            "median_delay_40s": float(np.median(d40)) if d40 else None,
            "relative_difference": same,
            "plain_product_median_delay_2s": _nanmedian(p2),
            "plain_product_median_delay_40s": _nanmedian(p40),
            "plain_product_missed_2s": sum(1 for d in p2 if d is None),
            "plain_product_missed_40s": sum(1 for d in p40 if d is None),
        },
        "stuck": kind_stats("stuck"),
        "partial": kind_stats("partial"),
        "fault_free": {
            "hours": free_hours,
            "false_alarms": fa_free,
            "false_alarms_per_hour": fa_free / free_hours if free_hours else None,
            "false_alarms_before_onset_in_faulty_runs": fa_before_onset,
            "hours_before_onset_in_faulty_runs": hours_before_onset,
            "standing_still_false_alarms": still_fa,
            "rest_steps": rest_steps,
            "rest_undetermined_fraction": rest_und / rest_steps if rest_steps else None,
        },
        "bank_update": cost,
        "targets": targets,
    }


def _nanmedian(v: list[float | None]) -> float | None:
    a = [x for x in v if x is not None]
    return float(np.median(a)) if a else None


def format_report(rep: dict[str, Any]) -> str:
    """The benchmark table as text."""
    L = rep["locked"]
    lines = []

    def row(name: str, value: str, target: str = "", ok: bool | None = None) -> None:
        mark = "" if ok is None else ("ok" if ok else "NOT MET")
        lines.append(f"{name:<44} {value:<28} {target:<14} {mark}")

    def f(x: float | None, fmt: str = "{:.3f}") -> str:
        return "-" if x is None else fmt.format(x)

    T = rep["targets"]
    B = rep["bank_update"]
    if "preset" in rep:
        lines.append(
            f"robot {rep['preset']} ({rep['n_wheels']} wheels); bank: {B['hypotheses']} "
            f"hypotheses, {B['filters']} filters, update median {B['step_median_us']:.1f} us"
        )
    lines.append(f"{'figure':<44} {'value':<28} {'target':<14} status")
    lines.append("-" * 96)
    d, ds = L["delay_s"], L["delay_samples"]
    row(f"locked runs (target set: |w_j| >= {L['target_wheel_speed_rad_s']:g} rad/s)",
        f"{L['runs']} ({L['target_set_runs']})")
    row("delay median [s] / [samples]", f"{f(d['median'])} / {f(ds['median'], '{:.2f}')}",
        "<= 0.3 s", T["delay_median_le_0.3s"])
    row("delay p95 [s] / [samples]", f"{f(d['p95'])} / {f(ds['p95'], '{:.2f}')}", "<= 1.0 s",
        T["delay_p95_le_1.0s"])
    row("delay max [s]", f(d["max"]))
    row("information bound median [s]", f(L["bound_s"]["median"]))
    row("delay / bound median (p95)",
        f"{f(L['delay_over_bound']['median'], '{:.2f}')} "
        f"({f(L['delay_over_bound']['p95'], '{:.2f}')})", "<= 2", T["median_delay_le_2x_bound"])
    P = rep["onset_2s_vs_40s"]
    row("median delay onset 2 s / 40 s [s]",
        f"{f(P['median_delay_2s'])} / {f(P['median_delay_40s'])}", "within 20 %",
        T["onset_2s_vs_40s_within_20pct"])
    row("  plain product (paper) 2 s / 40 s [s]",
        f"{f(P['plain_product_median_delay_2s'])} / {f(P['plain_product_median_delay_40s'])}")
    row("  plain product missed 2 s / 40 s",
        f"{P['plain_product_missed_2s']} / {P['plain_product_missed_40s']} of "
        f"{min(P['pairs'], max(4, P['pairs'] // 3))}")
    row("isolation (correct / detected)", f(L["isolation_rate"], "{:.2%}"), ">= 99 %",
        T["isolation_ge_99pct"])
    row("missed while moving (target set)", str(L["missed_target_set"]), "0",
        T["zero_missed_while_moving"])
    row("missed, wheel slower at onset", f"{L['missed_slow_wheel']} of {L['slow_wheel_runs']}")
    row("at rest at onset: not detected within 10 s",
        f"{L['missed_at_rest']} of {L['at_rest_runs']}")
    n = len(L["confusion_true_x_decided"])
    lines.append(f"confusion (rows true wheel 1-{n}; cols none, "
                 + ", ".join(str(w) for w in range(1, n + 1)) + "): "
                 + " ".join(str(r) for r in L["confusion_true_x_decided"]))
    Fr = rep["fault_free"]
    row("fault-free hours", f(Fr["hours"], "{:.2f}"), ">= 10")
    row("false alarms (per hour)",
        f"{Fr['false_alarms']} ({f(Fr['false_alarms_per_hour'], '{:.3f}')})", "0",
        T["zero_false_alarms_fault_free"])
    row("false alarms before onset in faulty runs",
        f"{Fr['false_alarms_before_onset_in_faulty_runs']} in "
        f"{Fr['hours_before_onset_in_faulty_runs']:.2f} h")
    row("false alarms standing still", str(Fr["standing_still_false_alarms"]), "0",
        T["zero_false_alarms_at_rest"])
    row("undetermined time at rest", f(Fr["rest_undetermined_fraction"], "{:.1%}"))
    for kind in ("stuck", "partial"):
        K = rep[kind]
        row(f"{kind}: isolated / wrong / missed",
            f"{K['isolated_correctly']} / {K['wrong_wheel']} / {K['missed']} of {K['runs']}")
        row(f"{kind}: delay median (p95) [s]",
            f"{f(K['delay_s']['median'])} ({f(K['delay_s']['p95'])})")
        row(f"{kind}: wheel-speed error at end median [rad/s]",
            f(K["speed_error_rad_s"]["median"]))
        if kind == "partial":
            row("partial: |gamma error| median, exciting", f(K["gamma_error_exciting"]["median"]))
        else:
            row("stuck: |offset error| median [rad/s]", f(K["offset_error_rad_s"]["median"]))
    row(f"bank update, {B['hypotheses']} hypotheses: median (p95) [us]",
        f"{B['step_median_us']:.1f} ({B['step_p95_us']:.1f})", "<= 200 us",
        T["bank_update_le_0.2ms"])
    row("wall time [s]", f"{rep['wall_time_s']:.1f}")
    if rep.get("variants"):
        lines.append("")
        lines.append("design variants (same locked runs, target set; fault-free driving):")
        for v in rep["variants"]:
            d = v["delay_s"]
            lines.append(
                f"  {v['variant']:<46} correct {v['correct']}/{v['target_runs']}, delay median "
                f"{f(d['median'])} p95 {f(d['p95'])} s, false alarms {v['false_alarms']} in "
                f"{v['fault_free_hours']:.1f} h"
            )
    if rep.get("mismatch"):
        lines.append("")
        m0 = rep["mismatch"][0]
        lines.append(
            f"model mismatch (plant r, L off; not a target): fault-free runs of "
            f"{m0['run_minutes']:g} min with a false alarm, locked-wheel median delay, "
            f"missed or wrong wheel (of {m0.get('locked_runs', 15)})"
        )
        for m in rep["mismatch"]:
            lines.append(
                f"  speed_error_rel {m['speed_error_rel']:<5g} r {m['radius_pct']:+.0f} % "
                f"L {m['body_pct']:+.0f} %: false alarm in {m['runs_with_false_alarm']} of "
                f"{m['fault_free_runs']} runs (first at {f(m['first_false_alarm_s'], '{:.0f}')} s)"
                f", delay {f(m['locked_median_delay_s'])} s, missed/wrong "
                f"{m['locked_missed_or_wrong']}"
            )
    return "\n".join(lines)


def default_out(preset: str) -> str:
    """The JSON file of a preset's run: omni3 keeps the historical name."""
    if preset == DEFAULT_PRESET:
        return "benchmarks/results/fdi.json"
    return f"benchmarks/results/fdi-{preset}.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke test: a few runs only")
    ap.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    ap.add_argument("--preset", default=DEFAULT_PRESET, choices=list(PRESETS),
                    help=f"robot geometry (default {DEFAULT_PRESET})")
    ap.add_argument("--out", default=None,
                    help="JSON output file (default benchmarks/results/fdi.json for omni3, "
                         "benchmarks/results/fdi-PRESET.json otherwise)")
    args = ap.parse_args(argv)
    if args.seed < 0:
        ap.error(f"--seed must be >= 0, got {args.seed}")
    if args.out is None:
        args.out = default_out(args.preset)
    rep = run_fdi_benchmark(quick=args.quick, seed=args.seed, out=args.out,
                            progress=lambda m: print(m, file=sys.stderr, flush=True),
                            preset=args.preset)
    print(format_report(rep))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
