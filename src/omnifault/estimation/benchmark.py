"""Fault detection benchmark: scripted wheel-speed trajectories, locked/stuck/partial faults.

:func:`run_fdi_benchmark` is what ``omnifault bench fdi`` and ``benchmarks/fdi.py`` call. The
plant is the exact discretisation (:func:`omnifault.model.step_exact`, the interval containing
the onset split at the onset) with the true fault and wheel-speed noise (none on a wheel whose
speed is set by the fault, as in :mod:`omnifault.sim`); the sensor adds Gaussian pose noise and
reports the heading wrapped to (-pi, pi]. Every run is reproducible from its seed.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation.detector import FaultDetector
from omnifault.estimation.scoring import score_detection
from omnifault.estimation.settings import DetectorSettings
from omnifault.model import (
    Fault,
    FaultKind,
    RobotParams,
    body_twist,
    inverse_kinematics,
    se2_exp,
    wrap_angle,
)

FloatArray = NDArray[np.float64]

#: Commanded speed of the failed wheel at onset above which the delay targets apply [rad/s].
TARGET_WHEEL_SPEED = 2.0


# ------------------------------------------------------------------ trajectories
@dataclass(frozen=True)
class Trajectory:
    """A scripted command: ``commands(params, t)`` -> wheel speeds ``(K, n)`` [rad/s]."""

    name: str
    qdot: Callable[[FloatArray], tuple[FloatArray, FloatArray]]

    def commands(self, params: RobotParams, t: FloatArray) -> FloatArray:
        phi, qd = self.qdot(t)
        w = inverse_kinematics(params, phi, qd)
        return np.asarray(w, dtype=float).T.reshape(t.size, params.n_wheels)


def _straight(heading_deg: float, speed: float) -> Trajectory:
    h = math.radians(heading_deg)

    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        z = np.zeros_like(t)
        return z, np.vstack([speed * math.cos(h) + z, speed * math.sin(h) + z, z])

    return Trajectory(f"line {heading_deg:g} deg {speed:g} m/s", f)


def _rotation(rate: float) -> Trajectory:
    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        z = np.zeros_like(t)
        return rate * t, np.vstack([z, z, rate + z])

    return Trajectory(f"rotate {rate:g} rad/s", f)


def _arc(speed: float, rate: float) -> Trajectory:
    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        phi = rate * t
        return phi, np.vstack([speed * np.cos(phi), speed * np.sin(phi), rate + 0 * t])

    return Trajectory(f"arc {speed:g} m/s {rate:g} rad/s", f)


def _figure_eight(amplitude: float = 1.2, period: float = 16.0) -> Trajectory:
    om = 2 * math.pi / period

    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        phi = 0.4 * np.sin(om * t)
        qd = np.vstack([
            amplitude * om * np.cos(om * t),
            amplitude * om * np.cos(2 * om * t),
            0.4 * om * np.cos(om * t),
        ])
        return phi, qd

    return Trajectory("figure-eight", f)


def _stop_and_go(speed: float = 0.4, heading_deg: float = 30.0, go: float = 4.0,
                 stop: float = 3.0) -> Trajectory:
    h = math.radians(heading_deg)

    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        moving = (np.mod(t, go + stop) < go).astype(float)
        z = np.zeros_like(t)
        return z, np.vstack([speed * math.cos(h) * moving, speed * math.sin(h) * moving, z])

    return Trajectory("stop-and-go", f)


def _still() -> Trajectory:
    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        z = np.zeros_like(t)
        return z, np.vstack([z, z, z])

    return Trajectory("standing still", f)


def default_trajectories() -> list[Trajectory]:
    """Straight lines (6 headings x 2 speeds), rotations, an arc, figure-eight, stop-and-go,
    standing still."""
    out = [_straight(h, v) for v in (0.2, 0.5) for h in (0, 45, 100, 160, 225, 300)]
    out += [_rotation(0.6), _rotation(-1.0), _arc(0.3, 0.3), _figure_eight(), _stop_and_go(),
            _still()]
    return out


# ------------------------------------------------------------------ plant and sensor
def simulate(
    params: RobotParams,
    omega: FloatArray,
    dt: float,
    fault: Fault | None,
    rng: np.random.Generator,
    pose_std: FloatArray,
    wheel_std: float,
    q0: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """True poses ``q (K+1, 3)`` and measurements ``z (K+1, 3)`` for commands ``omega (K, n)``.

    Command ``k`` is held over ``[k dt, (k+1) dt)``; the fault acts from ``fault.time`` on (the
    interval containing it is split). Vectorised: the body twist of each interval does not
    depend on the pose, so the headings are a cumulative sum and each interval's displacement is
    one SE(2) exponential from its start heading.
    """
    K, n = omega.shape
    q0 = np.zeros(3) if q0 is None else q0
    t0 = np.arange(K) * dt
    g = np.ones((K, n))
    o = np.zeros((K, n))
    k_on = -1
    if fault is not None:
        j = fault.index
        on = t0 >= fault.time - 1e-12
        g[on, j] = fault.effectiveness
        o[on, j] = fault.offset
        inside = np.flatnonzero((t0 < fault.time - 1e-12) & (t0 + dt > fault.time + 1e-12))
        k_on = int(inside[0]) if inside.size else -1
    noise = rng.normal(0.0, wheel_std, (K, n))
    a = g * omega + o + noise * (g > 0)
    xi = np.asarray(body_twist(params, a.T), dtype=float)  # (3, K)
    dphi = xi[2] * dt
    if k_on >= 0:
        lead = fault.time - t0[k_on]  # type: ignore[union-attr]
        gj, oj = np.ones(n), np.zeros(n)
        gj[fault.index] = fault.effectiveness  # type: ignore[union-attr]
        oj[fault.index] = fault.offset  # type: ignore[union-attr]
        a_post = gj * omega[k_on] + oj + noise[k_on] * (gj > 0)
        xi_pre = xi[:, k_on].copy()
        xi_post = np.asarray(body_twist(params, a_post), dtype=float)
        dphi[k_on] = xi_pre[2] * lead + xi_post[2] * (dt - lead)
    phi = q0[2] + np.concatenate([[0.0], np.cumsum(dphi)])
    zeros = np.zeros(K)
    inc = np.asarray(se2_exp(np.vstack([zeros, zeros, phi[:-1]]), xi, dt), dtype=float)
    if k_on >= 0:
        mid = se2_exp(np.array([0.0, 0.0, phi[k_on]]), xi_pre, lead)
        end = se2_exp(mid, xi_post, dt - lead)
        inc[:2, k_on] = end[:2]
    q = np.zeros((K + 1, 3))
    q[0] = q0
    q[1:, 0] = q0[0] + np.cumsum(inc[0])
    q[1:, 1] = q0[1] + np.cumsum(inc[1])
    q[:, 2] = phi
    z = q + rng.normal(0.0, 1.0, (K + 1, 3)) * pose_std
    z[:, 2] = wrap_angle(z[:, 2])
    return q, z


# ------------------------------------------------------------------ one run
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
    params: RobotParams,
    traj: Trajectory,
    duration: float,
    fault: Fault | None,
    seed: int,
    settings: DetectorSettings,
    dt: float = 0.1,
    pose_std: tuple[float, float, float] = (0.01, 0.01, 0.01),
    wheel_std: float = 0.05,
    bound: bool = True,
) -> RunResult:
    """One detector run on a scripted trajectory; decisions scored against ``fault``."""
    rng = np.random.default_rng(seed)
    K = int(round(duration / dt))
    t = np.arange(K, dtype=float) * dt
    omega = traj.commands(params, t)
    ps = np.asarray(pose_std, dtype=float)
    _, z = simulate(params, omega, dt, fault, rng, ps, wheel_std)
    det = FaultDetector(params, dt, settings, pose_std=pose_std, wheel_std=wheel_std)
    det.reset(z[0])
    rest = np.all(np.abs(omega) < 1e-9, axis=1)
    rest_und = 0
    t_start = time.perf_counter()
    step = det.step
    for k in range(K):
        out = step(omega[k], z[k + 1])
        if rest[k] and out.status == "undetermined":
            rest_und += 1
    elapsed = time.perf_counter() - t_start
    res = RunResult(
        trajectory=traj.name,
        fault=None if fault is None else {"wheel": fault.wheel, "time_s": fault.time,
                                          "kind": fault.kind.value, "value": fault.value,
                                          "gamma": fault.gamma},
        seed=seed,
        steps=K,
        decisions=[d.to_dict() for d in det.decisions],
        rest_steps=int(rest.sum()),
        rest_undetermined=rest_und,
        step_us=elapsed / max(K, 1) * 1e6,
    )
    sc = score_detection(det.decisions, [] if fault is None else [fault])
    res.false_alarms = sc.false_alarms
    if fault is None:
        return res
    k_on = min(int(math.floor(fault.time / dt + 1e-9)), K - 1)
    res.onset_wheel_speed = float(abs(omega[k_on, fault.index]))
    if sc.detected:
        res.delay_s = sc.delay_s
        res.wheel = sc.wheel
        if sc.correct_wheel:
            o = det.output()
            j = fault.index
            res.gamma_hat = float(o.gamma_hat[j])
            res.offset_hat = float(o.offset_hat[j])
            w_end = omega[-1, j]
            res.speed_error = float(
                abs(o.gamma_hat[j] * w_end + o.offset_hat[j]
                    - (fault.effectiveness * w_end + fault.offset))
            )
    if bound and fault.kind is FaultKind.LOCKED:
        res.bound_s = det.information_bound_s(fault.wheel, fault.time)
    return res


# ------------------------------------------------------------------ model mismatch
def mismatch_sweep(
    settings: DetectorSettings,
    quick: bool,
    seed: int,
    rel_values: tuple[float, ...] = (0.0, 0.05, 0.15),
    mismatches_pct: tuple[tuple[float, float], ...] = ((1.0, 0.0), (3.0, 0.0), (3.0, -3.0)),
) -> list[dict[str, Any]]:
    """False alarms and locked-wheel delays when the plant's wheel radius and body radius are off
    from the detector's model by the given percentages, for several ``speed_error_rel``."""
    params = RobotParams()
    dt = 0.1
    names = ("line 45 deg 0.5 m/s", "line 100 deg 0.2 m/s", "rotate -1 rad/s", "figure-eight",
             "stop-and-go")
    trajs = {t.name: t for t in default_trajectories()}
    minutes = 1.0 if quick else 5.0
    rows = []
    for rel in rel_values:
        s = settings.model_copy(update={"speed_error_rel": rel})
        for r_pct, l_pct in mismatches_pct:
            plant = params.scaled(radius_factor=1 + r_pct / 100, body_factor=1 + l_pct / 100)
            fa_runs, first_fa, delays, wrong = 0, [], [], 0
            for i, name in enumerate(names):
                tr = trajs[name]
                K = int(minutes * 600)
                om = tr.commands(params, np.arange(K, dtype=float) * dt)
                rng = np.random.default_rng([seed, i, 1])
                _, z = simulate(plant, om, dt, None, rng, np.full(3, 0.01), 0.05)
                det = FaultDetector(params, dt, s)
                det.reset(z[0])
                for k in range(K):
                    det.step(om[k], z[k + 1])
                sc = score_detection(det.decisions, [])
                if sc.first_false_alarm_s is not None:
                    fa_runs += 1
                    first_fa.append(sc.first_false_alarm_s)
                for w in (1, 2, 3):
                    f = Fault(wheel=w, time=20.0 + 0.037 * w)
                    Kf = 280
                    rng = np.random.default_rng([seed, i, 2, w])
                    _, z = simulate(plant, om[:Kf], dt, f, rng, np.full(3, 0.01), 0.05)
                    det = FaultDetector(params, dt, s)
                    det.reset(z[0])
                    for k in range(Kf):
                        det.step(om[k], z[k + 1])
                    sc = score_detection(det.decisions, [f])
                    if sc.correct_wheel and sc.false_alarms == 0 and sc.delay_s is not None:
                        delays.append(sc.delay_s)
                    elif abs(om[200, w - 1]) >= TARGET_WHEEL_SPEED:
                        wrong += 1
            rows.append({
                "speed_error_rel": rel, "radius_pct": r_pct, "body_pct": l_pct,
                "fault_free_runs": len(names), "run_minutes": minutes,
                "runs_with_false_alarm": fa_runs,
                "first_false_alarm_s": float(min(first_fa)) if first_fa else None,
                "locked_median_delay_s": float(np.median(delays)) if delays else None,
                "locked_missed_or_wrong": wrong,
            })
    return rows


# ------------------------------------------------------------------ design variants
def variant_comparison(quick: bool, seed: int) -> list[dict[str, Any]]:
    """The same locked-wheel runs and fault-free driving for a few design choices."""
    params = RobotParams()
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
    jobs = [(moving[i % len(moving)], 1 + i % 3, float(rng.uniform(2, 40)),
             int(rng.integers(2**31))) for i in range(n_runs)]
    rows = []
    for name, s in variants.items():
        delays, n, ok = [], 0, 0
        for tr, w, on, sd in jobs:
            r = run_once(params, tr, on + 8.0, Fault(wheel=w, time=on), sd, s, bound=False)
            if (r.onset_wheel_speed or 0.0) >= TARGET_WHEEL_SPEED:
                n += 1
                if r.wheel == w and r.false_alarms == 0:
                    ok += 1
                    delays.append(r.delay_s)
        fa = sum(
            run_once(params, tr, free_min * 60.0, None, 500 + i, s, bound=False).false_alarms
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


def _time_bank_update(
    params: RobotParams, settings: DetectorSettings, steps: int
) -> dict[str, Any]:
    """Cost of one detector step (4 hypotheses) and of the compiled bank function alone."""
    rng = np.random.default_rng(0)
    traj = _figure_eight()
    t = np.arange(steps, dtype=float) * 0.1
    omega = traj.commands(params, t)
    _, z = simulate(params, omega, 0.1, None, rng, np.full(3, 0.01), 0.05)
    det = FaultDetector(params, 0.1, settings)
    det.reset(z[0])
    per = np.empty(steps)
    clock = time.perf_counter
    for k in range(steps):
        t0 = clock()
        det.step(omega[k], z[k + 1])
        per[k] = clock() - t0
    ev = det._bank.evaluate
    t0 = clock()
    for _ in range(steps):
        ev()
    f_us = (clock() - t0) / steps * 1e6
    return {
        "hypotheses": det.H,
        "step_median_us": float(np.median(per) * 1e6),
        "step_p95_us": float(np.percentile(per, 95) * 1e6),
        "compiled_bank_function_us": f_us,
    }


def run_fdi_benchmark(
    quick: bool = False,
    seed: int = 0,
    settings: DetectorSettings | None = None,
    out: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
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
    """
    settings = settings or DetectorSettings()
    params = RobotParams()
    dt = 0.1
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
        traj = pool[(i // 3) % len(pool)]
        wheel = 1 + i % 3
        onset = float(rng.uniform(2.0, 40.0))
        f = Fault(wheel=wheel, time=onset, kind=FaultKind.LOCKED)
        locked.append(run_once(params, traj, onset + 10.0, f, sd, settings, dt))
    # stuck and partial wheels
    say(f"stuck/partial runs: {2 * n_other}")
    other: list[RunResult] = []
    for i, sd in enumerate(seeds(streams[2], 2 * n_other)):
        traj = moving[i % len(moving)]
        wheel = 1 + i % 3
        onset = float(rng.uniform(2.0, 40.0))
        if i < n_other:
            v = float(rng.uniform(1.5, 6.0) * rng.choice([-1.0, 1.0]))
            f = Fault(wheel=wheel, time=onset, kind=FaultKind.STUCK, value=v)
        else:
            f = Fault(wheel=wheel, time=onset, kind=FaultKind.PARTIAL,
                      gamma=float(rng.uniform(0.2, 0.8)))
        other.append(run_once(params, traj, onset + 15.0, f, sd, settings, dt, bound=False))
    # same fault at 2 s and at 40 s on constant commands
    say(f"onset 2 s vs 40 s pairs: {n_pairs}")
    const = [tr for tr in moving if tr.name.startswith(("line", "rotate"))]
    pairs: list[tuple[RunResult, RunResult]] = []
    for i, sd in enumerate(seeds(streams[3], n_pairs)):
        traj = const[i % len(const)]
        w0 = traj.commands(params, np.zeros(1, dtype=float))[0]
        wheel = int(np.argmax(np.abs(w0))) + 1 if i % 2 else int(np.argsort(np.abs(w0))[1]) + 1
        frac = float(rng.uniform(0.0, dt))
        a = run_once(params, traj, 12.0, Fault(wheel=wheel, time=2.0 + frac), sd, settings, dt)
        b = run_once(params, traj, 50.0, Fault(wheel=wheel, time=40.0 + frac), sd + 1, settings,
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
        ra = run_once(params, traj, 12.0, Fault(wheel=fa["wheel"], time=fa["time_s"]), a.seed,
                      plain, dt, bound=False)
        rb = run_once(params, traj, 50.0, Fault(wheel=fb["wheel"], time=fb["time_s"]), b.seed,
                      plain, dt, bound=False)
        plain_pairs.append((ra, rb))
    # fault-free driving
    free: list[RunResult] = []
    say(f"fault-free: {len(trajs)} x {free_minutes:g} min")
    for tr, sd in zip(trajs, seeds(streams[4], len(trajs)), strict=True):
        free.append(run_once(params, tr, free_minutes * 60.0, None, sd, settings, dt))
    say("design variants")
    variants = variant_comparison(quick, seed)
    say("model mismatch sweep (not a target)")
    sweep = mismatch_sweep(settings, quick, seed)
    say("bank update cost")
    cost = _time_bank_update(params, settings, 2000 if quick else 20000)
    wall = time.perf_counter() - wall0
    report = summarise(locked, other, pairs, plain_pairs, free, cost, dt)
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
) -> dict[str, Any]:
    """Figures and target checks from the runs."""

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
    conf = np.zeros((3, 4), dtype=int)  # true wheel x decided wheel (0 = none)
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
    lines.append("confusion (rows true wheel 1-3; cols none, 1, 2, 3): "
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
    B = rep["bank_update"]
    row(f"bank update, {B['hypotheses']} hypotheses: median (p95) [us]",
        f"{B['step_median_us']:.1f} ({B['step_p95_us']:.1f})", "<= 200 us",
        T["bank_update_le_0.2ms"])
    row("  of which compiled bank function [us]", f"{B['compiled_bank_function_us']:.1f}")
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
            "missed or wrong wheel (of 15)"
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
