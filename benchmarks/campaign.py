"""Campaign throughput: 1 vs 2 local workers, and a 200-run campaign of the ``paper`` mission.

Prints the figures and writes them to ``benchmarks/results/campaign.json``::

    python benchmarks/campaign.py                       # both parts
    python benchmarks/campaign.py --skip-scale          # only 1 vs 2 workers
    python benchmarks/campaign.py --scale-runs 50       # a shorter scale run

Targets (issue 6): 2 workers give >= 1.8x the single-process throughput; 200 runs of ``paper``
finish in <= 5 minutes. The machine's load average is recorded with the figures, since other
processes sharing the cores change them.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

from output import write_report


def paper_campaign(runs: int, controllers: list[str]) -> dict:
    return {
        "name": "bench-paper",
        "scenario": "paper",
        "runs": runs,
        "seed": 2024,
        "controllers": controllers,
        "vary": {
            "faults[0].wheel": {"choice": [1, 2, 3]},
            "faults[0].time": {"uniform": [5.0, 30.0]},
            "start": {"jitter": [0.1, 0.1, 0.2]},
        },
    }


def timed(campaign, out: Path, workers: int, progress: bool) -> dict:
    from omnifault.campaign import run_campaign

    load0 = os.getloadavg()
    t0 = time.perf_counter()
    res = run_campaign(campaign, out, workers=workers, progress=progress, figures=False)
    wall = time.perf_counter() - t0
    df = res.results
    elapsed = [float(x) for x in df["elapsed_s"].dropna()]
    cpu = [float(x) for x in df["cpu_s"].dropna()]
    return {
        "workers": workers,
        "rows": len(df),
        "wall_s": wall,
        "rows_per_s": len(df) / wall,
        "row_elapsed_median_s": statistics.median(elapsed) if elapsed else None,
        "row_elapsed_sum_s": sum(elapsed),
        "busy_share": sum(elapsed) / (max(workers, 1) * wall) if wall > 0 else None,
        # < 1 when other processes took the cores the workers ran on
        "cpu_per_elapsed": sum(cpu) / sum(elapsed) if elapsed and sum(elapsed) > 0 else None,
        "errors": int((df["status"] == "error").sum()),
        "statuses": {str(k): int(v) for k, v in df["status"].value_counts().items()},
        "loadavg_before": load0,
        "loadavg_after": os.getloadavg(),
        "results": res.results,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--throughput-runs", type=int, default=16)
    ap.add_argument("--scale-runs", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scale-controllers", default="fault-aware",
                    help="comma-separated controllers of the scale campaign")
    ap.add_argument("--skip-scale", action="store_true")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "campaign.json"))
    args = ap.parse_args(argv)

    from omnifault.campaign import campaign_from_dict, compare_results

    report: dict = {
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                    "platform": platform.platform()},
    }
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_throughput:
            c = campaign_from_dict(paper_campaign(args.throughput_runs, ["fault-aware"]))
            inline = timed(c, Path(tmp) / "w0", 0, progress=False)
            one = timed(c, Path(tmp) / "w1", 1, progress=False)
            two = timed(c, Path(tmp) / f"w{args.workers}", args.workers, progress=False)
            ref = inline.pop("results")
            same = compare_results(one.pop("results"), ref) + compare_results(
                two.pop("results"), ref)
            speedup = one["wall_s"] / two["wall_s"]
            report["throughput"] = {
                "runs": args.throughput_runs, "in_process": inline, "one_worker": one,
                f"{args.workers}_workers": two, "speedup_vs_one_worker": speedup,
                "speedup_vs_in_process": inline["wall_s"] / two["wall_s"],
                "identical_results": not same, "target_speedup": 1.8,
            }
            print(f"throughput on {args.throughput_runs} runs of paper (fault-aware):")
            for label, r in (("in-process", inline), ("1 worker", one),
                             (f"{args.workers} workers", two)):
                print(f"  {label:<10}: {r['wall_s']:.1f} s wall, {r['rows_per_s']:.3f} runs/s, "
                      f"median run {r['row_elapsed_median_s']:.3f} s, CPU/elapsed "
                      f"{r['cpu_per_elapsed']:.2f}, load "
                      f"{r['loadavg_before'][0]:.2f} -> {r['loadavg_after'][0]:.2f}")
            print(f"  speedup {speedup:.2f}x vs 1 worker, "
                  f"{inline['wall_s'] / two['wall_s']:.2f}x vs in-process (target >= 1.8x); "
                  f"identical results in all three: {not same}")
            if same:
                print("  differences:", same[:5])
            errs = inline["errors"] + one["errors"] + two["errors"]
            if errs:
                report["throughput"]["valid"] = False
                print(f"  INVALID: {errs} rows ended with status error; the figures above do not "
                      "measure simulations")
        if not args.skip_scale:
            ctrls = [x.strip() for x in args.scale_controllers.split(",") if x.strip()]
            c = campaign_from_dict(paper_campaign(args.scale_runs, ctrls))
            big = timed(c, Path(tmp) / "scale", args.workers, progress=True)
            big.pop("results")
            report["scale"] = {"runs": args.scale_runs, "controllers": ctrls, **big,
                               "target_s": 300.0, "valid": big["errors"] == 0}
            print(f"scale: {args.scale_runs} runs of paper x {ctrls} on {args.workers} workers in "
                  f"{big['wall_s']:.1f} s ({big['rows_per_s']:.3f} runs/s, CPU/elapsed "
                  f"{big['cpu_per_elapsed']:.2f}; target <= 300 s for "
                  f"200); statuses {big['statuses']}; load {big['loadavg_before'][0]:.2f} -> "
                  f"{big['loadavg_after'][0]:.2f}")
            if big["errors"]:
                print(f"  INVALID: {big['errors']} rows ended with status error")
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
