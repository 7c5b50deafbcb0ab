"""Validate the MuJoCo plant against the kinematic model; print tables and write JSON.

Usage::

    python benchmarks/mujoco_validation.py [--out out/mujoco_validation.json]
        [--timestep 0.002] [--noslip 0] [--cone elliptic] [--compare]

``--compare`` also runs a few alternative settings (finer/coarser physics step, no-slip solver,
pyramidal cone) and prints one summary line for each.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from omnifault.sim.mujoco_plant import MujocoSettings
from omnifault.sim.physics_validation import format_validation, validate_mujoco, write_validation

VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("timestep 0.001 s", {"timestep": 0.001}),
    ("timestep 0.004 s", {"timestep": 0.004}),
    ("noslip 10", {"noslip_iterations": 10}),
    ("pyramidal cone", {"cone": "pyramidal"}),
    ("kv 1.0", {"kv": 1.0}),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="out/mujoco_validation.json")
    ap.add_argument("--timestep", type=float, default=None)
    ap.add_argument("--noslip", type=int, default=None)
    ap.add_argument("--cone", default=None)
    ap.add_argument("--compare", action="store_true")
    args = ap.parse_args()
    given = {"timestep": args.timestep, "noslip_iterations": args.noslip, "cone": args.cone}
    settings = MujocoSettings(**{k: v for k, v in given.items() if v is not None})
    t0 = time.perf_counter()
    result = validate_mujoco(settings=settings)
    result["wall_time_s"] = time.perf_counter() - t0
    print(format_validation(result))
    print(f"validation wall time {result['wall_time_s']:.1f} s")
    if args.compare:
        rows = []
        print("\nvariants (worst over the commands; fault checks)")
        print(f"{'variant':<20}{'slip %':>8}{'error %':>9}{'settle s':>10}{'faults':>8}"
              f"{'step ms':>9}")
        for name, kw in (("default", {}),) + VARIANTS:
            r = result if not kw else validate_mujoco(
                settings=MujocoSettings(**{**settings.model_dump(), **kw})
            )
            s = r["summary"]
            rows.append({"variant": name, "settings": kw, "summary": s, "timing": r["timing"]})
            print(f"{name:<20}{s['max_slip_pct']:>8.2f}{s['max_error_pct']:>9.2f}"
                  f"{s['max_settling_time_s']:>10.2f}{'ok' if s['faults_passed'] else 'FAIL':>8}"
                  f"{r['timing']['mujoco_step_ms']:>9.3f}")
        result["variants"] = rows
    print(f"wrote {write_validation(result, args.out)}")


if __name__ == "__main__":
    main()
