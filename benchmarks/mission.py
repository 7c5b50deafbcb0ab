"""Wall time of a 60 s closed-loop mission (600 steps, detector + NMPC, no figures).

Usage: python benchmarks/mission.py [--repeats 5] [--out benchmarks/results/mission.json]
"""

from __future__ import annotations

import argparse

from omnifault.sim.benchmark import format_mission_benchmark, run_mission_benchmark, write_json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/results/mission.json")
    args = ap.parse_args()
    r = run_mission_benchmark(repeats=args.repeats)
    print(format_mission_benchmark(r))
    print(f"wrote {write_json(r, args.out)}")


if __name__ == "__main__":
    main()
