"""Mission metrics computed from a run's arrays."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def distance_to_polyline(points: ArrayLike, polyline: ArrayLike) -> FloatArray:
    """Distance [m] from each point ``(K, 2+)`` to the polyline ``(W, 2)`` (segments joined)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
    poly = np.asarray(polyline, dtype=float)[:, :2]
    if poly.shape[0] == 1:
        return np.linalg.norm(pts - poly[0], axis=1)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    len2 = np.maximum(np.sum(ab**2, axis=1), 1e-300)
    ap = pts[:, None, :] - a[None, :, :]
    s = np.clip(np.sum(ap * ab[None], axis=2) / len2[None], 0.0, 1.0)
    closest = a[None] + s[..., None] * ab[None]
    return np.min(np.linalg.norm(pts[:, None, :] - closest, axis=2), axis=1)


def solver_summary(solve_ms: ArrayLike, statuses: Sequence[str]) -> dict[str, Any]:
    """``{steps, median_ms, p95_ms, max_ms, failures, fallbacks}`` of the solves that ran."""
    ms = np.asarray(solve_ms, dtype=float)
    ran = np.array([s not in ("skipped", "uncontrollable") for s in statuses], dtype=bool)
    ms = ms[ran] if ran.size else ms
    if ms.size == 0:
        return {"steps": 0, "median_ms": None, "p95_ms": None, "max_ms": None,
                "failures": 0, "fallbacks": 0}
    return {
        "steps": int(ms.size),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "max_ms": float(np.max(ms)),
        "failures": int(sum(s == "failed" for s in statuses)),
        "fallbacks": int(sum(s == "fallback" for s in statuses)),
    }


def rms(values: ArrayLike) -> float:
    v = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(v**2))) if v.size else float("nan")


def format_value(v: Any, digits: int = 2, missing: str = "–") -> str:
    """A metric for a table: floats to ``digits`` decimals, booleans as yes/no, None as
    ``missing``."""
    if v is None:
        return missing
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)
