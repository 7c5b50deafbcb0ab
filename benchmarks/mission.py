"""Wall time of a 60 s closed-loop mission and the loop's overhead.

The same as ``omnifault bench mission``.

The mission (:func:`missions.sixty_second_mission`: 600 steps, detector + NMPC, no figures) is
run by the package's :class:`omnifault.sim.Simulator` with the fault-aware controller, without
and with the information bound (``bound=True``). For every run: the wall time, the sum of the
solve times ``sum solve_ms`` and the loop's overhead ``(wall - sum solve_ms) / wall``; per step
(from the time stamps of the ``progress`` callback) the median wall time, solve time and the
rest of the step (detector, reference, plant, sensor, logging).

``--baseline-src DIR`` runs the same measurement in a subprocess with ``DIR/src`` (another
checkout, e.g. the version before a change) first on ``PYTHONPATH`` and prints the ratios.

Usage::

    python benchmarks/mission.py [--repeats 5] [--out benchmarks/results/mission.json]
        [--baseline-src ../other-checkout]
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from missions import sixty_second_mission
from output import write_report

from omnifault.sim import Simulator

TARGET_S = 3.0
CONTROLLER = "fault-aware"


def _solver_median_ms(res: Any) -> float | None:
    m = res.metrics
    return m["solver"]["median_ms"] if isinstance(m, dict) else m.solver.median_ms


def timed_run(sim: Simulator, sc: Any, bound: bool | None) -> dict[str, float]:
    """One run: wall time, sum of the solve times, overhead and per-step medians.

    ``bound=None`` runs without the keyword (a version of the simulator that has none)."""
    stamps: list[float] = []
    kw: dict[str, Any] = {} if bound is None else {"bound": bound}
    t0 = time.perf_counter()
    res = sim.run(sc, controller=CONTROLLER, progress=lambda _k, _n: stamps.append(
        time.perf_counter()), **kw)
    wall = time.perf_counter() - t0
    solve_ms = np.asarray(res.solve_ms, dtype=float)
    step_ms = np.diff(np.asarray(stamps)) * 1e3  # steps 1..K-1 (step 0 includes the setup)
    loop_ms = step_ms - solve_ms[1 : 1 + step_ms.size]
    return {
        "wall_s": wall,
        "solve_sum_s": float(solve_ms.sum()) / 1e3,
        "overhead": (wall - float(solve_ms.sum()) / 1e3) / wall,
        "steps": int(solve_ms.size),
        "step_ms_median": float(np.median(step_ms)),
        "solve_ms_median": float(np.median(solve_ms)),
        "loop_ms_median": float(np.median(loop_ms)),
        "after_loop_ms": (t0 + wall - stamps[-1]) * 1e3,
        "solver_median_ms": float(_solver_median_ms(res) or 0.0),
    }


def _summary(runs: list[dict[str, float]]) -> dict[str, Any]:
    walls = [r["wall_s"] for r in runs]
    med = statistics.median(walls)
    steps = runs[0]["steps"]
    return {
        "runs": runs,
        "wall_s": walls,
        "median_s": med,
        "max_s": max(walls),
        "ms_per_step": med / steps * 1e3,
        **{k: statistics.median(r[k] for r in runs) for k in (
            "solve_sum_s", "overhead", "step_ms_median", "solve_ms_median", "loop_ms_median",
            "after_loop_ms")},
        "meets_target": med <= TARGET_S,
    }


def measure(repeats: int = 5) -> dict[str, Any]:
    """Build once, then time ``repeats`` runs without and with the bound, interleaved."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    sc = sixty_second_mission()
    sim = Simulator()
    has_bound = "bound" in inspect.signature(sim.run).parameters
    variants: dict[str, bool | None] = (
        {"no bound": False, "bound": True} if has_bound else {"bound always": None}
    )
    t0 = time.perf_counter()
    first = sim.run(sc, controller=CONTROLLER)
    first_s = time.perf_counter() - t0
    runs: dict[str, list[dict[str, float]]] = {k: [] for k in variants}
    load0 = os.getloadavg()
    for _ in range(repeats):
        for name, b in variants.items():
            runs[name].append(timed_run(sim, sc, b))
    import omnifault

    return {
        "mission": sc.name,
        "controller": CONTROLLER,
        "steps": runs[next(iter(runs))][0]["steps"],
        "first_run_s": first_s,
        "first_run_steps": len(first.t),
        "repeats": repeats,
        "variants": {k: _summary(v) for k, v in runs.items()},
        "target_s": TARGET_S,
        "package": str(Path(omnifault.__file__).parent),
        "load_average": [list(load0), list(os.getloadavg())],
    }


def measure_baseline(src: Path, repeats: int) -> dict[str, Any]:
    """:func:`measure` in a subprocess with ``src`` first on ``PYTHONPATH``."""
    if not (src / "omnifault" / "__init__.py").is_file():
        raise FileNotFoundError(f"{src} holds no omnifault package (give the checkout's root)")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(src), str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]).rstrip(
            os.pathsep)}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "baseline.json"
        code = (f"import json, mission; json.dump(mission.measure({repeats}), "
                f"open({str(out)!r}, 'w'))")
        subprocess.run([sys.executable, "-c", code], env=env, check=True)
        return json.loads(out.read_text())  # type: ignore[no-any-return]


def format_mission_benchmark(r: dict[str, Any], label: str = "this version") -> str:
    lines = [
        f"{label}: mission {r['mission']} ({r['steps']} steps of 0.1 s, controller "
        f"{r['controller']}; {r['package']})",
        f"first run (builds the NMPC / loads the cached solver): {r['first_run_s']:.2f} s",
        f"{'':<14}{'wall med':>9}{'max':>8}{'solve sum':>10}{'overhead':>9}{'step ms':>9}"
        f"{'solve ms':>9}{'rest ms':>9}{'after ms':>9}   (medians over {r['repeats']} runs)",
    ]
    for name, v in r["variants"].items():
        lines.append(
            f"{name:<14}{v['median_s']:>9.3f}{v['max_s']:>8.3f}{v['solve_sum_s']:>10.3f}"
            f"{100 * v['overhead']:>8.1f}%{v['step_ms_median']:>9.3f}{v['solve_ms_median']:>9.3f}"
            f"{v['loop_ms_median']:>9.3f}{v['after_loop_ms']:>9.2f}"
        )
    worst = max(v["median_s"] for v in r["variants"].values())
    lines.append(f"target <= {r['target_s']:.1f} s per mission: "
                 f"{'met' if worst <= r['target_s'] else 'NOT met'}")
    la = r["load_average"]
    lines.append(f"load average {la[0][0]:.2f} -> {la[1][0]:.2f}")
    return "\n".join(lines)


def compare(cur: dict[str, Any], base: dict[str, Any]) -> dict[str, float]:
    """Median wall time of each variant of this version over each of the baseline."""
    return {
        f"{a} / baseline {b}": va["median_s"] / vb["median_s"]
        for a, va in cur["variants"].items()
        for b, vb in base["variants"].items()
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per variant")
    ap.add_argument("--out", default="benchmarks/results/mission.json")
    ap.add_argument("--baseline-src", type=Path, default=None,
                    help="another checkout: measure its src/ too, in a subprocess")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    r = measure(args.repeats)
    print(format_mission_benchmark(r))
    if args.baseline_src is not None:
        try:
            base = measure_baseline(args.baseline_src.resolve() / "src", args.repeats)
        except (FileNotFoundError, subprocess.CalledProcessError) as err:
            print(f"error: --baseline-src: {err}", file=sys.stderr)
            return 2
        print(format_mission_benchmark(base, "baseline"))
        r["baseline"] = base
        r["ratios"] = compare(r, base)
        for k, v in r["ratios"].items():
            print(f"ratio {k}: {v:.3f}")
    write_report(r, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
