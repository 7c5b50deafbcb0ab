"""NMPC speed benchmark (same as ``omnifault bench nmpc``).

Usage::

    python benchmarks/nmpc.py            # full: 300 steps x modes 0-3, N = 10 ... 100
    python benchmarks/nmpc.py --quick    # short smoke run
    python benchmarks/nmpc.py --solvers sqp,ipopt --out benchmarks/results/nmpc.json
    python benchmarks/nmpc.py --solvers sqp,ipopt --max-wheel-accel 25   # with the rate limit

Prints the tables and writes all figures as JSON.
"""

from __future__ import annotations

import argparse
import math

from omnifault.control.benchmark import ALTERNATIVES, SOLVERS, run_nmpc_benchmark


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short run (60 steps per mode)")
    ap.add_argument("--out", default="benchmarks/results/nmpc.json", help="JSON output file")
    ap.add_argument(
        "--solvers",
        default=",".join(SOLVERS),
        help=f"comma-separated subset of {', '.join(SOLVERS + ALTERNATIVES)}",
    )
    ap.add_argument("--horizons", default="", help="comma-separated N for the scaling study")
    ap.add_argument(
        "--max-wheel-accel", type=float, default=None,
        help="wheel acceleration bound [rad/s^2]: the NMPC's hard rate limit (default: none)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    for s in solvers:
        if s not in SOLVERS + ALTERNATIVES:
            ap.error(f"--solvers: {s!r} is not one of {', '.join(SOLVERS + ALTERNATIVES)}")
    accel = args.max_wheel_accel
    if accel is not None and not (math.isfinite(accel) and accel > 0):
        ap.error(f"--max-wheel-accel must be a finite number > 0 rad/s^2, got {accel}")
    if accel is not None and "do-mpc" in solvers:
        ap.error("--max-wheel-accel: the do-mpc driver has no rate limit; leave out do-mpc")
    try:
        horizons = [int(h) for h in args.horizons.split(",") if h.strip()] or None
    except ValueError:
        ap.error(f"--horizons {args.horizons!r}: give comma-separated integers")
    return run_nmpc_benchmark(
        quick=args.quick, solvers=solvers, horizons=horizons, out=args.out,
        max_wheel_accel=args.max_wheel_accel,
    )  # fmt: skip


if __name__ == "__main__":
    main()
