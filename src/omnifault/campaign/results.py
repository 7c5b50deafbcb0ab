"""Campaign results: the append-only journal, the results table and how rows are compared.

Files in a campaign directory:

``journal.jsonl``
    One JSON record per finished (run, controller), appended and flushed to disk (``fsync``) the
    moment it arrives: the source of truth, and what a re-run reads to resume. Each record
    carries its campaign's fingerprint. A line torn by a crash while being written is cut on
    the next start; a damaged line elsewhere is skipped and reported, never the rows around it
    (:mod:`omnifault.campaign.journal`).
``results.parquet`` and ``results.csv``
    The table (one row per (run, controller), sorted by run then controller), rewritten
    atomically from the journal at checkpoints and when the campaign stops for any reason.
``campaign.json``
    The campaign file as validated, the base scenario and its fingerprint. Resuming into a
    directory that holds another campaign is refused, whether ``campaign.json`` or the
    journal's records say so (:mod:`omnifault.campaign.directory`).

Columns: ``run, controller, seed, redraws, status, error``, the sampled parameters as
``param.<path>`` (lists and mappings flattened to their leaves, e.g. ``param.start[0]``,
``param.obstacles[1].x``), every metric of ``metrics.json`` (nested ones flattened with ``_``:
``detection_delay_s``, ``solver_median_ms``; the first fault as ``fault_wheel``,
``fault_time_s``, ``fault_kind``), then ``n_wheels, dt, worker, elapsed_s, cpu_s`` (where the
row ran, its wall and CPU seconds) and JSON columns
``params_json``, ``metrics_json`` (the run's exact ``metrics.json``), ``path_xy`` (decimated
driven path), ``layout_json`` (start, waypoints, obstacles, footprint of the sampled scenario)
and ``error_detail`` (traceback).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from omnifault.campaign.journal import JOURNAL, Journal
from omnifault.config import RobotConfig
from omnifault.sim.result import TIMING_FIELDS
from omnifault.sim.table import is_scalar, metrics_columns

#: Metrics that are measured wall-clock times: they differ between two executions of the same
#: run and are left out when runs are compared for identity.
MEASURED_METRICS: tuple[str, ...] = TIMING_FIELDS
#: Table columns that record where or how fast a row ran (not what it computed).
MEASURED_COLUMNS: tuple[str, ...] = (
    "wall_time_s", "solver_median_ms", "solver_p95_ms", "solver_max_ms", "worker", "elapsed_s",
    "cpu_s", "error_detail",
)
KEY_COLUMNS: tuple[str, ...] = ("run", "controller", "seed", "redraws", "status", "error")

RESULTS_PARQUET = "results.parquet"
RESULTS_CSV = "results.csv"


def layout_of(scenario: dict[str, Any] | None) -> dict[str, Any] | None:
    """The map of a scenario mapping: start, waypoints, obstacles, footprint radius."""
    if scenario is None:
        return None
    return {
        "start": scenario.get("start"),
        "waypoints": scenario.get("waypoints"),
        "obstacles": scenario.get("obstacles"),
        "footprint_radius": (scenario.get("robot") or {}).get("footprint_radius"),
    }


def make_record(
    campaign_name: str,
    scenario_name: str,
    sample: Any,
    outcome: dict[str, Any],
    fingerprint: str | None = None,
) -> dict[str, Any]:
    """Join a run's sample (parameters, redraws, scenario) with a worker's outcome; the record
    carries the campaign's ``fingerprint`` (the journal's proof of which campaign it is)."""
    sc = sample.scenario
    return {
        "campaign": campaign_name,
        "fingerprint": fingerprint,
        "scenario": scenario_name,
        "run": int(sample.run),
        "controller": outcome["controller"],
        "seed": int(sample.seed),
        "redraws": int(sample.redraws),
        "status": outcome["status"],
        "error": outcome.get("error"),
        "params": sample.params,
        "metrics": outcome.get("metrics"),
        "path_xy": outcome.get("path_xy"),
        "layout": layout_of(sc),
        "n_wheels": RobotConfig.model_validate(sc["robot"]).n_wheels if sc else None,
        "dt": sc["dt"] if sc else None,
        "worker": outcome.get("worker"),
        "elapsed_s": outcome.get("elapsed_s"),
        "cpu_s": outcome.get("cpu_s"),
        "error_detail": outcome.get("error_detail"),
    }


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if is_scalar(value):
        out[prefix] = value
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _flatten(f"{prefix}[{i}]", v, out)
    elif isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}", v, out)
    else:
        out[prefix] = json.dumps(value, default=str)


def record_to_row(rec: dict[str, Any]) -> dict[str, Any]:
    """One flat table row from a journal record (see the module docstring for the columns)."""
    row: dict[str, Any] = {k: rec.get(k) for k in KEY_COLUMNS}
    row["scenario"] = rec.get("scenario")
    row["campaign"] = rec.get("campaign")
    for path, value in (rec.get("params") or {}).items():
        _flatten(f"param.{path}", value, row)
    m = rec.get("metrics") or {}
    row.update(metrics_columns(m))
    row["n_wheels"] = rec.get("n_wheels")
    row["dt"] = rec.get("dt")
    row["worker"] = rec.get("worker")
    row["elapsed_s"] = rec.get("elapsed_s")
    row["cpu_s"] = rec.get("cpu_s")
    row["params_json"] = json.dumps(rec.get("params") or {})
    row["metrics_json"] = json.dumps(m) if rec.get("metrics") is not None else None
    row["path_xy"] = json.dumps(rec["path_xy"]) if rec.get("path_xy") is not None else None
    row["layout_json"] = json.dumps(rec["layout"]) if rec.get("layout") is not None else None
    row["error_detail"] = rec.get("error_detail")
    return row


def latest_records(
    records: Iterable[dict[str, Any]], runs: int | None = None
) -> list[dict[str, Any]]:
    """The last record of every (run, controller), optionally only runs ``< runs``."""
    last: dict[tuple[int, str], dict[str, Any]] = {}
    for r in records:
        if runs is not None and r["run"] >= runs:
            continue
        last[(r["run"], r["controller"])] = r
    return list(last.values())


def records_to_frame(
    records: Sequence[dict[str, Any]], controllers: Sequence[str] | None = None
) -> pd.DataFrame:
    """The results table: one row per record, sorted by run then controller order."""
    rows = [record_to_row(r) for r in records]
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=[*KEY_COLUMNS, "scenario"])
    order = list(controllers) if controllers else sorted(df["controller"].unique())
    rank = {c: i for i, c in enumerate(order)}
    df["_c"] = df["controller"].map(lambda c: rank.get(c, len(rank)))
    df = df.sort_values(["run", "_c", "controller"], kind="stable").drop(columns="_c")
    df = df.reset_index(drop=True)
    front = [c for c in (*KEY_COLUMNS, "scenario", "campaign") if c in df.columns]
    params = [c for c in df.columns if c.startswith("param.")]
    tail = [
        c for c in ("n_wheels", "dt", "worker", "elapsed_s", "cpu_s", "params_json", "metrics_json",
                    "path_xy", "layout_json", "error_detail") if c in df.columns
    ]
    rest = [c for c in df.columns if c not in front and c not in params and c not in tail]
    return _arrow_safe(df[front + params + rest + tail])


def _arrow_safe(df: pd.DataFrame) -> pd.DataFrame:
    """Columns holding mixed Python types are stored as JSON text (Parquet needs one type)."""
    for c in df.columns:
        if df[c].dtype != object:
            continue
        kinds = {type(v) for v in df[c] if v is not None and not _nan(v)}
        if len(kinds) > 1 and not kinds <= {int, float}:
            df[c] = [None if v is None or _nan(v) else json.dumps(v) for v in df[c]]
    return df


def _nan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


def write_tables(df: pd.DataFrame, out_dir: str | Path) -> list[Path]:
    """Write ``results.parquet`` and ``results.csv`` atomically (temporary file + rename)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, writer in (
        (RESULTS_PARQUET, lambda p: df.to_parquet(p, index=False, engine="pyarrow")),
        (RESULTS_CSV, lambda p: df.to_csv(p, index=False)),
    ):
        final = out / name
        tmp = out / f".{name}.tmp"
        writer(tmp)
        os.replace(tmp, final)
        paths.append(final)
    return paths


def read_results(path: str | Path) -> pd.DataFrame:
    """The results table of a campaign directory (or a results.parquet / .csv / .jsonl file).

    In a directory the first readable of ``results.parquet``, ``results.csv`` and
    ``journal.jsonl`` is used; one that cannot be read is passed over with a
    :class:`~omnifault.campaign.spec.CampaignWarning` naming it. Raises ``ValueError`` (one
    line naming the file) when nothing can be read.
    """
    p = Path(path)
    if p.is_dir():
        found = [p / n for n in (RESULTS_PARQUET, RESULTS_CSV, JOURNAL) if (p / n).is_file()]
        if not found:
            raise ValueError(
                f"{str(p)!r} holds no results ({RESULTS_PARQUET}, {RESULTS_CSV} or {JOURNAL})"
            )
        problems: list[str] = []
        for f in found:
            try:
                df = read_results(f)
            except ValueError as err:
                problems.append(str(err))
                continue
            if problems:
                from omnifault.campaign.spec import CampaignWarning

                warnings.warn(f"{'; '.join(problems)}; read {f.name} instead", CampaignWarning,
                              stacklevel=2)
            return df
        raise ValueError("; ".join(problems))
    if not p.is_file():
        raise ValueError(f"results file {str(p)!r} does not exist")
    if p.suffix == ".jsonl":
        return records_to_frame(latest_records(_journal_records(p)))
    if p.suffix not in (".parquet", ".csv"):
        raise ValueError(f"results file {str(p)!r}: expected .parquet, .csv or .jsonl")
    from pyarrow import ArrowException

    try:
        df = pd.read_parquet(p, engine="pyarrow") if p.suffix == ".parquet" else pd.read_csv(p)
    except (OSError, ValueError, ArrowException) as err:
        reason = " ".join(str(err).split()) or type(err).__name__
        raise ValueError(f"results file {str(p)!r} cannot be read: {reason}") from None
    missing = [c for c in ("run", "controller") if c not in df.columns]
    if missing and not df.empty:
        raise ValueError(
            f"results file {str(p)!r} is not a campaign results table (no "
            f"{' or '.join(map(repr, missing))} column)"
        )
    return df


def _journal_records(path: Path) -> list[dict[str, Any]]:
    try:
        return Journal(path).read().records
    except OSError as err:
        raise ValueError(f"{str(path)!r} cannot be read: {err.strerror or err}") from None


def row_metrics(df: pd.DataFrame, run: int, controller: str) -> dict[str, Any] | None:
    """The exact ``metrics.json`` a campaign recorded for (run, controller), or ``None``."""
    sel = df[(df["run"] == run) & (df["controller"] == controller)]
    if sel.empty:
        return None
    text = sel.iloc[0]["metrics_json"]
    if not isinstance(text, str):
        return None
    return json.loads(text)


def _drop(d: dict[str, Any], dotted: Sequence[str]) -> dict[str, Any]:
    out = json.loads(json.dumps(d))
    for key in dotted:
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.get(p) if isinstance(node, dict) else None
            if node is None:
                break
        if isinstance(node, dict):
            node.pop(parts[-1], None)
    return out


def _same(a: Any, b: Any) -> bool:
    if _nan(a) and _nan(b):
        return True
    return a == b


def compare_metrics(
    a: dict[str, Any], b: dict[str, Any], ignore: Sequence[str] = MEASURED_METRICS
) -> list[str]:
    """Differences between two ``metrics.json`` dicts, leaving out the measured ``ignore`` keys.

    Returns an empty list when they are identical (NaN equals NaN).
    """
    fa: dict[str, Any] = {}
    fb: dict[str, Any] = {}
    _flatten("", _drop(a, ignore), fa)
    _flatten("", _drop(b, ignore), fb)
    diffs = []
    for k in sorted(set(fa) | set(fb)):
        name = k.lstrip(".")
        if k not in fa or k not in fb:
            diffs.append(f"{name}: only in {'first' if k in fa else 'second'}")
        elif not _same(fa[k], fb[k]):
            diffs.append(f"{name}: {fa[k]!r} != {fb[k]!r}")
    return diffs


def compare_results(
    a: pd.DataFrame, b: pd.DataFrame, ignore: Sequence[str] = MEASURED_COLUMNS
) -> list[str]:
    """Differences between two results tables, leaving out measured columns.

    ``metrics_json`` is compared with :func:`compare_metrics` (so its timings are left out too).
    Returns an empty list when the tables hold the same rows and values.
    """
    diffs: list[str] = []
    ca = [c for c in a.columns if c not in ignore]
    cb = [c for c in b.columns if c not in ignore]
    if set(ca) != set(cb):
        diffs.append(f"columns differ: {sorted(set(ca) ^ set(cb))}")
    if len(a) != len(b):
        diffs.append(f"row counts differ: {len(a)} != {len(b)}")
        return diffs
    ka = list(zip(a["run"], a["controller"], strict=True))
    kb = list(zip(b["run"], b["controller"], strict=True))
    if ka != kb:
        diffs.append("rows are not the same (run, controller) pairs in the same order")
        return diffs
    for c in sorted(set(ca) & set(cb)):
        for i, (x, y) in enumerate(zip(a[c], b[c], strict=True)):
            if c == "metrics_json" and isinstance(x, str) and isinstance(y, str):
                d = compare_metrics(json.loads(x), json.loads(y))
                if d:
                    diffs.append(f"row {i} ({ka[i]}): metrics_json: {d[:3]}")
                continue
            if _missing(x) and _missing(y):
                continue
            if not _same(x, y):
                diffs.append(f"row {i} ({ka[i]}): {c}: {x!r} != {y!r}")
    return diffs


def _missing(v: Any) -> bool:
    return v is None or _nan(v) or v is pd.NA
