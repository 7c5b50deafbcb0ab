"""Moving obstacles in the figures: faded trails on the map, animated discs and forecasts.

On the map of a run (:func:`draw_movers`) each moving obstacle is drawn where it truly was at
a few times of the run, fading from the start to the end, its centre's track as a thin line,
the time beside each snapshot and the robot's position at the same times on its path; its
closest approach to the robot is outlined with the footprint ring. The animation
(:class:`MoverArtists`) moves a disc (and its footprint ring) per obstacle to its true
position at each frame, with the last few seconds as a faded trail and the controller's
forecast over the horizon as dots.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from numpy.typing import NDArray

from omnifault.viz._common import OBSTACLE_EDGE

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from omnifault.sim.result import SimResult

#: Colour of the moving obstacles (discs, trails, time labels).
MOVER_COLOR = "#00796b"
#: Colour of their forecast over the horizon in the animation.
FORECAST_COLOR = "#e7298a"
#: Snapshots of each mover on the map.
SNAPSHOTS = 6
#: Length of the animation's trail [s].
TRAIL_S = 3.0


def moving_indices(result: SimResult) -> list[int]:
    """Indices (into ``result.obstacles``) of the moving obstacles."""
    return [i for i, o in enumerate(result.obstacles) if o.moving]


def _run_times(result: SimResult) -> NDArray[np.float64]:
    t = np.asarray(result.t, dtype=float)
    return np.append(t, t[-1] + result.dt) if t.size else np.zeros(1)


def mover_extent(result: SimResult) -> NDArray[np.float64]:
    """Centres ``(K', 2)`` [m] every moving obstacle passes during the run (for axis limits)."""
    idx = moving_indices(result)
    if not idx:
        return np.zeros((0, 2))
    return result.obstacle_positions(_run_times(result))[:, idx].reshape(-1, 2)


def draw_movers(ax: Axes, result: SimResult, legend: bool = True) -> None:
    """The moving obstacles of a run on its map (see the module notes)."""
    idx = moving_indices(result)
    if not idx:
        return
    times = _run_times(result)
    pos = result.obstacle_positions(times)
    q = np.asarray(result.q_true, dtype=float)
    robot = np.vstack([q[:, :2], np.asarray(result.q_end, dtype=float)[None, :2]])
    snaps = np.unique(np.round(np.linspace(0, times.size - 1, SNAPSHOTS)).astype(int))
    fp = float(result.footprint_radius)
    gaps = np.hypot(*(robot[:, None, :] - pos[:, idx]).transpose(2, 0, 1)) - [
        result.obstacles[i].radius + fp for i in idx
    ]
    closest = idx[int(np.argmin(gaps.min(axis=0)))]
    for n, i in enumerate(idx):
        o = result.obstacles[i]
        first = legend and n == 0
        ax.plot(pos[:, i, 0], pos[:, i, 1], color=MOVER_COLOR, lw=0.8, ls="-", alpha=0.5,
                zorder=1, label="moving obstacle: track" if first else None)  # fmt: skip
        for m, k in enumerate(snaps):
            alpha = 0.12 + 0.5 * m / max(len(snaps) - 1, 1)
            ax.add_patch(Circle(tuple(pos[k, i]), o.radius, facecolor=MOVER_COLOR,
                                edgecolor="none", alpha=alpha, zorder=1,
                                label="... where it was (fading: earlier)" if first and m == 0
                                else None))  # fmt: skip
            ax.annotate(f"{times[k]:.0f} s", tuple(pos[k, i]), fontsize=6.5, color=MOVER_COLOR,
                        ha="center", va="center", zorder=3)  # fmt: skip
        gap = np.hypot(*(robot - pos[:, i]).T) - o.radius - fp
        k = int(np.argmin(gap))
        ax.add_patch(Circle(tuple(pos[k, i]), o.radius + fp, fill=False, edgecolor=MOVER_COLOR,
                            ls="--", lw=1.0, zorder=3,
                            label="... + footprint at its closest approach" if first else None))
        ax.plot(*robot[k], ls="none", marker="o", ms=5, mfc="white", mec=MOVER_COLOR, zorder=8)
        if i == closest:
            ax.annotate(f"closest: {gap[k]:.2f} m at {times[k]:.1f} s", tuple(robot[k]),
                        xytext=(5, 5), textcoords="offset points", fontsize=6.5,
                        color=MOVER_COLOR, zorder=8)  # fmt: skip
    ax.plot(robot[snaps, 0], robot[snaps, 1], ls="none", marker="|", ms=9, mew=1.4,
            color=MOVER_COLOR, zorder=8,
            label="robot at the snapshot times" if legend else None)  # fmt: skip
    for k in snaps:
        ax.annotate(f"{times[k]:.0f} s", tuple(robot[k]), xytext=(0, -9),
                    textcoords="offset points", fontsize=6.5, color=MOVER_COLOR, ha="center",
                    va="top", zorder=8)  # fmt: skip


class MoverArtists:
    """Animated discs, trails and forecasts of the moving obstacles of a run."""

    def __init__(self, ax: Axes, result: SimResult) -> None:
        self.result = result
        self.index = moving_indices(result)
        self._times = _run_times(result)
        self._pos = result.obstacle_positions(self._times)
        self._trail = max(1, int(round(TRAIL_S / result.dt)))
        fp = float(result.footprint_radius)
        self.discs: list[Circle] = []
        self.rings: list[Circle] = []
        self.trails: list[Line2D] = []
        self.forecasts: list[Line2D] = []
        for i in self.index:
            r = result.obstacles[i].radius
            disc = Circle((0.0, 0.0), r, facecolor=MOVER_COLOR, edgecolor=OBSTACLE_EDGE,
                          alpha=0.75, lw=1.0, zorder=3, animated=True)  # fmt: skip
            ring = Circle((0.0, 0.0), r + fp, fill=False, edgecolor=MOVER_COLOR, ls="--",
                          lw=1.0, zorder=3, animated=True)  # fmt: skip
            trail = Line2D([], [], color=MOVER_COLOR, lw=3.0, alpha=0.25, zorder=2,
                           solid_capstyle="round", animated=True)  # fmt: skip
            fc = Line2D([], [], color=FORECAST_COLOR, lw=0.8, marker=".", ms=3.0, alpha=0.85,
                        zorder=3, animated=True)  # fmt: skip
            for a in (disc, ring):
                ax.add_patch(a)
            for line in (trail, fc):
                ax.add_line(line)
            self.discs.append(disc)
            self.rings.append(ring)
            self.trails.append(trail)
            self.forecasts.append(fc)

    @property
    def artists(self) -> list[Any]:
        """In blit order: trails, forecasts, rings, discs."""
        return [*self.trails, *self.forecasts, *self.rings, *self.discs]

    def legend_entries(self) -> list[tuple[Any, str]]:
        if not self.index:
            return []
        return [
            (Line2D([], [], ls="none", marker="o", ms=8, color=MOVER_COLOR), "moving obstacle"),
            (Line2D([], [], color=FORECAST_COLOR, lw=0.8, marker=".", ms=3.0),
             "its forecast (controller)"),
        ]

    def update(self, k: int) -> None:
        """Move everything to step ``k``."""
        fc = np.asarray(self.result.obstacle_forecast)
        lo = max(0, k - self._trail)
        for m, i in enumerate(self.index):
            c = self._pos[k, i]
            self.discs[m].center = (float(c[0]), float(c[1]))
            self.rings[m].center = (float(c[0]), float(c[1]))
            self.trails[m].set_data(self._pos[lo : k + 1, i, 0], self._pos[lo : k + 1, i, 1])
            have = fc.shape[1] > m and fc.shape[2] > 0 and np.isfinite(fc[k, m]).all()
            if have:
                self.forecasts[m].set_data(fc[k, m, :, 0], fc[k, m, :, 1])
            else:
                self.forecasts[m].set_data([], [])
