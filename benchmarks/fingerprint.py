"""Fingerprints of closed-loop runs: every built-in scenario with each controller, and a few
variants (free and stuck wheels, a plant with slip, lag and calibration errors, four wheels).

``python benchmarks/fingerprint.py --out FILE`` records them; ``--check FILE`` runs them again
and lists every run whose metrics (minus the timing fields) or trajectory (minus the timing
columns) differ, bit for bit. Exit code 1 when one differs.

``benchmarks/fingerprints.json`` was recorded after the motor-lag identification
(:mod:`omnifault.estimation.lag`): every run's metrics differ from the file before (the new
``calibration.motor_lag_s`` field); the trajectories of 54 of the 72 runs are bit for bit those
before (every oracle and unaware run, and the four-wheel ones, where the identification is
off), the 18 fault-aware runs on three wheels that probe a blind leg differ (their probing steps
are judged with the identified lag). Bits are those of one
machine: numpy's and the compiler's vector kernels can differ in the last bit between CPUs, so
record a reference on the machine that checks it.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

from omnifault.config import list_scenarios, load_scenario
from omnifault.sim import Simulator
from omnifault.sim.result import TIMING_COLUMNS, without_timings

CONTROLLERS = ("fault-aware", "oracle", "unaware")


def _variants() -> dict[str, dict[str, Any]]:
    base = load_scenario("paper").model_dump(mode="json")
    out: dict[str, dict[str, Any]] = {}
    free = copy.deepcopy(base)
    free["faults"] = [{"wheel": 2, "time": 8.0, "kind": "free"}]
    out["paper/free"] = free
    off = copy.deepcopy(base)
    off["plant"] = {"type": "kinematic", "motor_tau": 0.08, "max_wheel_accel": 40.0,
                    "mismatch": {"wheel_radius_pct": [4, -3, 1], "body_radius_pct": -3},
                    "slip": {"random_pct": 1.0, "directional_pct": 1.0}}
    out["paper/off-model"] = off
    four = copy.deepcopy(base)
    four["robot"] = {"wheel_angles_deg": [0, 90, 180, 270]}
    four["faults"] = [{"wheel": 3, "time": 10.0}]
    out["paper/four-wheels"] = four
    return out


def _digest(res: Any, ignore: tuple[str, ...] = ()) -> dict[str, str]:
    df = res.to_pandas()
    df = df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns])
    table = df.to_csv(float_format="%.17g")  # 17 digits: every double exactly
    m = {k: v for k, v in without_timings(res.metrics).items() if k not in ignore}
    metrics = json.dumps(m, sort_keys=True)
    return {
        "metrics": hashlib.sha256(metrics.encode()).hexdigest(),
        "trajectory": hashlib.sha256(table.encode()).hexdigest(),
    }


def fingerprints(ignore: tuple[str, ...] = ()) -> dict[str, dict[str, str]]:
    sim = Simulator()
    runs: dict[str, Any] = {name: load_scenario(name) for name in list_scenarios()}
    runs.update(_variants())
    out = {}
    for name, sc in runs.items():
        for ctrl in CONTROLLERS:
            res = sim.run(sc, controller=ctrl, seed=0, bound=True)
            out[f"{name}:{ctrl}"] = _digest(res, ignore)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--out", type=Path, help="write the fingerprints to this JSON file")
    group.add_argument("--check", type=Path, help="compare with the fingerprints of this file")
    ap.add_argument(
        "--ignore", default="",
        help="comma-separated top-level metrics keys left out (to check against a file "
             "recorded before they existed)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    ignore = tuple(k for k in args.ignore.split(",") if k)
    if ignore and args.out is not None:
        ap.error("--ignore is for --check only")
    now = fingerprints(ignore)
    if args.out is not None:
        args.out.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"{len(now)} runs recorded in {args.out}")
        return 0
    ref = json.loads(args.check.read_text())
    new = sorted(now.keys() - ref.keys())
    bad = sorted(k for k in ref.keys() if ref.get(k) != now.get(k))
    for k in bad:
        print(f"differs: {k}")
    for k in new:
        print(f"new (not in the file): {k}")
    print(f"{len(ref) - len(bad)} of {len(ref)} runs identical")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
