"""What runs on a worker: one task (scenario dict, controller, seed) in, one outcome dict out.

Only plain data crosses the process (or network) boundary: the task is
``{"run", "controller", "seed", "scenario", "path_points"}`` and the outcome is
``{"run", "controller", "seed", "status", "metrics", "path_xy", "error", "error_detail",
"worker", "elapsed_s"}``. Compiled solvers live in the worker: :func:`run_simulation` keeps one
:class:`omnifault.sim.Simulator` per worker thread, so the NMPC is built once per worker and
reused for every run it executes.

A *run function* ``run_fn(scenario: dict, controller: str, seed: int)`` returns either an
object with ``metrics`` (a :class:`omnifault.sim.MissionMetrics` or a dict) and optionally a
``q_true`` ``(K, >=2)`` array of true poses, kept decimated for the trajectory figure (such as
:class:`omnifault.sim.SimResult`), or the metrics dict itself. It must be importable by name on
the workers (a module-level function or a :func:`functools.partial` of one).
"""

from __future__ import annotations

import json
import math
import os
import socket
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

#: Environment that pins BLAS / OpenMP pools to one thread; set before a worker imports numpy.
THREAD_ENV: dict[str, str] = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "BLIS_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
}

RunFn = Callable[[dict[str, Any], str, int], Any]

_local = threading.local()


def _simulator() -> Any:
    sim = getattr(_local, "simulator", None)
    if sim is None:
        from omnifault.sim import Simulator

        sim = Simulator()
        _local.simulator = sim
    return sim


def run_simulation(scenario: dict[str, Any], controller: str, seed: int) -> Any:
    """The default run function: this worker thread's :class:`~omnifault.sim.Simulator`
    (with the information bound on the detection delay, which the campaign statistics use)."""
    return _simulator().run(scenario, controller=controller, seed=seed, bound=True)


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _plain(obj: Any) -> Any:
    """JSON-safe copy with numpy scalars and arrays turned into Python values."""

    def default(o: Any) -> Any:
        if hasattr(o, "tolist"):
            return o.tolist()
        if hasattr(o, "item"):
            return o.item()
        if hasattr(o, "value"):  # enums
            return o.value
        raise TypeError(f"{type(o).__name__} is not JSON serialisable")

    return json.loads(json.dumps(obj, default=default))


def decimate_path(q: Any, points: int) -> list[list[float]]:
    """At most ``points`` ``[x, y]`` rows of ``q`` (first and last kept), rounded to 0.1 mm."""
    import numpy as np

    a = np.asarray(q, dtype=float)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] < 2:
        return []
    k = a.shape[0]
    idx = np.unique(np.linspace(0, k - 1, min(k, points)).round().astype(int))
    return [[round(float(x), 4), round(float(y), 4)] for x, y in a[idx, :2]]


def execute_task(task: dict[str, Any], run_fn: RunFn | None = None) -> dict[str, Any]:
    """Run one task; an exception becomes an outcome with status ``error`` and the message."""
    fn = run_simulation if run_fn is None else run_fn
    t0 = time.perf_counter()
    c0 = time.process_time()
    out: dict[str, Any] = {
        "run": task["run"], "controller": task["controller"], "seed": task["seed"],
        "status": "error", "metrics": None, "path_xy": None, "error": None,
        "error_detail": None, "worker": worker_id(),
    }
    try:
        result = fn(task["scenario"], task["controller"], task["seed"])
        metrics: Any = result if isinstance(result, dict) else getattr(result, "metrics", None)
        if hasattr(metrics, "to_dict"):
            metrics = metrics.to_dict()
        if not isinstance(metrics, dict) or "status" not in metrics:
            raise TypeError(
                f"the run function returned {type(result).__name__} without a metrics dict "
                "holding 'status'"
            )
        out["metrics"] = _plain(metrics)
        out["status"] = str(metrics["status"])
        points = int(task.get("path_points") or 0)
        q = getattr(result, "q_true", None)
        if points and q is not None:
            out["path_xy"] = decimate_path(q, points)
    except Exception as err:  # noqa: BLE001 - every failure of a run becomes a row
        out["status"] = "error"
        out["metrics"] = None
        out["error"] = f"{type(err).__name__}: {err}"
        out["error_detail"] = traceback.format_exc(limit=20)
    out["elapsed_s"] = time.perf_counter() - t0
    # CPU time of this process over the run: well below elapsed_s when the core was shared
    out["cpu_s"] = time.process_time() - c0
    return out


def is_nan(x: Any) -> bool:
    return isinstance(x, float) and math.isnan(x)
