"""Tables of mission metrics: one flat row per run, and robust access to their columns.

A row holds every metric of ``metrics.json``, nested ones flattened with ``_``
(``detection_delay_s``, ``solver_median_ms``), the first fault as ``fault_wheel``,
``fault_time_s``, ``fault_kind`` (all of them as ``faults_json``, their number as ``n_faults``).
Campaign tables (:mod:`omnifault.campaign.results`) add their own keys; the statistics and the
figures read the columns through :func:`column`, :func:`numeric` and :func:`truthy`, which
tolerate a missing column and the string forms a CSV round trip gives.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pandas as pd

#: Metric keys that identify a row rather than measure it (kept under their own columns).
IDENTITY_KEYS: tuple[str, ...] = ("seed", "controller", "status", "scenario")


def is_scalar(v: Any) -> bool:
    """A value a table cell holds as it is."""
    return v is None or isinstance(v, str | int | float | bool)


def metrics_columns(metrics: dict[str, Any]) -> dict[str, Any]:
    """The flat columns of one ``metrics.json`` mapping (identity keys left out)."""
    row: dict[str, Any] = {}
    for k, v in metrics.items():
        if k in IDENTITY_KEYS:
            continue
        if k == "faults" and isinstance(v, list):
            row["n_faults"] = len(v)
            first = v[0] if v else {}
            row["fault_wheel"] = first.get("wheel")
            row["fault_time_s"] = first.get("time_s")
            row["fault_kind"] = first.get("kind")
            row["faults_json"] = json.dumps(v)
        elif isinstance(v, dict):
            for k2, v2 in v.items():
                row[f"{k}_{k2}"] = v2 if is_scalar(v2) else json.dumps(v2)
        elif isinstance(v, list):
            row[f"{k}_json"] = json.dumps(v)
        else:
            row[k] = v
    return row


def is_nan(x: Any) -> bool:
    """NaN (numpy or float); False for anything that is not a number."""
    try:
        return bool(np.isnan(x))
    except TypeError:
        return False


def column(df: pd.DataFrame, name: str, default: Any = np.nan) -> pd.Series:
    """Column ``name``, or ``default`` in every row when the table has no such column."""
    if name in df.columns:
        return df[name]
    return pd.Series([default] * len(df), index=df.index, dtype=object)


def numeric(df: pd.DataFrame, name: str) -> pd.Series:
    """Column ``name`` as numbers (NaN where missing or not a number)."""
    return pd.to_numeric(column(df, name), errors="coerce")


def truthy(s: pd.Series) -> pd.Series:
    """Booleans of a column that may hold bools, None/NaN or the strings of a CSV."""

    def one(v: Any) -> bool:
        if isinstance(v, str):
            return v.strip().lower() == "true"
        if v is None or is_nan(v):
            return False
        return bool(v)

    return s.map(one).astype(bool)


def run_end_s(df: pd.DataFrame) -> pd.Series:
    """End time of each row [s]: time to goal if completed, else solver steps x dt."""
    ttg = numeric(df, "time_to_goal_s")
    steps_end = numeric(df, "solver_steps") * numeric(df, "dt")
    return ttg.where(ttg.notna(), steps_end)


def active_fault(df: pd.DataFrame) -> pd.Series:
    """Rows whose first fault's onset comes before the end of the run."""
    onset = numeric(df, "fault_time_s")
    end = run_end_s(df)
    return onset.notna() & (end.isna() | (onset < end))
