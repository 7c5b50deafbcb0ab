"""Fault detection and isolation benchmark (same function as ``omnifault bench fdi``).

Usage: ``python benchmarks/fdi.py [--quick] [--seed N] [--out benchmarks/results/fdi.json]``
Prints the table and writes the JSON figures (including every run and its seed).
"""

from __future__ import annotations

import argparse
import sys

from omnifault.estimation.benchmark import format_report, run_fdi_benchmark


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke test: a few runs only")
    ap.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    ap.add_argument("--out", default="benchmarks/results/fdi.json", help="JSON output file")
    args = ap.parse_args(argv)
    if args.seed < 0:
        ap.error(f"--seed must be >= 0, got {args.seed}")
    rep = run_fdi_benchmark(quick=args.quick, seed=args.seed, out=args.out,
                            progress=lambda m: print(m, file=sys.stderr, flush=True))
    print(format_report(rep))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
