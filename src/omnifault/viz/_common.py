"""Colours, labels, event times and input checks shared by the figures and the animation."""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import nullcontext
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import matplotlib as mpl
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from omnifault.sim.result import SimResult

#: The healthy robot's path is green, as in the paper's Fig. 4.
HEALTHY_COLOR = "#2ca02c"
#: Fault onset lines and the failed wheel in the animation.
FAULT_COLOR = "#d62728"
#: Detection lines and markers.
DETECT_COLOR = "#1a1a1a"
#: Waypoint crosses (red, as in the paper).
WAYPOINT_COLOR = "#c0392b"
REFERENCE_COLOR = "#7f7f7f"
OBSTACLE_FACE = "#9e9e9e"
OBSTACLE_EDGE = "#4d4d4d"
UNCONTROLLABLE_COLOR = "#000000"
#: Colour of wheel ``j`` (1-based) and of the mode "wheel j failed" in every figure.
WHEEL_COLORS = (
    "#1f77b4",
    "#ff7f0e",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#bcbd22",
    "#393b79",
)
#: Colours for hypotheses that are not "healthy" or a single wheel (e.g. double faults).
EXTRA_COLORS = ("#843c39", "#637939", "#7b4173", "#3182bd", "#e6550d", "#31a354")

#: Font sizes and line widths applied when a plotting function creates its own figure.
STYLE: dict[str, Any] = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 8.5,
    "legend.framealpha": 0.9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "svg.hashsalt": "omnifault",
    "svg.fonttype": "path",
}


def style_context(enabled: bool = True) -> Any:
    """``rc_context`` with :data:`STYLE` (a no-op context when ``enabled`` is false)."""
    return mpl.rc_context(cast(Any, STYLE)) if enabled else nullcontext()


def wheel_color(wheel: int) -> str:
    """Colour of 1-based ``wheel``."""
    return WHEEL_COLORS[(wheel - 1) % len(WHEEL_COLORS)]


def mode_color(mode: int) -> str:
    """Colour of a decided mode: 0 healthy, ``j`` wheel ``j`` failed, -1 uncontrollable."""
    if mode == 0:
        return HEALTHY_COLOR
    if mode < 0:
        return UNCONTROLLABLE_COLOR
    return wheel_color(mode)


def mode_label(mode: int) -> str:
    """Legend text of a decided mode."""
    if mode == 0:
        return "healthy"
    if mode < 0:
        return "uncontrollable (stopped)"
    return f"wheel {mode} failed"


_SINGLE_NUMBER = re.compile(r"^\D*?(\d+)\D*$")


def hypothesis_color(label: str, index: int) -> str:
    """Colour of a detector hypothesis, matching :func:`mode_color` where the label allows.

    ``"healthy"`` (or ``"mode 0"``) is green, a label naming exactly one number ``j`` (``"wheel 3
    failed"``, ``"mode 3"``) takes wheel ``j``'s colour, anything else an extra colour.
    """
    text = label.strip().lower()
    if "healthy" in text or "nominal" in text:
        return HEALTHY_COLOR
    m = _SINGLE_NUMBER.match(text)
    if m is not None:
        return mode_color(int(m.group(1)))
    return EXTRA_COLORS[index % len(EXTRA_COLORS)]


@dataclass(frozen=True)
class Event:
    """A fault onset or a detection, with the step it falls on."""

    time: float
    step: int
    wheel: int | None
    label: str


def step_at(t: NDArray[np.float64], time: float) -> int:
    """Index of the first step with ``t[k] >= time`` (the last step when none is)."""
    k = int(np.searchsorted(t, time - 1e-9, side="left"))
    return min(max(k, 0), t.shape[0] - 1)


def fault_events(result: SimResult) -> list[Event]:
    """One event per injected fault that starts within the run, in time order."""
    events = []
    t_end = float(result.t[-1])
    for f in sorted(result.faults, key=lambda f: f.time):
        if f.time > t_end + 0.5 * result.dt:
            continue
        kind = getattr(f.kind, "value", f.kind)
        events.append(
            Event(
                time=float(f.time),
                step=step_at(result.t, f.time),
                wheel=int(f.wheel),
                label=f"fault: wheel {f.wheel} {kind} ({f.time:.1f} s)",
            )
        )
    return events


def detection_event(result: SimResult) -> Event | None:
    """The detector's decision, from ``metrics.detection``.

    When detection does not apply (``detected`` is ``None``, the oracle), the first step whose
    ``decided_mode`` is not 0 is used; when it says ``detected: false`` there is no event.
    """
    det = result.metrics.detection
    time: float | None
    wheel: int | None
    if det.detected is None:
        nonzero = np.flatnonzero(np.asarray(result.decided_mode) != 0)
        if nonzero.size == 0:
            return None
        k = int(nonzero[0])
        time = float(result.t[k])
        mode = int(result.decided_mode[k])
        wheel = mode if mode > 0 else None
    else:
        if not det.detected or det.time_s is None:
            return None
        time = float(det.time_s)
        wheel = int(det.wheel) if det.wheel is not None else None
    what = f"wheel {wheel}" if wheel is not None else "fault"
    return Event(
        time=time,
        step=step_at(result.t, time),
        wheel=wheel,
        label=f"detected: {what} ({time:.1f} s)",
    )


def mark_events(ax: Axes, result: SimResult, legend: bool = True) -> None:
    """Vertical lines at the fault onsets (solid red) and the detection (dashed dark)."""
    for ev in fault_events(result):
        ax.axvline(
            ev.time,
            color=FAULT_COLOR,
            lw=1.2,
            ls="-",
            alpha=0.85,
            zorder=1.5,
            label=ev.label if legend else None,
        )
    det = detection_event(result)
    if det is not None:
        ax.axvline(
            det.time,
            color=DETECT_COLOR,
            lw=1.2,
            ls="--",
            alpha=0.85,
            zorder=1.5,
            label=det.label if legend else None,
        )


def mode_runs(modes: NDArray[np.int64]) -> Iterator[tuple[int, int, int]]:
    """``(start, stop, mode)`` of each maximal run of equal entries (``stop`` exclusive)."""
    modes = np.asarray(modes)
    if modes.size == 0:
        return
    change = np.flatnonzero(np.diff(modes) != 0) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [modes.size]])
    for a, b in zip(starts, stops, strict=True):
        yield int(a), int(b), int(modes[a])


def reference_path(result: SimResult) -> NDArray[np.float64]:
    """The polyline start -> waypoints, ``(M + 1, 2)`` [m]."""
    start = np.asarray(result.start, dtype=float).reshape(-1)[:2]
    wps = np.asarray(result.waypoints, dtype=float).reshape(-1, np.shape(result.waypoints)[-1])
    return np.vstack([start[None, :], wps[:, :2]])


def check_result(result: SimResult) -> None:
    """Refuse a result that cannot be drawn, naming the field (its own invariants, and at least
    one step)."""
    result.check()
    if result.n_steps < 1:
        raise ValueError("SimResult has no steps to draw (the mission ended at its start)")


def predicted_horizon(result: SimResult, k: int) -> NDArray[np.float64] | None:
    """Finite ``(N + 1, 2)`` predicted positions at step ``k``, or ``None`` when unavailable."""
    pred = getattr(result, "predicted", None)
    if pred is None:
        return None
    pred = np.asarray(pred)
    if pred.ndim != 3 or pred.shape[0] <= k or pred.shape[1] == 0 or pred.shape[2] < 2:
        return None
    xy = pred[k, :, :2]
    ok = np.all(np.isfinite(xy), axis=1)
    if not np.any(ok):
        return None
    return np.asarray(xy[ok], dtype=float)


def wheel_colors(result: SimResult, k: int, healthy: str = "#333333") -> list[str]:
    """Colour of each wheel at step ``k``: :data:`FAULT_COLOR` once its fault has begun.

    A wheel counts as failed from the first step ``k`` with ``t[k] >= fault.time`` (any fault
    kind: locked, stuck, partial or free).
    """
    n = result.params.n_wheels
    t_k = float(result.t[k])
    colors = [healthy] * n
    for f in result.faults:
        if 1 <= f.wheel <= n and t_k >= f.time - 1e-9:
            colors[f.wheel - 1] = FAULT_COLOR
    return colors
