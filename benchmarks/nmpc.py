"""NMPC speed benchmark (same as ``omnifault bench nmpc``).

Usage::

    python benchmarks/nmpc.py            # full: 300 steps x modes 0-3, N = 10 ... 100
    python benchmarks/nmpc.py --quick    # short smoke run
    python benchmarks/nmpc.py --solvers sqp,ipopt --out benchmarks/results/nmpc.json

Prints the tables and writes all figures as JSON.
"""

from __future__ import annotations

import argparse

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
    args = ap.parse_args(argv)
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    for s in solvers:
        if s not in SOLVERS + ALTERNATIVES:
            ap.error(f"--solvers: {s!r} is not one of {', '.join(SOLVERS + ALTERNATIVES)}")
    try:
        horizons = [int(h) for h in args.horizons.split(",") if h.strip()] or None
    except ValueError:
        ap.error(f"--horizons {args.horizons!r}: give comma-separated integers")
    return run_nmpc_benchmark(quick=args.quick, solvers=solvers, horizons=horizons, out=args.out)


if __name__ == "__main__":
    main()
