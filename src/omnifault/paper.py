"""Reproduce the paper's experiments: modes 0-3 on ``paper`` and ``paper-obstacles`` with the
three controller variants, figures and a ``report.md`` table."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omnifault.config import load_scenario, with_overrides
from omnifault.sim import CONTROLLERS, SimResult, Simulator
from omnifault.sim.metrics import format_value as _fmt
from omnifault.viz import save_comparison, save_figures

PAPER_DELAY_S = 5.0  # the paper's Sec. V: fault at t = 10 s, identified at t = 15 s
PAPER_SCENARIOS = ("paper", "paper-obstacles")
PAPER_FAULT_TIME_S = 10.0


@dataclass
class PaperReport:
    out_dir: Path
    rows: list[dict[str, Any]] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)

    @property
    def report_path(self) -> Path:
        return self.out_dir / "report.md"


def _row(scenario: str, mode: int, res: SimResult) -> dict[str, Any]:
    m = res.metrics
    det, sol = m.detection, m.solver
    return {
        "scenario": scenario,
        "mode": mode,
        "controller": res.controller,
        "status": m.status,
        "waypoints": f"{m.waypoints_reached}/{m.waypoints_total}",
        "time_to_goal_s": m.time_to_goal_s,
        "detected_wheel": det.wheel if det.detected else None,
        "delay_s": det.delay_s,
        "bound_s": det.bound_s,
        "false_alarms": det.false_alarms,
        "tracking_rmse_m": m.tracking_rmse_m,
        "min_clearance_m": m.min_clearance_m,
        "collisions": m.collisions,
        "solve_median_ms": sol.median_ms,
        "solve_p95_ms": sol.p95_ms,
        "solve_max_ms": sol.max_ms,
        "failures": sol.failures,
    }


def render_report(rows: list[dict[str, Any]]) -> str:
    """The markdown table of :func:`reproduce_paper`."""
    head = [
        "scenario", "mode", "controller", "status", "waypoints", "goal [s]", "wheel found",
        "delay [s]", "bound [s]", "RMSE [m]", "clearance [m]", "collisions",
        "solve med/p95/max [ms]",
    ]
    lines = [
        "# omnifault: the paper's experiments",
        "",
        f"Mode j = wheel j locks at t = {PAPER_FAULT_TIME_S:g} s (mode 0: no fault). The paper "
        f"reports the fault identified {PAPER_DELAY_S:g} s after onset (t = 10 s -> 15 s). "
        "'bound' is the earliest decision any sequential test with the same false-alarm "
        "threshold could make from the same inputs (information bound).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in rows:
        solve = "/".join(_fmt(r[k]) for k in ("solve_median_ms", "solve_p95_ms", "solve_max_ms"))
        cells = [
            r["scenario"], str(r["mode"]), r["controller"], r["status"], r["waypoints"],
            _fmt(r["time_to_goal_s"], 1), _fmt(r["detected_wheel"]), _fmt(r["delay_s"]),
            _fmt(r["bound_s"]), _fmt(r["tracking_rmse_m"], 3), _fmt(r["min_clearance_m"], 3),
            str(r["collisions"]), solve,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    faulty = [r for r in rows if r["mode"] > 0 and r["controller"] == "fault-aware"]
    delays = [r["delay_s"] for r in faulty if r["delay_s"] is not None]
    if delays:
        lines += [
            "",
            f"Fault-aware detection delay over the {len(faulty)} faulty runs: "
            f"{min(delays):.2f}–{max(delays):.2f} s (paper: {PAPER_DELAY_S:g} s); "
            f"{sum(r['status'] == 'completed' for r in faulty)}/{len(faulty)} missions completed.",
        ]
    return "\n".join(lines) + "\n"


def reproduce_paper(
    out_dir: str | Path,
    simulator: Simulator | None = None,
    figures: bool = True,
    fmt: str = "png",
    on_run: Callable[[str, int, str, SimResult], None] | None = None,
) -> PaperReport:
    """Run modes 0-3 on both paper scenarios with every controller variant and write results.

    Layout: ``OUT/<scenario>/mode<j>/<controller>/`` (metrics.json, trajectory.csv, figures),
    ``OUT/<scenario>/mode<j>/comparison.<fmt>``, ``OUT/report.md`` and ``OUT/summary.json``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim = simulator or Simulator()
    report = PaperReport(out)
    for name in PAPER_SCENARIOS:
        base = load_scenario(name)
        mode_results: list[SimResult] = []
        for mode in range(4):
            sc = (
                with_overrides(base, no_fault=True)
                if mode == 0
                else with_overrides(base, faults=[f"{mode}@{PAPER_FAULT_TIME_S:g}:locked"])
            )
            results = []
            for ctrl in CONTROLLERS:
                res = sim.run(sc, controller=ctrl, bound=True)
                run_dir = out / name / f"mode{mode}" / ctrl
                report.files += res.save(run_dir)
                if figures:
                    report.files += save_figures(res, run_dir, fmt=fmt)
                report.rows.append(_row(name, mode, res))
                results.append(res)
                if on_run is not None:
                    on_run(name, mode, ctrl, res)
            if figures:
                mode_dir = out / name / f"mode{mode}"
                report.files.append(save_comparison(results, mode_dir / f"comparison.{fmt}"))
                mode_results.append(results[0])
        if figures:
            # the paper's Fig. 5 a-d: wheel speeds of the fault-aware robot, one panel per mode
            report.files.append(save_comparison(
                mode_results, out / name / f"wheel_speeds_by_mode.{fmt}", wheel_speeds=True
            ))
    report.report_path.write_text(render_report(report.rows))
    (out / "summary.json").write_text(json.dumps(report.rows, indent=2) + "\n")
    report.files += [report.report_path, out / "summary.json"]
    return report

