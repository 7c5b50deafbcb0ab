"""Campaign statistics per controller, ``summary.json`` and ``report.md``.

Everything here is computed from the results table alone (``results.parquet``), so
:func:`build_report` can rebuild the summary and the figures of any campaign directory; the one
exception is ``journal_skipped_lines``, the damaged lines of the directory's journal (its line
numbers and why), reported so that no skipped row goes unnoticed.

Definitions (per controller; rows with status ``error`` are counted, then left out):

* success: status ``completed``; rate over the finished (non-error) rows with a 95 % Wilson
  score interval;
* collisions: rows with at least one step of negative clearance (and the total of such steps),
  and how many of them collided only unavoidably (every collision step's contacts classified
  unavoidable, ``collisions_unavoidable``: an obstacle closing in faster than the robot could
  move away);
* end of a run: ``time_to_goal_s`` when it completed, else ``solver_steps * dt``;
* an *active* fault: the first fault's onset is before the end of its run; detection rate,
  delays and the isolation confusion matrix use the rows with an active fault (and a detection
  outcome: rows whose ``detection_detected`` is missing are left out);
* detection delay: ``detection_delay_s`` of the detected rows (median, p95, ECDF); against the
  information bound ``detection_bound_s``: ratio delay / bound and the share of rows detected
  faster than the bound;
* isolation confusion matrix: true first-fault wheel (0: no fault) against the detector's wheel
  (0: nothing detected);
* a second fault: detection and isolation above are of each row's *first* fault (the detector
  names one wheel per row); rows whose second fault's onset is before the end of the run are
  counted (``second_fault_rows``) with how many of them stopped as ``uncontrollable``;
* false alarms per hour: false alarms over hours of fault-free driving (until the onset, or the
  whole run without a fault);
* solver: distribution over rows of the per-run median and p95 solve times, worst solve time,
  and the totals of failures and fallbacks.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from omnifault.campaign.journal import (
    JOURNAL,
    SHOWN_SKIPPED,
    Journal,
    SkippedLine,
    describe_skipped,
)
from omnifault.campaign.spec import CampaignWarning
from omnifault.sim.table import active_fault, column, is_nan, numeric, run_end_s, truthy

Z95 = 1.959963984540054  # standard normal 97.5 % quantile


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """Wilson score interval of a binomial proportion ``k / n`` (``None`` when ``n == 0``).

    Examples
    --------
    >>> lo, hi = wilson_interval(8, 10)
    >>> round(lo, 4), round(hi, 4)
    (0.4902, 0.9433)
    """
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return None
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _rate(k: int, n: int) -> dict[str, Any]:
    ci = wilson_interval(k, n)
    return {"k": int(k), "n": int(n), "rate": (k / n) if n else None,
            "ci95": list(ci) if ci else None}


def _q(values: Any, qs: Sequence[float] = (50, 95)) -> dict[str, Any]:
    v = np.asarray([x for x in values if x is not None and not is_nan(x)], dtype=float)
    out: dict[str, Any] = {"n": int(v.size)}
    for q in qs:
        key = "median" if q == 50 else f"p{int(q):02d}"
        out[key] = float(np.percentile(v, q)) if v.size else None
    out["mean"] = float(v.mean()) if v.size else None
    return out


def _has_detection(df: pd.DataFrame) -> pd.Series:
    """Rows that report a detection outcome (``detection_detected`` present)."""
    return column(df, "detection_detected", None).notna()


def confusion_matrix(df: pd.DataFrame, n_wheels: int) -> np.ndarray:
    """``(n+1, n+1)`` counts: true wheel (0 = no fault) x detected wheel (0 = none)."""
    m = np.zeros((n_wheels + 1, n_wheels + 1), dtype=int)
    act = active_fault(df)
    onset = numeric(df, "fault_time_s")
    detected = truthy(column(df, "detection_detected", False))
    det_wheel = numeric(df, "detection_wheel")
    true_w = numeric(df, "fault_wheel")
    has = _has_detection(df)
    for i in df.index:
        if onset.notna()[i] and not act[i]:
            continue  # a fault that never happened within the run: nothing to isolate
        if not has[i]:
            continue
        t = int(true_w[i]) if act[i] else 0
        if act[i]:
            d = int(det_wheel[i]) if detected[i] and not np.isnan(det_wheel[i]) else 0
        else:
            d = int(det_wheel[i]) if not np.isnan(det_wheel[i]) else 0
        if 0 <= t <= n_wheels and 0 <= d <= n_wheels:
            m[t, d] += 1
    return m


def second_fault_active(df: pd.DataFrame) -> pd.Series:
    """Rows whose second fault (``faults_json[1]``) begins before the end of the run."""
    end = run_end_s(df)

    def onset(text: Any) -> float:
        try:
            faults: Any = json.loads(text) if isinstance(text, str) else None
            return float(faults[1]["time_s"])
        except (ValueError, TypeError, LookupError):
            return math.nan

    t = pd.Series([onset(v) for v in column(df, "faults_json", None)], index=df.index,
                  dtype=float)
    return t.notna() & (end.isna() | (t < end))


def ecdf(values: Any) -> dict[str, list[float]]:
    """Empirical CDF: sorted values and ``F = i / n`` at each."""
    v = np.sort(np.asarray([x for x in values if x is not None and not is_nan(x)], dtype=float))
    n = v.size
    return {"x": v.tolist(), "F": (np.arange(1, n + 1) / n).tolist() if n else []}


def summarize_controller(df: pd.DataFrame, n_wheels: int) -> dict[str, Any]:
    """Statistics of one controller's rows (see the module docstring)."""
    status = column(df, "status").astype(str)
    errors = int((status == "error").sum())
    fin = df[status != "error"]
    fstatus = status[status != "error"]
    out: dict[str, Any] = {"rows": int(len(df)), "errors": errors, "finished": int(len(fin))}
    out["status_counts"] = {str(k): int(v) for k, v in fstatus.value_counts().sort_index().items()}
    out["success"] = _rate(int((fstatus == "completed").sum()), len(fin))
    coll = numeric(fin, "collisions").fillna(0)
    unavoidable = numeric(fin, "collisions_unavoidable").fillna(0)
    out["collisions"] = {
        **_rate(int((coll > 0).sum()), len(fin)),
        "total_steps": int(coll.sum()),
        "unavoidable_rows": int(((coll > 0) & (unavoidable >= coll)).sum()),
        "min_clearance_m": _q(numeric(fin, "min_clearance_m"), (5, 50)),
    }
    wr, wt = numeric(fin, "waypoints_reached"), numeric(fin, "waypoints_total")
    frac = (wr / wt.where(wt > 0)).dropna()
    out["waypoints_reached_fraction"] = float(frac.mean()) if len(frac) else None
    out["time_to_goal_s"] = _q(numeric(fin, "time_to_goal_s"))

    act = active_fault(fin)
    faulted = fin[act & _has_detection(fin)]
    detected = truthy(column(faulted, "detection_detected", False))
    delay = numeric(faulted, "detection_delay_s")[detected]
    bound = numeric(faulted, "detection_bound_s")[detected]
    both = delay.notna() & bound.notna() & (bound > 0)
    ratio = (delay[both] / bound[both]).to_numpy()
    out["detection"] = {
        "faulted_rows": int(len(faulted)),
        "inactive_fault_rows": int((numeric(fin, "fault_time_s").notna() & ~act).sum()),
        **{f"detected_{k}": v for k, v in _rate(int(detected.sum()), len(faulted)).items()},
        "delay_s": _q(delay),
        "ecdf": ecdf(delay),
        "vs_bound": {
            "n": int(both.sum()),
            "bound_s": _q(bound[both]),
            "ratio": _q(ratio),
            "excess_s": _q((delay[both] - bound[both]).to_numpy()),
            "faster_than_bound": (float((ratio < 1.0).mean()) if ratio.size else None),
        },
    }
    second = second_fault_active(fin)
    out["detection"]["second_fault_rows"] = int(second.sum())
    out["detection"]["second_fault_uncontrollable"] = int(
        (second & (fstatus == "uncontrollable")).sum()
    )
    m = confusion_matrix(fin, n_wheels)
    rows_f = m[1:, :] if n_wheels else m[:0]
    correct = int(np.trace(m[1:, 1:])) if n_wheels else 0
    out["isolation"] = {
        "labels": ["none", *[f"wheel {j}" for j in range(1, n_wheels + 1)]],
        "matrix": m.tolist(),
        "correct": _rate(correct, int(rows_f.sum())),
    }
    fa = numeric(fin, "detection_false_alarms").fillna(0)
    onset = numeric(fin, "fault_time_s")
    end = run_end_s(fin)
    healthy = end.where(~act, np.minimum(onset, end)).fillna(0).clip(lower=0)
    hours = float(healthy.sum()) / 3600.0
    out["false_alarms"] = {
        "total": int(fa.sum()),
        "rows_with_false_alarm": int((fa > 0).sum()),
        "fault_free_hours": hours,
        "per_hour": (float(fa.sum()) / hours) if hours > 0 else None,
    }
    out["tracking_rmse_m"] = _q(numeric(fin, "tracking_rmse_m"))
    fails = numeric(fin, "solver_failures").fillna(0)
    falls = numeric(fin, "solver_fallbacks").fillna(0)
    maxms = numeric(fin, "solver_max_ms").dropna()
    out["solver"] = {
        "steps": int(numeric(fin, "solver_steps").fillna(0).sum()),
        "median_ms": _q(numeric(fin, "solver_median_ms")),
        "p95_ms": _q(numeric(fin, "solver_p95_ms")),
        "max_ms": float(maxms.max()) if len(maxms) else None,
        "failures": int(fails.sum()),
        "fallbacks": int(falls.sum()),
        "rows_with_failure": int((fails > 0).sum()),
        "rows_with_fallback": int((falls > 0).sum()),
    }
    out["wall_time_s"] = {**_q(numeric(fin, "wall_time_s")),
                          "total": float(numeric(fin, "wall_time_s").fillna(0).sum())}
    return out


def summarize(
    df: pd.DataFrame,
    campaign: str | None = None,
    skipped_lines: Sequence[SkippedLine] = (),
) -> dict[str, Any]:
    """``summary.json``: campaign-wide counts and :func:`summarize_controller` per controller
    (and the journal's ``skipped_lines``, if any)."""
    skipped = [s.to_dict() for s in skipped_lines]
    if "controller" not in df.columns or df.empty:
        return {"campaign": campaign, "rows": 0, "runs": 0, "controllers": [],
                "per_controller": {}, "redraws": {"total": 0, "max": 0, "runs_with_redraws": 0},
                "journal_skipped_lines": skipped}
    nw = numeric(df, "n_wheels").dropna()
    if not len(nw):
        nw = numeric(df, "fault_wheel").dropna()
    n_wheels = int(nw.max()) if len(nw) else 0
    controllers = list(dict.fromkeys(df["controller"].astype(str)))
    redraw = numeric(df.drop_duplicates("run"), "redraws").fillna(0)
    return {
        "campaign": campaign if campaign is not None else _first(df, "campaign"),
        "scenario": _first(df, "scenario"),
        "rows": int(len(df)),
        "runs": int(df["run"].nunique()),
        "controllers": controllers,
        "n_wheels": n_wheels,
        "redraws": {"total": int(redraw.sum()), "max": int(redraw.max()) if len(redraw) else 0,
                    "runs_with_redraws": int((redraw > 0).sum())},
        "per_controller": {
            c: summarize_controller(df[df["controller"].astype(str) == c], n_wheels)
            for c in controllers
        },
        "journal_skipped_lines": skipped,
    }


def _first(df: pd.DataFrame, col: str) -> Any:
    if col not in df.columns or df.empty:
        return None
    v = df[col].iloc[0]
    return None if v is None or is_nan(v) else str(v)


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None or is_nan(x):
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def _share(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _pct_ci(r: dict[str, Any]) -> str:
    if not r or r.get("rate") is None:
        return "–"
    lo, hi = r["ci95"]
    return f"{100 * r['rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] ({r['k']}/{r['n']})"


def _notes(summary: dict[str, Any]) -> list[str]:
    """Paragraphs about what the table leaves out: skipped journal lines, second faults."""
    notes = []
    skipped = summary.get("journal_skipped_lines") or []
    if skipped:
        lines = ", ".join(f"{s['line']} ({s['reason']})" for s in skipped[:SHOWN_SKIPPED])
        more = f" and {len(skipped) - SHOWN_SKIPPED} more" if len(skipped) > SHOWN_SKIPPED else ""
        notes += [f"**{len(skipped)} damaged line(s) of `{JOURNAL}` were skipped**: line "
                  f"{lines}{more}. The rows they held, if any, were run again when the campaign "
                  "resumed.", ""]
    second = sum(s["detection"]["second_fault_rows"] for s in summary["per_controller"].values())
    if second:
        notes += [f"{second} rows had a second fault. Detection, delays and isolation are of "
                  "each row's first fault only (the detector names one wheel per row); the "
                  "second fault shows in how many of those runs stopped as `uncontrollable` "
                  "(row \"rows with a second fault\").", ""]
    return notes


def render_report(summary: dict[str, Any], figures: Sequence[str] = ()) -> str:
    """``report.md`` text of a summary."""
    pc = summary["per_controller"]
    names = list(pc)
    lines = [
        f"# Campaign {summary.get('campaign') or ''}".rstrip(),
        "",
        f"Scenario `{summary.get('scenario')}`, {summary['runs']} runs, {summary['rows']} rows "
        f"(run x controller). Sampled scenarios redrawn: {summary['redraws']['total']} times "
        f"over {summary['redraws']['runs_with_redraws']} runs (at most "
        f"{summary['redraws']['max']} for one run).",
        "",
        "Success and detection rates with 95 % Wilson intervals; delays in seconds; rows with "
        "status `error` are counted and left out of every other figure.",
        "",
        *_notes(summary),
        "| | " + " | ".join(f"`{c}`" for c in names) + " |",
        "|---|" + "---|" * len(names),
    ]

    def row(label: str, fn: Any) -> None:
        lines.append(f"| {label} | " + " | ".join(fn(pc[c]) for c in names) + " |")

    row("rows (errors)", lambda s: f"{s['rows']} ({s['errors']})")
    row("mission success", lambda s: _pct_ci(s["success"]))
    row("status", lambda s: ", ".join(f"{k} {v}" for k, v in s["status_counts"].items()) or "–")
    row("runs with a collision", lambda s: _pct_ci(s["collisions"]))
    row("... of them unavoidable", lambda s: str(s["collisions"].get("unavoidable_rows", 0)))
    row("min clearance p5 / median [m]", lambda s: (
        f"{_fmt(s['collisions']['min_clearance_m']['p05'])} / "
        f"{_fmt(s['collisions']['min_clearance_m']['median'])}"))
    row("waypoints reached (mean share)", lambda s: _fmt(s["waypoints_reached_fraction"]))
    row("time to goal median [s]", lambda s: _fmt(s["time_to_goal_s"]["median"]))
    row("faults detected", lambda s: _pct_ci({
        k.removeprefix("detected_"): v for k, v in s["detection"].items()
        if k.startswith("detected_")}))
    row("detection delay median / p95", lambda s: (
        f"{_fmt(s['detection']['delay_s']['median'])} / {_fmt(s['detection']['delay_s']['p95'])}"
    ))
    row("information bound median", lambda s: _fmt(s["detection"]["vs_bound"]["bound_s"]["median"]))
    row("delay / bound median / p95", lambda s: (
        f"{_fmt(s['detection']['vs_bound']['ratio']['median'])} / "
        f"{_fmt(s['detection']['vs_bound']['ratio']['p95'])}"))
    row("detected faster than the bound", lambda s: _share(
        s["detection"]["vs_bound"]["faster_than_bound"]))
    row("isolation correct", lambda s: _pct_ci(s["isolation"]["correct"]))
    if any(pc[c]["detection"]["second_fault_rows"] for c in names):
        row("rows with a second fault (stopped uncontrollable)", lambda s: (
            f"{s['detection']['second_fault_rows']} "
            f"({s['detection']['second_fault_uncontrollable']})"))
    row("false alarms (per fault-free hour)", lambda s: (
        f"{s['false_alarms']['total']} ({_fmt(s['false_alarms']['per_hour'])})"))
    row("tracking RMSE median / p95 [m]", lambda s: (
        f"{_fmt(s['tracking_rmse_m']['median'])} / {_fmt(s['tracking_rmse_m']['p95'])}"))
    row("solve time median of run medians [ms]", lambda s: _fmt(s["solver"]["median_ms"]["median"]))
    row("solve time p95 of run p95s [ms]", lambda s: _fmt(s["solver"]["p95_ms"]["p95"]))
    row("worst solve [ms]", lambda s: _fmt(s["solver"]["max_ms"]))
    row("solver failures / fallbacks", lambda s: (
        f"{s['solver']['failures']} / {s['solver']['fallbacks']} "
        f"({s['solver']['rows_with_failure']} / {s['solver']['rows_with_fallback']} runs)"))
    lines.append("")
    for c in names:
        iso = pc[c]["isolation"]
        lines += [f"## Isolation confusion matrix, `{c}`", "",
                  "rows: true failed wheel; columns: wheel the detector named", "",
                  "| true \\ detected | " + " | ".join(iso["labels"]) + " |",
                  "|---|" + "---|" * len(iso["labels"])]
        for label, counts in zip(iso["labels"], iso["matrix"], strict=True):
            lines.append(f"| {label} | " + " | ".join(str(v) for v in counts) + " |")
        lines.append("")
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{Path(f).stem}]({Path(f).name})" for f in figures]
        lines.append("")
    return "\n".join(lines)


#: ``progress(step, done, total)`` of :func:`build_report` and :func:`write_report`.
Progress = Callable[[str, int, int], None]


def write_report(
    df: pd.DataFrame,
    out_dir: str | Path,
    figures: bool = True,
    fmt: str = "png",
    campaign: str | None = None,
    skipped_lines: Sequence[SkippedLine] = (),
    progress: Progress | None = None,
) -> tuple[dict[str, Any], list[Path]]:
    """Write ``summary.json``, ``report.md`` and (optionally) the figures; return the summary.

    ``progress(step, done, total)`` is called before each step (statistics, figures, files).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    draw = figures and not df.empty and "controller" in df.columns
    steps = ["statistics", *(["figures"] if draw else []), "summary.json and report.md"]
    tell = progress or (lambda step, done, total: None)
    tell(steps[0], 0, len(steps))
    summary = summarize(df, campaign=campaign, skipped_lines=skipped_lines)
    fig_paths: list[Path] = []
    if draw and summary["rows"]:
        from omnifault.viz.campaign import save_campaign_figures

        tell("figures", 1, len(steps))
        fig_paths = save_campaign_figures(df, out, fmt=fmt)
    tell(steps[-1], len(steps) - 1, len(steps))
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "report.md").write_text(render_report(summary, [str(p) for p in fig_paths]) + "\n")
    tell("done", len(steps), len(steps))
    return summary, [out / "summary.json", out / "report.md", *fig_paths]


def build_report(
    path: str | Path,
    out_dir: str | Path | None = None,
    figures: bool = True,
    fmt: str = "png",
    progress: Progress | None = None,
) -> tuple[dict[str, Any], list[Path]]:
    """Rebuild summary, report and figures from a campaign directory's results file alone
    (and the damaged lines of its journal, which are reported).

    Raises ``ValueError`` with one line naming the file when there is nothing to read.
    """
    from omnifault.campaign.results import read_results

    p = Path(path)
    if progress is not None:
        progress("reading the results", 0, 1)
    df = read_results(p)
    journal = p / JOURNAL if p.is_dir() else p if p.suffix == ".jsonl" else None
    skipped: list[SkippedLine] = []
    if journal is not None and journal.is_file():
        try:
            skipped = Journal(journal).read().skipped
        except OSError:
            skipped = []  # read_results already said what it could not read
        if skipped:
            warnings.warn(describe_skipped(journal, skipped), CampaignWarning, stacklevel=2)
    target = Path(out_dir) if out_dir is not None else (p if p.is_dir() else p.parent)
    return write_report(df, target, figures=figures, fmt=fmt, skipped_lines=skipped,
                        progress=progress)
