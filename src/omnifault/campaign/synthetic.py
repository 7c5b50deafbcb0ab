"""A cheap, deterministic stand-in for the simulator, for exercising campaign machinery.

:func:`synthetic_run` has the run-function signature and returns an object with ``metrics``
(a :class:`~omnifault.sim.MissionMetrics`, so every key of ``metrics.json``) and ``q_true``,
computed in microseconds from the scenario, the controller and the seed with made-up
statistics. It is not a model of the robot: use it to test
executors, resuming, error handling and the statistics code, or to try a cluster's plumbing
before paying for real runs.
"""

from __future__ import annotations

import os
import time
import zlib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from omnifault.config import RobotConfig
from omnifault.sim.metrics import DetectionMetrics, FaultRecord, MissionMetrics, SolverMetrics


@dataclass
class SyntheticResult:
    metrics: MissionMetrics
    q_true: np.ndarray


def synthetic_run(
    scenario: dict[str, Any],
    controller: str,
    seed: int,
    *,
    fail_wheel: int | None = None,
    crash_wheel: int | None = None,
    crash_once_dir: str | None = None,
    sleep_s: float = 0.0,
) -> SyntheticResult:
    """Made-up but seed-determined metrics for one mission.

    Parameters
    ----------
    scenario, controller, seed
        As for any run function.
    fail_wheel : int, optional
        Raise ``RuntimeError`` when the first fault is on this wheel (error rows).
    crash_wheel : int, optional
        Kill the worker process (``os._exit``) when the first fault is on this wheel.
    crash_once_dir : str, optional
        Kill the worker process the first time each (seed, controller) runs; a marker file in
        this directory makes the second attempt succeed (a worker lost once, then replaced).
    sleep_s : float
        Sleep this long (to make a campaign slow enough to interrupt).
    """
    t0 = time.perf_counter()
    faults = scenario.get("faults") or []
    wheel = faults[0]["wheel"] if faults else None
    onset = float(faults[0]["time"]) if faults else None
    if fail_wheel is not None and wheel == fail_wheel:
        raise RuntimeError(f"synthetic failure for a fault on wheel {wheel}")
    if crash_wheel is not None and wheel == crash_wheel:
        os._exit(7)
    if crash_once_dir is not None:
        marker = Path(crash_once_dir) / f"{seed}-{controller}"
        if not marker.exists():
            marker.write_text("crashed once\n")
            os._exit(9)
    if sleep_s:
        time.sleep(sleep_s)
    rng = np.random.default_rng([int(seed), zlib.crc32(controller.encode())])
    n = RobotConfig.model_validate(scenario["robot"]).n_wheels
    duration = float(scenario["duration"])
    dt = float(scenario["dt"])
    wps = np.array([w[:2] for w in scenario["waypoints"]], dtype=float)
    start = np.asarray(scenario["start"], dtype=float)
    p_success = {"fault-aware": 0.85, "oracle": 0.95, "unaware": 0.4}.get(controller, 0.5)
    completed = bool(rng.random() < p_success) if faults else bool(rng.random() < 0.97)
    reached = len(wps) if completed else int(rng.integers(0, len(wps)))
    status = "completed" if completed else str(rng.choice(["timeout", "uncontrollable"]))
    t_end = float(duration * rng.uniform(0.4, 0.9)) if completed else duration
    t_goal = t_end if completed else None
    steps = max(1, round(t_end / dt))
    pts = np.vstack([start[:2], wps[: max(reached, 1)]])
    s = np.linspace(0.0, 1.0, steps)
    seg = np.linspace(0.0, 1.0, len(pts))
    q = np.column_stack([
        np.interp(s, seg, pts[:, 0]) + rng.normal(0.0, 0.02, steps),
        np.interp(s, seg, pts[:, 1]) + rng.normal(0.0, 0.02, steps),
        np.zeros(steps),
    ])
    detection = DetectionMetrics(false_alarms=int(rng.poisson(0.05)))
    if onset is not None and onset < t_end:
        bound = float(0.5 + 0.1 * n)
        delay = float(bound * (1.0 + rng.exponential(1.5)))
        detected = bool(rng.random() < 0.95) and onset + delay < t_end
        right = rng.random() < 0.9
        det_wheel = wheel if right else int(rng.integers(1, n + 1))
        detection = replace(
            detection,
            detected=detected,
            wheel=det_wheel if detected else None,
            time_s=onset + delay if detected else None,
            delay_s=delay if detected else None,
            bound_s=bound,
            kind=faults[0]["kind"] if detected else None,
        )
    obstacles = scenario.get("obstacles") or []
    solve = rng.gamma(4.0, 2.0, steps)
    metrics = MissionMetrics(
        scenario=scenario["name"],
        seed=int(seed),
        controller=controller,
        status=status,
        completed=completed,
        waypoints_reached=reached,
        waypoints_total=len(wps),
        time_to_goal_s=t_goal,
        tracking_rmse_m=float(rng.gamma(2.0, 0.02)),
        min_clearance_m=float(rng.uniform(0.05, 0.6)) if obstacles else None,
        collisions=0,
        faults=[FaultRecord(f["wheel"], float(f["time"]), f["kind"]) for f in faults],
        detection=detection,
        solver=SolverMetrics(
            steps=steps,
            median_ms=float(np.median(solve)),
            p95_ms=float(np.percentile(solve, 95)),
            max_ms=float(solve.max()),
            failures=int(rng.poisson(0.2)),
            fallbacks=int(rng.poisson(0.3)),
        ),
        wall_time_s=time.perf_counter() - t0,
    )
    return SyntheticResult(metrics=metrics, q_true=q)
