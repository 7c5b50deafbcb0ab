"""Figures of one closed-loop run (the paper's Fig. 4-6, made better) and of several runs.

Every ``plot_*`` function draws into the axes it is given, or into a new pyplot figure when
``ax`` is ``None``, and returns the axes. :func:`save_figures` builds its own
:class:`matplotlib.figure.Figure` objects (never registered with pyplot, so nothing is left
open) and renders PNG with Agg.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from matplotlib.transforms import blended_transform_factory

from omnifault.viz._common import (
    DETECT_COLOR,
    FAULT_COLOR,
    HEALTHY_COLOR,
    OBSTACLE_EDGE,
    OBSTACLE_FACE,
    REFERENCE_COLOR,
    WAYPOINT_COLOR,
    check_result,
    detection_event,
    fault_events,
    hypothesis_color,
    mark_events,
    mode_color,
    mode_label,
    mode_runs,
    reference_path,
    style_context,
    wheel_color,
    wheel_colors,
)
from omnifault.viz._movers import draw_movers
from omnifault.viz._robot import RobotGlyph

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from omnifault.sim.result import SimResult

#: Formats :func:`save_figures` writes.
FORMATS = ("png", "svg", "pdf")
#: PNG resolution [dots per inch].
PNG_DPI = 150
#: Path colours of :func:`plot_comparison`, one per run (no green or red: those mean healthy
#: and fault in the other figures).
COMPARE_COLORS = (
    "#1f77b4",
    "#ff7f0e",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#bcbd22",
    "#7f7f7f",
    "#393b79",
)
#: Line styles cycled with the colours so that coinciding paths stay distinguishable.
COMPARE_STYLES = ("-", "--", "-.", ":")


def _subplots(nrows: int, figsize: tuple[float, float], sharex: bool = True) -> Any:
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(nrows, 1, figsize=figsize, sharex=sharex, layout="constrained")
    return fig, axs


def _axes_list(ax: Any, n: int, field: str) -> list[Axes]:
    axs = list(np.asarray(ax, dtype=object).ravel())
    if len(axs) != n:
        raise ValueError(f"{field} needs {n} Axes (one per panel), got {len(axs)}")
    return axs


def _title(result: SimResult) -> str:
    return f"{result.scenario_name}: {result.controller} ({result.status})"


def _draw_map(ax: Axes, result: SimResult, legend: bool = True, movers: bool = True) -> None:
    """Obstacles with their footprint-inflated outline, reference polyline, numbered waypoints;
    the moving obstacles' faded trails (``movers``; the animation moves them itself)."""
    fp = float(result.footprint_radius)
    static = [o for o in result.obstacles if not o.moving]
    if movers:
        draw_movers(ax, result, legend)
    for i, o in enumerate(static):
        ax.add_patch(
            Circle(
                (o.x, o.y),
                o.radius,
                facecolor=OBSTACLE_FACE,
                edgecolor=OBSTACLE_EDGE,
                alpha=0.75,
                lw=1.0,
                zorder=1,
                label="obstacle" if legend and i == 0 else None,
            )
        )
        if fp > 0:
            ax.add_patch(
                Circle(
                    (o.x, o.y),
                    o.radius + fp,
                    fill=False,
                    edgecolor=OBSTACLE_EDGE,
                    ls="--",
                    lw=1.0,
                    zorder=1,
                    label=f"obstacle + footprint ({fp:.2f} m)" if legend and i == 0 else None,
                )
            )
    ref = reference_path(result)
    ax.plot(
        ref[:, 0],
        ref[:, 1],
        color=REFERENCE_COLOR,
        ls="--",
        lw=1.2,
        zorder=2,
        label="reference path" if legend else None,
    )
    wps = ref[1:]
    tol = result.scenario.get("waypoint_tolerance") if isinstance(result.scenario, dict) else None
    if isinstance(tol, int | float) and math.isfinite(tol) and tol > 0:
        for w in wps:
            ax.add_patch(
                Circle(
                    (w[0], w[1]),
                    float(tol),
                    fill=False,
                    edgecolor=WAYPOINT_COLOR,
                    ls=":",
                    lw=0.8,
                    alpha=0.8,
                    zorder=2,
                )
            )
    ax.plot(
        wps[:, 0],
        wps[:, 1],
        ls="none",
        marker="x",
        ms=9,
        mew=2.2,
        color=WAYPOINT_COLOR,
        zorder=7,
        label="waypoints" if legend else None,
    )
    for i, w in enumerate(wps):
        ax.annotate(
            str(i + 1),
            (w[0], w[1]),
            xytext=(6, 6),
            textcoords="offset points",
            color=WAYPOINT_COLOR,
            fontsize=10,
            fontweight="bold",
            zorder=8,
        )


def _finish_map(ax: Axes) -> None:
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.06)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def plot_trajectory(result: SimResult, ax: Axes | None = None, *, robot: bool = True) -> Axes:
    """Map of one run (paper Fig. 4 and 6).

    Draws the reference polyline start -> waypoints, the numbered waypoints (red crosses), the
    obstacles with their footprint-inflated outline (dashed, radius + ``footprint_radius``), the
    driven (true) path coloured by the detector's decided mode, the stretches where the
    navigator probed a blind wheel (a wide pale band under the path), the fault onset (star)
    and the detection (diamond) on the path, and (``robot=True``) the robot body at start and
    end.

    Parameters
    ----------
    result : SimResult
        The run.
    ax : Axes, optional
        Target axes; a new figure when omitted.
    robot : bool
        Draw the body with its wheels at the first and last pose (failed wheels in red).

    Returns
    -------
    Axes
    """
    check_result(result)
    with style_context(ax is None):
        if ax is None:
            _, ax = _subplots(1, (7.0, 6.0))
        assert ax is not None
        _draw_map(ax, result)
        q = np.asarray(result.q_true, dtype=float)
        K = q.shape[0]
        seen: set[int] = set()
        for a, b, m in mode_runs(np.asarray(result.decided_mode)):
            stop = min(b + 1, K)  # join each run to the next one's first point
            ax.plot(
                q[a:stop, 0],
                q[a:stop, 1],
                color=mode_color(m),
                lw=2.2,
                solid_capstyle="round",
                zorder=4,
                label=None if m in seen else f"path: {mode_label(m)}",
            )
            seen.add(m)
        _mark_probing(ax, result, q)
        for ev in fault_events(result):
            ax.plot(
                q[ev.step, 0],
                q[ev.step, 1],
                ls="none",
                marker="*",
                ms=15,
                color=FAULT_COLOR,
                mec="white",
                mew=0.8,
                zorder=9,
                label=ev.label,
            )
        det = detection_event(result)
        if det is not None:
            ax.plot(
                q[det.step, 0],
                q[det.step, 1],
                ls="none",
                marker="D",
                ms=8,
                color=DETECT_COLOR,
                mec="white",
                mew=0.8,
                zorder=9,
                label=det.label,
            )
        if robot:
            RobotGlyph(ax, result.params, q[0], alpha=0.9, zorder=5)
            RobotGlyph(ax, result.params, q[-1], alpha=0.9, zorder=5).update(
                q[-1], wheel_colors(result, K - 1)
            )
            L = result.params.body_radius
            together = float(np.hypot(*(q[-1, :2] - q[0, :2]))) < 3.0 * L
            ends = [("start / end", q[0])] if together else [("start", q[0]), ("end", q[-1])]
            for text, qq in ends:
                ax.annotate(text, (qq[0], qq[1] - 1.3 * L), xytext=(0, -2),
                            textcoords="offset points", ha="center", va="top", fontsize=8,
                            color="0.25")  # fmt: skip
        _finish_map(ax)
        ax.set_title(_title(result))
        ax.legend(loc="best", fontsize=8)
    return ax


def plot_wheel_speeds(result: SimResult, ax: Any = None) -> np.ndarray:
    """Commanded (dashed) vs actual (solid) wheel speeds, one panel per wheel (paper Fig. 5).

    Fault onsets (solid red) and the detection (dashed) are vertical lines; the dotted lines are
    the wheel speed limits. Speeds are drawn as held over each step (zero-order hold).

    Parameters
    ----------
    result : SimResult
    ax : sequence of Axes, optional
        ``n_wheels`` axes; a new figure when omitted.

    Returns
    -------
    numpy.ndarray of Axes, shape (n_wheels,)
    """
    check_result(result)
    n = result.params.n_wheels
    with style_context(ax is None):
        if ax is None:
            _, axs_arr = _subplots(n, (8.0, 1.65 * n + 1.1))
            axs = list(np.atleast_1d(axs_arr))
        else:
            axs = _axes_list(ax, n, "plot_wheel_speeds ax")
        t = np.asarray(result.t, dtype=float)
        cmd = np.asarray(result.omega_cmd, dtype=float)
        act = np.asarray(result.omega_actual, dtype=float)
        wmax = float(result.params.max_wheel_speed)
        faults = {f.wheel: f for f in result.faults}
        for j, a in enumerate(axs):
            c = wheel_color(j + 1)
            a.plot(t, cmd[:, j], color=c, ls="--", lw=1.1, alpha=0.75, drawstyle="steps-post",
                   label="commanded")  # fmt: skip
            a.plot(t, act[:, j], color=c, lw=1.7, drawstyle="steps-post", label="actual")
            peak = max(np.nanmax(np.abs(cmd)), np.nanmax(np.abs(act)))
            if peak > 0.5 * wmax:  # limits in view only where the speeds come near them
                for s in (-1.0, 1.0):
                    a.axhline(s * wmax, color="0.55", ls=":", lw=0.9,
                              label=f"limit ±{wmax:g} rad/s" if s > 0 else None)  # fmt: skip
            a.axhline(0.0, color="0.3", lw=0.6, zorder=1)
            mark_events(a, result, legend=j == 0)
            title = f"wheel {j + 1}"
            f = faults.get(j + 1)
            if f is not None:
                kind = getattr(f.kind, "value", f.kind)
                title += f": {kind} from {f.time:.1f} s"
            a.set_title(title, loc="left", fontsize=10)
            a.set_ylabel(rf"$\omega_{{{j + 1}}}$ [rad/s]")
            if j == 0:
                a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                         borderaxespad=0.0)  # fmt: skip
            a.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + result.dt)
        axs[-1].set_xlabel("t [s]")
        axs[0].figure.suptitle(f"Wheel speeds: {_title(result)}", fontsize=11)
    return np.array(axs, dtype=object)


def plot_mode_probabilities(result: SimResult, ax: Axes | None = None) -> Axes:
    """Detector mode probabilities over time, one line per hypothesis.

    Colours match the path colours of :func:`plot_trajectory` (healthy green, wheel ``j`` in
    wheel ``j``'s colour). Fault onsets and the detection are vertical lines; the decision
    history (``detection.decisions``) is marked on the top edge: a triangle for each decision
    (first or second fault), a circle for each withdrawn one (recovered).
    """
    check_result(result)
    with style_context(ax is None):
        if ax is None:
            _, ax = _subplots(1, (8.0, 3.6))
        assert ax is not None
        t = np.asarray(result.t, dtype=float)
        probs = np.asarray(result.probs, dtype=float)
        if probs.shape[1] == 0:
            ax.text(0.5, 0.5, "no fault detector in this run", transform=ax.transAxes,
                    ha="center", va="center", color="0.35")  # fmt: skip
        for h, label in enumerate(result.hypotheses):
            ax.plot(t, probs[:, h], color=hypothesis_color(label, h), lw=1.7, label=label)
        mark_events(ax, result, legend=True)
        _mark_decision_history(ax, result)
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + result.dt)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("mode probability")
        ax.set_title(f"Mode probabilities: {_title(result)}")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    return ax


def _mark_probing(ax: Axes, result: SimResult, q: np.ndarray) -> None:
    """The probing stretches of the path as a wide pale band under it."""
    probing = result.probing
    if probing is None or not np.any(probing):
        return
    first = True
    for a, b, m in mode_runs(np.asarray(probing, dtype=np.int64)):
        if m != 1:
            continue
        stop = min(b + 1, q.shape[0])
        ax.plot(q[a:stop, 0], q[a:stop, 1], color="#f2b134", lw=7.0, alpha=0.45,
                solid_capstyle="round", zorder=3,
                label="probing" if first else None)  # fmt: skip
        first = False


def _mark_decision_history(ax: Axes, result: SimResult) -> None:
    """Decided / recovered events of ``detection.decisions`` on the top edge of ``ax``."""
    events = getattr(result.metrics.detection, "decisions", None) or []
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    labelled: set[str] = set()
    for e in events:
        ev = e.get("event")
        if ev not in ("decided", "second fault", "recovered"):
            continue
        rec = ev == "recovered"
        name = "recovered" if rec else "decided"
        ax.plot([float(e["time_s"])], [1.0], transform=trans, clip_on=False, zorder=6,
                marker="o" if rec else "v", ms=7, ls="none",
                color=HEALTHY_COLOR if rec else "0.15", markeredgecolor="white",
                label=f"{name} (wheel {e['wheel']})" if name not in labelled else None)  # fmt: skip
        labelled.add(name)


def _mark_waypoints_reached(ax: Axes, result: SimResult, labels: bool) -> None:
    idx = np.asarray(result.waypoint_index)
    if idx.shape != np.shape(result.t):
        return
    t = np.asarray(result.t, dtype=float)
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    for k in np.flatnonzero(np.diff(idx) > 0) + 1:
        ax.axvline(t[k], color="0.6", lw=0.7, ls=":", zorder=1)
        if labels:
            ax.text(t[k], 0.98, f"wp {int(idx[k - 1]) + 1}", transform=trans, fontsize=7,
                    color="0.4", ha="center", va="top", rotation=90,
                    bbox={"facecolor": "white", "edgecolor": "none", "pad": 0.5})  # fmt: skip


def _rmse(result: SimResult) -> float | None:
    v = result.metrics.tracking_rmse_m
    if isinstance(v, int | float) and math.isfinite(v):
        return float(v)
    e = np.asarray(result.tracking_error, dtype=float)
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e**2))) if e.size else None


def plot_tracking(result: SimResult, ax: Any = None) -> Any:
    """Tracking error and obstacle clearance over time.

    Parameters
    ----------
    result : SimResult
    ax : Axes or sequence of two Axes, optional
        Two axes: tracking error on the first, clearance on the second. One axes: both curves
        (both in metres) on it. Omitted: a new figure with two panels.

    Returns
    -------
    numpy.ndarray of two Axes, or the single Axes given.

    Notes
    -----
    The clearance is centre distance - obstacle radius - footprint radius; below the zero line
    the footprint overlaps an obstacle (shaded red). Without obstacles the clearance panel says
    so instead of showing an empty plot.
    """
    check_result(result)
    with style_context(ax is None):
        single = False
        if ax is None:
            _, axs_arr = _subplots(2, (8.0, 5.0))
            axs = list(axs_arr)
        elif hasattr(ax, "plot"):
            axs = [ax, ax]
            single = True
        else:
            axs = _axes_list(ax, 2, "plot_tracking ax")
        t = np.asarray(result.t, dtype=float)
        e = np.asarray(result.tracking_error, dtype=float)
        c = np.asarray(result.clearance, dtype=float)
        has_obstacles = bool(result.obstacles) and bool(np.any(np.isfinite(c)))
        xlim = (t[0], t[-1] if t[-1] > t[0] else t[0] + result.dt)

        a0 = axs[0]
        rmse = _rmse(result)
        label = "tracking error" + (f" (RMSE {rmse:.3f} m)" if rmse is not None else "")
        a0.plot(t, e, color="#1f77b4", lw=1.6, label=label)
        _mark_waypoints_reached(a0, result, labels=True)
        mark_events(a0, result, legend=True)
        if not single:
            a0.set_ylim(bottom=0.0)
            a0.set_ylabel("tracking error [m]")
            a0.set_title(f"Tracking and clearance: {_title(result)}")
        a0.set_xlim(*xlim)

        a1 = axs[1]
        if has_obstacles:
            a1.plot(t, c, color="#8c564b", lw=1.6, label="clearance")
            a1.axhline(0.0, color="0.15", lw=1.0, label="contact (clearance 0)")
            if np.any(c < 0):
                a1.fill_between(t, c, 0.0, where=np.isfinite(c) & (c < 0), color=FAULT_COLOR,
                                alpha=0.3, interpolate=True, label="overlap")  # fmt: skip
            k = int(np.nanargmin(c))
            a1.plot(t[k], c[k], ls="none", marker="v", ms=7, color="#8c564b",
                    label=f"min {c[k]:.3f} m at {t[k]:.1f} s")  # fmt: skip
        elif not single:
            a1.text(0.5, 0.5, "no obstacles in this scenario", transform=a1.transAxes,
                    ha="center", va="center", color="0.35")  # fmt: skip
            a1.set_yticks([])
        if not single:
            _mark_waypoints_reached(a1, result, labels=False)
            mark_events(a1, result, legend=False)
            a1.set_ylabel("clearance [m]")
            a1.set_xlabel("t [s]")
            a1.set_xlim(*xlim)
            for a in axs:
                if a.get_legend_handles_labels()[0]:
                    a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                             borderaxespad=0.0)  # fmt: skip
            return np.array(axs, dtype=object)
        a0.axhline(0.0, color="0.3", lw=0.6)
        a0.set_ylabel("[m]")
        a0.set_xlabel("t [s]")
        a0.set_title(f"Tracking and clearance: {_title(result)}")
        a0.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
        return a0


def _fault_text(result: SimResult) -> str:
    if not result.faults:
        return "no fault"
    return ", ".join(
        f"wheel {f.wheel} {getattr(f.kind, 'value', f.kind)} @ {f.time:g} s" for f in result.faults
    )


def _comparison_labels(results: Sequence[SimResult]) -> list[str]:
    keys = {
        "scenario": [r.scenario_name for r in results],
        "controller": [r.controller for r in results],
        "fault": [_fault_text(r) for r in results],
        "seed": [f"seed {r.seed}" for r in results],
    }
    varying = [k for k, v in keys.items() if len(set(v)) > 1] or ["controller"]
    labels = []
    for i, r in enumerate(results):
        text = ", ".join(keys[k][i] for k in varying)
        m = r.metrics
        extra = f"{r.status}, {m.waypoints_reached}/{m.waypoints_total} wp"
        labels.append(f"{text} ({extra})")
    return labels


def _same_mission(results: Sequence[SimResult]) -> None:
    ref = results[0]
    w0 = np.asarray(ref.waypoints, dtype=float)[:, :2]
    o0 = [(o.x, o.y, o.radius) for o in ref.obstacles]
    for i, r in enumerate(results[1:], start=1):
        w = np.asarray(r.waypoints, dtype=float)[:, :2]
        if w.shape != w0.shape or not np.allclose(w, w0):
            raise ValueError(
                f"plot_comparison: results[{i}] ({r.scenario_name}) has other waypoints than "
                f"results[0] ({ref.scenario_name}); compare runs of the same mission"
            )
        if [(o.x, o.y, o.radius) for o in r.obstacles] != o0:
            raise ValueError(
                f"plot_comparison: results[{i}] ({r.scenario_name}) has other obstacles than "
                f"results[0] ({ref.scenario_name}); compare runs of the same mission"
            )


def plot_comparison(
    results: Sequence[SimResult],
    ax: Axes | None = None,
    *,
    labels: Sequence[str] | None = None,
) -> Axes:
    """Several runs of one mission (e.g. the three controller variants) on one map.

    Parameters
    ----------
    results : sequence of SimResult
        Runs with the same waypoints and obstacles (else ``ValueError``).
    ax : Axes, optional
    labels : sequence of str, optional
        Legend text per run; by default built from what differs between the runs (scenario,
        controller, fault, seed) plus status and waypoints reached.

    Returns
    -------
    Axes
    """
    results = list(results)
    if not results:
        raise ValueError("plot_comparison needs at least one SimResult, got an empty list")
    for r in results:
        check_result(r)
    _same_mission(results)
    if labels is None:
        labels = _comparison_labels(results)
    elif len(labels) != len(results):
        raise ValueError(f"labels has {len(labels)} entries for {len(results)} results")
    with style_context(ax is None):
        if ax is None:
            _, ax = _subplots(1, (7.5, 6.0))
        assert ax is not None
        _draw_map(ax, results[0])
        any_fault = any_det = False
        for i, (r, lab) in enumerate(zip(results, labels, strict=True)):
            color = COMPARE_COLORS[i % len(COMPARE_COLORS)]
            q = np.asarray(r.q_true, dtype=float)
            ls = COMPARE_STYLES[i % len(COMPARE_STYLES)]
            ax.plot(q[:, 0], q[:, 1], color=color, ls=ls, lw=1.9, zorder=4, label=lab)
            ax.plot(q[-1, 0], q[-1, 1], ls="none", marker="o", ms=6, color=color, mec="white",
                    zorder=6)  # fmt: skip
            for ev in fault_events(r):
                ax.plot(q[ev.step, 0], q[ev.step, 1], ls="none", marker="*", ms=13,
                        color=FAULT_COLOR, mec=color, mew=1.0, zorder=9)  # fmt: skip
                any_fault = True
            det = detection_event(r)
            if det is not None:
                ax.plot(q[det.step, 0], q[det.step, 1], ls="none", marker="D", ms=7,
                        color=color, mec=DETECT_COLOR, mew=1.2, zorder=9)  # fmt: skip
                any_det = True
        handles, texts = ax.get_legend_handles_labels()
        if any_fault:
            handles.append(Line2D([], [], ls="none", marker="*", ms=12, color=FAULT_COLOR))
            texts.append("fault onset")
        if any_det:
            handles.append(Line2D([], [], ls="none", marker="D", ms=7, color="white",
                                  mec=DETECT_COLOR, mew=1.2))  # fmt: skip
            texts.append("detection")
        handles.append(Line2D([], [], ls="none", marker="o", ms=6, color="0.4"))
        texts.append("end of run")
        _finish_map(ax)
        names = sorted({r.scenario_name for r in results})
        ax.set_title(f"{', '.join(names)}: {len(results)} runs")
        ax.legend(handles, texts, loc="best", fontsize=8)
    return ax


def plot_wheel_speed_comparison(results: Sequence[SimResult], ax: Any = None) -> np.ndarray:
    """Actual wheel speeds of several runs, one panel per run (paper Fig. 5 a-d: one per mode).

    Every wheel keeps its colour across panels; dashed lines are the commands. Each panel marks
    its run's fault onset and detection.
    """
    results = list(results)
    if not results:
        raise ValueError("plot_wheel_speed_comparison needs at least one SimResult")
    for r in results:
        check_result(r)
    with style_context(ax is None):
        if ax is None:
            _, axs_arr = _subplots(len(results), (8.0, 1.9 * len(results) + 1.0), sharex=False)
            axs = list(np.atleast_1d(axs_arr))
        else:
            axs = _axes_list(ax, len(results), "plot_wheel_speed_comparison ax")
        for a, r, lab in zip(axs, results, _comparison_labels(results), strict=True):
            t = np.asarray(r.t, dtype=float)
            for j in range(r.params.n_wheels):
                c = wheel_color(j + 1)
                a.plot(t, r.omega_cmd[:, j], color=c, ls="--", lw=1.0, alpha=0.6,
                       drawstyle="steps-post")  # fmt: skip
                a.plot(t, r.omega_actual[:, j], color=c, lw=1.6, drawstyle="steps-post",
                       label=f"wheel {j + 1}")  # fmt: skip
            mark_events(a, r, legend=True)
            a.set_title(lab, loc="left", fontsize=10)
            a.set_ylabel(r"$\omega$ [rad/s]")
            a.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + r.dt)
            a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
        axs[-1].set_xlabel("t [s]")
    return np.array(axs, dtype=object)


def check_format(fmt: str) -> str:
    """Return ``fmt`` if it is one of :data:`FORMATS`, else raise ``ValueError``."""
    if not isinstance(fmt, str) or fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {', '.join(FORMATS)}; got {fmt!r}")
    return fmt


def _metadata(fmt: str) -> dict[str, Any]:
    # drop timestamps so the same run gives the same file
    return {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt, {})


def save_figures(
    result: SimResult,
    out_dir: str | Path,
    fmt: str = "png",
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """Write the four figures of one run into ``out_dir``.

    Files: ``trajectory.<fmt>``, ``wheel_speeds.<fmt>``, ``mode_probabilities.<fmt>``,
    ``tracking.<fmt>`` (PNG at 150 dpi). The figures are plain
    :class:`~matplotlib.figure.Figure` objects, not pyplot's, so no figure stays open.

    Parameters
    ----------
    result : SimResult
    out_dir : path
        Created if missing.
    fmt : {"png", "svg", "pdf"}
    progress : callable, optional
        Called as ``progress(figures_done, 4)`` after each figure.

    Returns
    -------
    list of Path
        The files written, in the order above.
    """
    check_format(fmt)
    check_result(result)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = result.params.n_wheels
    specs: list[tuple[str, tuple[float, float], int, Any]] = [
        ("trajectory", (7.5, 6.5), 1, plot_trajectory),
        ("wheel_speeds", (9.0, 1.65 * n + 1.2), n, plot_wheel_speeds),
        ("mode_probabilities", (9.0, 3.8), 1, plot_mode_probabilities),
        ("tracking", (9.0, 5.2), 2, plot_tracking),
    ]
    written = []
    with style_context(True):
        for name, figsize, nrows, func in specs:
            fig = Figure(figsize=figsize, layout="constrained")
            axs = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
            func(result, axs if nrows > 1 else axs[0])
            path = out / f"{name}.{fmt}"
            fig.savefig(path, format=fmt, dpi=PNG_DPI, metadata=_metadata(fmt))
            fig.clear()
            written.append(path)
            if progress is not None:
                progress(len(written), len(specs))
    return written


def save_comparison(
    results: Sequence[SimResult],
    path: str | Path,
    *,
    wheel_speeds: bool = False,
) -> Path:
    """Write :func:`plot_comparison` (or, with ``wheel_speeds``, the Fig. 5 panels) to ``path``.

    The format comes from the suffix (``.png``, ``.svg`` or ``.pdf``); the parent directory is
    created. Uses the package style and leaves no figure open.
    """
    out = Path(path)
    if out.suffix.lstrip(".") not in FORMATS:
        allowed = ", ".join(f".{f}" for f in FORMATS)
        raise ValueError(f"path must end in one of {allowed}; got {str(out)!r}")
    results = list(results)
    with style_context(True):
        if wheel_speeds:
            fig = Figure(figsize=(9.0, 1.9 * max(len(results), 1) + 1.0), layout="constrained")
            axs = fig.subplots(max(len(results), 1), 1, squeeze=False)[:, 0]
            plot_wheel_speed_comparison(results, axs)
        else:
            fig = Figure(figsize=(7.5, 6.5), layout="constrained")
            plot_comparison(results, fig.add_subplot())
        out.parent.mkdir(parents=True, exist_ok=True)
        fmt = out.suffix.lstrip(".")
        fig.savefig(out, format=fmt, dpi=PNG_DPI, metadata=_metadata(fmt))
    return out
