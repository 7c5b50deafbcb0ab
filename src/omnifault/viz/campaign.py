"""Figures of a Monte Carlo campaign, drawn from its results table alone.

* :func:`plot_delay_ecdf` - empirical CDF of the detection delay, one curve per controller;
* :func:`plot_success_grid` - mission success by failed wheel x fault onset time;
* :func:`plot_trajectories` - every driven path overlaid on the map, coloured by outcome;
* :func:`plot_delay_vs_bound` - detection delay against the information bound.

Each takes the results ``DataFrame`` (see :mod:`omnifault.campaign.results`) and an optional
``ax``, and returns the axes. :func:`save_campaign_figures` renders them off-screen (plain
:class:`~matplotlib.figure.Figure` objects, nothing left open).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from omnifault.sim.table import active_fault, column, numeric, truthy
from omnifault.viz._common import (
    FAULT_COLOR,
    HEALTHY_COLOR,
    OBSTACLE_EDGE,
    OBSTACLE_FACE,
    WAYPOINT_COLOR,
    style_context,
)
from omnifault.viz.plots import PNG_DPI, _metadata, check_format

if TYPE_CHECKING:
    from matplotlib.axes import Axes

#: Colour of each controller's curves.
CONTROLLER_COLORS = {"fault-aware": "#1f77b4", "oracle": "#2ca02c", "unaware": "#d62728"}
#: Colour of each run outcome in the trajectory overlay.
STATUS_COLORS = {
    "completed": HEALTHY_COLOR,
    "timeout": "#ff7f0e",
    "uncontrollable": "#7f3fbf",
    "collision": FAULT_COLOR,
}
_OTHER = "#7f7f7f"


def controller_color(name: str, index: int = 0) -> str:
    extra = ("#9467bd", "#8c564b", "#e377c2", "#17becf")
    return CONTROLLER_COLORS.get(name, extra[index % len(extra)])


def _need(df: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"{what} needs a results DataFrame, got {type(df).__name__}")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{what}: the results table has no column(s) {missing}")


def _ax(ax: Axes | None, figsize: tuple[float, float]) -> Axes:
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, new = plt.subplots(figsize=figsize, layout="constrained")
    return new


def _finished(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"].astype(str) != "error"]


def _controllers(df: pd.DataFrame) -> list[str]:
    return list(dict.fromkeys(df["controller"].astype(str)))


def plot_delay_ecdf(df: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """ECDF of ``detection_delay_s`` per controller; the median information bound dashed.

    The curve of a controller ends below 1 when some of its faults went undetected: its height
    is the share of rows with an active fault detected within the delay on the x axis.
    """
    _need(df, ["controller", "status"], "plot_delay_ecdf")
    ax = _ax(ax, (7.0, 4.2))
    fin = _finished(df)
    drawn = False
    for i, c in enumerate(_controllers(fin)):
        sub = fin[fin["controller"].astype(str) == c]
        act = sub[active_fault(sub)]
        if act.empty or "detection_delay_s" not in act.columns:
            continue
        det = truthy(column(act, "detection_detected", False))
        d = np.sort(pd.to_numeric(act["detection_delay_s"], errors="coerce")[det].dropna())
        n = len(act)
        if d.size == 0:
            continue
        y = np.arange(1, d.size + 1) / n
        ax.step(np.concatenate([[0.0], d]), np.concatenate([[0.0], y]), where="post",
                color=controller_color(c, i), label=f"{c} ({d.size}/{n} detected)")
        drawn = True
    if "detection_bound_s" in fin.columns:
        b = pd.to_numeric(fin["detection_bound_s"], errors="coerce").dropna()
        if len(b):
            ax.axvline(float(b.median()), color="#333333", ls="--", lw=1.0,
                       label=f"information bound (median {b.median():.2f} s)")
    if not drawn:
        ax.text(0.5, 0.5, "no detected faults", transform=ax.transAxes, ha="center")
    ax.set_xlabel("detection delay [s]")
    ax.set_ylabel("share of faulted runs detected")
    ax.set_ylim(0, 1.02)
    ax.set_xlim(left=0)
    ax.set_title("Detection delay (ECDF)")
    ax.legend(loc="lower right")
    return ax


def _bins(t: np.ndarray, bins: int) -> np.ndarray:
    """About ``bins`` onset bins with round edges covering every value."""
    from matplotlib.ticker import MaxNLocator

    lo, hi = float(np.min(t)), float(np.max(t))
    if hi - lo < 1e-9:
        return np.array([lo - 0.5, hi + 0.5])
    ticks = np.asarray(
        MaxNLocator(nbins=bins, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi), dtype=float
    )
    step = float(ticks[1] - ticks[0])
    return ticks[(ticks > lo - step) & (ticks < hi + step)]


def success_table(
    df: pd.DataFrame, bins: int = 6, edges: np.ndarray | None = None
) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray]:
    """``(wheels, onset bin edges, successes, totals)`` over finished rows with a fault.

    ``successes`` and ``totals`` are ``(len(wheels), len(edges) - 1)`` counts; row ``i`` is
    ``wheels[i]``, column ``j`` the onsets in ``[edges[j], edges[j + 1])`` (last bin closed).
    """
    fin = _finished(df)
    w = numeric(fin, "fault_wheel")
    t = numeric(fin, "fault_time_s")
    ok = w.notna() & t.notna()
    fin, w, t = fin[ok], w[ok].astype(int), t[ok].to_numpy(dtype=float)
    wheels = sorted(set(w.tolist()))
    if edges is None:
        edges = _bins(t, bins) if t.size else np.array([0.0, 1.0])
    j = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(edges) - 2)
    succ = np.zeros((len(wheels), len(edges) - 1), dtype=int)
    tot = np.zeros_like(succ)
    done = (fin["status"].astype(str) == "completed").to_numpy()
    for wi, ji, s in zip(w.to_numpy(), j, done, strict=True):
        r = wheels.index(int(wi))
        tot[r, ji] += 1
        succ[r, ji] += int(s)
    return wheels, edges, succ, tot


def plot_success_grid(
    df: pd.DataFrame,
    controller: str | None = None,
    ax: Axes | None = None,
    bins: int = 6,
    edges: np.ndarray | None = None,
) -> Axes:
    """Success rate (colour) and ``successes/runs`` (text) by failed wheel x onset time bin."""
    _need(df, ["controller", "status"], "plot_success_grid")
    ax = _ax(ax, (7.0, 3.5))
    sub = df if controller is None else df[df["controller"].astype(str) == controller]
    wheels, edges, succ, tot = success_table(sub, bins, edges)
    if not wheels:
        ax.text(0.5, 0.5, "no faulted runs", transform=ax.transAxes, ha="center")
        ax.set_title(controller or "all controllers")
        return ax
    rate = np.where(tot > 0, succ / np.maximum(tot, 1), np.nan)
    cmap = _cmap()
    im = ax.imshow(
        np.ma.masked_invalid(rate), cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto",
        origin="lower", extent=(edges[0], edges[-1], -0.5, len(wheels) - 0.5),
    )
    centres = 0.5 * (edges[:-1] + edges[1:])
    for r in range(len(wheels)):
        for c in range(len(centres)):
            if tot[r, c]:
                ax.text(centres[c], r, f"{succ[r, c]}/{tot[r, c]}", ha="center", va="center",
                        fontsize=8, color="black")
    ax.set_yticks(range(len(wheels)), [f"wheel {w}" for w in wheels])
    ax.set_xticks(edges, [f"{e:g}" for e in edges])
    ax.grid(False)
    ax.set_xlabel("fault onset [s]")
    ax.set_title(f"Mission success: {controller}" if controller else "Mission success")
    fig = ax.figure
    if fig is not None:
        fig.colorbar(im, ax=ax, label="success rate", fraction=0.05, pad=0.02)
    return ax


def _cmap() -> Any:
    import matplotlib as mpl

    return mpl.colormaps["RdYlGn"].with_extremes(bad="#e0e0e0")


def _layouts(df: pd.DataFrame) -> list[dict[str, Any]]:
    out = []
    for v in df.get("layout_json", pd.Series(dtype=object)):
        if isinstance(v, str):
            out.append(json.loads(v))
    return out


def _layout_moving(o: dict[str, Any]) -> bool:
    return any(o.get(k) is not None for k in ("vx", "vy", "path"))


def _layout_centre(o: dict[str, Any]) -> tuple[float, float]:
    """Where an obstacle of a sampled layout is drawn: its ``x, y`` (a moving one: where it
    passes at ``at_time``), or a path's first knot."""
    if o.get("path"):
        return float(o["path"][0][1]), float(o["path"][0][2])
    return float(o["x"]), float(o["y"])


def plot_trajectories(
    df: pd.DataFrame, controller: str | None = None, ax: Axes | None = None
) -> Axes:
    """Every stored driven path (``path_xy``) on the map, coloured by the run's outcome.

    Obstacles are drawn from each row's sampled layout, translucently, so jittered obstacles
    show as a blur; the first row's obstacles are outlined, with their footprint-inflated
    outline dashed (a moving obstacle: dotted, where it passes at its ``at_time``, or at its
    path's first knot). Waypoints are the first row's, numbered; every row's start is a dot.
    """
    _need(df, ["controller", "status"], "plot_trajectories")
    ax = _ax(ax, (7.0, 6.0))
    sub = _finished(df if controller is None else df[df["controller"].astype(str) == controller])
    layouts = _layouts(sub)
    seen: set[tuple[float, float, float]] = set()
    obs_all = []
    for lay in layouts:
        for o in lay.get("obstacles") or []:
            x, y = _layout_centre(o)
            key = (round(x, 3), round(y, 3), round(o["radius"], 3))
            if key not in seen:
                seen.add(key)
                obs_all.append(key)
    alpha_o = float(np.clip(3.0 / max(len(layouts), 1), 0.04, 0.75))
    for x, y, r in obs_all:
        ax.add_patch(Circle((x, y), r, facecolor=OBSTACLE_FACE, edgecolor="none",
                            alpha=alpha_o, zorder=1))
    if layouts:
        fp = float(layouts[0].get("footprint_radius") or 0.0)
        for o in layouts[0].get("obstacles") or []:
            centre = _layout_centre(o)
            moving = _layout_moving(o)
            ax.add_patch(Circle(centre, o["radius"], fill=False, edgecolor=OBSTACLE_EDGE,
                                lw=1.0, ls=":" if moving else "-", zorder=2))  # fmt: skip
            if fp > 0 and not moving:
                ax.add_patch(Circle(centre, o["radius"] + fp, fill=False,
                                    edgecolor=OBSTACLE_EDGE, ls="--", lw=0.8, zorder=2))
        wps = np.asarray([w[:2] for w in layouts[0].get("waypoints") or []], dtype=float)
        if wps.size:
            ax.plot(wps[:, 0], wps[:, 1], ls="none", marker="x", ms=9, mew=2.2,
                    color=WAYPOINT_COLOR, zorder=6)
            for i, w in enumerate(wps):
                ax.annotate(str(i + 1), (w[0], w[1]), xytext=(6, 6),
                            textcoords="offset points", color=WAYPOINT_COLOR,
                            fontweight="bold", zorder=7)
        starts = np.asarray([lay["start"][:2] for lay in layouts if lay.get("start")])
        if starts.size:
            ax.plot(starts[:, 0], starts[:, 1], ls="none", marker="o", ms=3, color="#333333",
                    alpha=float(np.clip(5.0 / len(starts), 0.1, 1.0)), zorder=5)
    paths: dict[str, list[np.ndarray]] = {}
    for status, p in zip(sub["status"].astype(str), sub.get("path_xy", []), strict=False):
        if isinstance(p, str):
            xy = np.asarray(json.loads(p), dtype=float)
            if xy.ndim == 2 and xy.shape[0] >= 2:
                paths.setdefault(status, []).append(xy)
    n = sum(len(v) for v in paths.values())
    alpha = float(np.clip(12.0 / max(n, 1), 0.05, 0.8))
    handles = []
    for status in [*STATUS_COLORS, *sorted(set(paths) - set(STATUS_COLORS))]:
        segs = paths.get(status)
        if not segs:
            continue
        color = STATUS_COLORS.get(status, _OTHER)
        ax.add_collection(LineCollection(segs, colors=color, linewidths=0.9, alpha=alpha,
                                         zorder=3))
        handles.append(Line2D([], [], color=color, label=f"{status} ({len(segs)})"))
    if not n:
        ax.text(0.5, 0.5, "no stored paths", transform=ax.transAxes, ha="center")
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.06)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Driven paths: {controller}" if controller else "Driven paths")
    if handles:
        ax.legend(handles=handles, loc="best")
    return ax


def plot_delay_vs_bound(df: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """Scatter of detection delay against the information bound, per controller."""
    _need(df, ["controller", "status"], "plot_delay_vs_bound")
    ax = _ax(ax, (5.5, 5.0))
    fin = _finished(df)
    top = 0.0
    # controllers often detect at the very same times (the same runs up to the onset): a
    # distinct marker and size each, drawn hollow over filled, keeps every one visible
    markers = ("o", "s", "^", "D", "v", "P")
    for i, c in enumerate(_controllers(fin)):
        sub = fin[fin["controller"].astype(str) == c]
        if "detection_delay_s" not in sub.columns or "detection_bound_s" not in sub.columns:
            continue
        d = pd.to_numeric(sub["detection_delay_s"], errors="coerce")
        b = pd.to_numeric(sub["detection_bound_s"], errors="coerce")
        ok = d.notna() & b.notna()
        if ok.any():
            color = controller_color(c, i)
            ax.scatter(b[ok], d[ok], s=14 + 22 * i, marker=markers[i % len(markers)],
                       facecolors=color if i == 0 else "none", edgecolors=color,
                       linewidths=1.1, alpha=0.75, label=f"{c} ({int(ok.sum())})",
                       zorder=3 + i)  # fmt: skip
            top = max(top, float(d[ok].max()), float(b[ok].max()))
    if top > 0:
        ax.plot([0, top], [0, top], color="#333333", ls="--", lw=1.0, label="delay = bound")
        ax.legend(loc="upper left")
    else:
        ax.text(0.5, 0.5, "no detected faults", transform=ax.transAxes, ha="center")
    ax.set_xlabel("information bound [s]")
    ax.set_ylabel("detection delay [s]")
    ax.set_title("Delay vs information bound")
    return ax


def save_campaign_figures(df: pd.DataFrame, out_dir: str | Path, fmt: str = "png") -> list[Path]:
    """Write ``delay_ecdf``, ``success_grid``, ``trajectories`` and ``delay_vs_bound`` figures.

    The grid and the overlay have one panel per controller (shared onset bins).
    """
    check_format(fmt)
    _need(df, ["controller", "status"], "save_campaign_figures")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    controllers = _controllers(df)
    k = max(len(controllers), 1)
    written = []
    with style_context(True):
        fig = Figure(figsize=(7.0, 4.2), layout="constrained")
        plot_delay_ecdf(df, fig.subplots())
        written.append(_save(fig, out / f"delay_ecdf.{fmt}", fmt))

        _, edges, _, _ = success_table(df)
        fig = Figure(figsize=(7.5, 1.0 + 2.4 * k), layout="constrained")
        axs = fig.subplots(k, 1, squeeze=False)[:, 0]
        for c, a in zip(controllers, axs, strict=False):
            plot_success_grid(df, c, a, edges=edges)
        written.append(_save(fig, out / f"success_grid.{fmt}", fmt))

        fig = Figure(figsize=(5.2 * k, 5.4), layout="constrained")
        axs = fig.subplots(1, k, squeeze=False)[0]
        for c, a in zip(controllers, axs, strict=False):
            plot_trajectories(df, c, a)
        written.append(_save(fig, out / f"trajectories.{fmt}", fmt))

        fig = Figure(figsize=(5.5, 5.0), layout="constrained")
        plot_delay_vs_bound(df, fig.subplots())
        written.append(_save(fig, out / f"delay_vs_bound.{fmt}", fmt))
    return written


def _save(fig: Figure, path: Path, fmt: str) -> Path:
    fig.savefig(path, format=fmt, dpi=PNG_DPI, metadata=_metadata(fmt))
    fig.clear()
    return path
