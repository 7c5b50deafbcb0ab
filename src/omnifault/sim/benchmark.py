"""Wall time of a closed-loop mission (detector + NMPC + plant, no figures)."""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

from omnifault.config import Scenario, load_scenario, scenario_from_dict
from omnifault.sim.loop import Simulator

TARGET_S = 3.0


def sixty_second_mission() -> Scenario:
    """The paper's waypoints twice, wheel 3 locked at 10 s, 60 s: exactly 600 steps of 0.1 s
    (the second lap is not finished by then, so the run does not end early)."""
    d = load_scenario("paper").model_dump(mode="json")
    d["name"] = "paper-60s"
    d["waypoints"] = d["waypoints"] * 2
    d["duration"] = 60.0
    return scenario_from_dict(d, "60 s benchmark mission")


def run_mission_benchmark(repeats: int = 5, controller: str = "fault-aware") -> dict[str, Any]:
    """Build once, then time ``repeats`` runs of :func:`sixty_second_mission`."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    sc = sixty_second_mission()
    sim = Simulator()
    t0 = time.perf_counter()
    first = sim.run(sc, controller=controller)
    first_s = time.perf_counter() - t0
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = sim.run(sc, controller=controller)
        walls.append(time.perf_counter() - t0)
    med = statistics.median(walls)
    return {
        "mission": sc.name,
        "controller": controller,
        "steps": res.n_steps,
        "first_run_s": first_s,
        "first_run_steps": first.n_steps,
        "wall_s": walls,
        "median_s": med,
        "max_s": max(walls),
        "ms_per_step": med / res.n_steps * 1e3,
        "solver_median_ms": res.metrics.solver.median_ms,
        "target_s": TARGET_S,
        "meets_target": med <= TARGET_S,
        "load_average": os.getloadavg(),
    }


def format_mission_benchmark(r: dict[str, Any]) -> str:
    return "\n".join([
        f"mission {r['mission']} ({r['steps']} steps of 0.1 s, controller {r['controller']})",
        f"first run (builds the NMPC / loads the cached solver): {r['first_run_s']:.2f} s",
        f"wall time over {len(r['wall_s'])} runs: median {r['median_s']:.3f} s, "
        f"max {r['max_s']:.3f} s ({r['ms_per_step']:.2f} ms per step; "
        f"NMPC median {r['solver_median_ms']:.3f} ms)",
        f"target <= {r['target_s']:.1f} s: {'met' if r['meets_target'] else 'NOT met'}",
        f"load average {tuple(round(x, 2) for x in r['load_average'])}",
    ])


def write_json(r: dict[str, Any], path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(r, indent=2) + "\n")
    return p
