"""The robot drawn to scale: body circle, N wheels at their mounting angles, heading."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes

    from omnifault.model import RobotParams

WHEEL_COLOR = "#333333"
BODY_FACE = "#dfe7ef"
BODY_EDGE = "#34495e"


def wheel_size(params: RobotParams) -> tuple[float, float]:
    """Drawn wheel length (along its rolling direction) and width [m].

    The length is the wheel diameter, enlarged to half the body radius at least so that the
    wheels stay visible on a map of several metres.
    """
    length = max(2.0 * params.wheel_radius, 0.5 * params.body_radius)
    return length, 0.42 * length


def wheel_centers(params: RobotParams, q: ArrayLike) -> NDArray[np.float64]:
    """World positions ``(N, 2)`` [m] of the wheel contact points at pose ``q = [x, y, phi]``."""
    q = np.asarray(q, dtype=float)
    a = q[2] + np.asarray(params.wheel_angles)
    return q[None, :2] + params.body_radius * np.column_stack([np.cos(a), np.sin(a)])


def wheel_polygons(params: RobotParams, q: ArrayLike) -> NDArray[np.float64]:
    """Corners ``(N, 4, 2)`` [m] of each wheel's rectangle, long side tangent to the body."""
    q = np.asarray(q, dtype=float)
    a = q[2] + np.asarray(params.wheel_angles)
    radial = np.column_stack([np.cos(a), np.sin(a)])
    tangent = np.column_stack([-np.sin(a), np.cos(a)])
    length, width = wheel_size(params)
    c = wheel_centers(params, q)
    hl = 0.5 * length * tangent
    hw = 0.5 * width * radial
    return np.stack([c - hl - hw, c + hl - hw, c + hl + hw, c - hl + hw], axis=1)


class RobotGlyph:
    """Matplotlib artists of one robot, movable with :meth:`update` (artists are reused).

    Parameters
    ----------
    ax : Axes
        Where to draw.
    params : RobotParams
        Geometry: ``body_radius`` (body circle and wheel positions), ``wheel_angles``.
    q : array_like, shape (3,)
        Initial pose ``[x, y, phi]``.
    animated : bool
        Mark the artists animated (excluded from ``canvas.draw``, drawn with ``draw_artist``).
    labels : bool
        Number the wheels (1-based) just outside the body.
    alpha, zorder
        Passed to every artist.
    """

    def __init__(
        self,
        ax: Axes,
        params: RobotParams,
        q: ArrayLike,
        *,
        animated: bool = False,
        labels: bool = False,
        alpha: float = 1.0,
        zorder: float = 5.0,
        body_face: str = BODY_FACE,
    ) -> None:
        self.params = params
        L = params.body_radius
        self.body = Circle(
            (0.0, 0.0),
            L,
            facecolor=body_face,
            edgecolor=BODY_EDGE,
            lw=1.2,
            alpha=alpha,
            zorder=zorder,
            animated=animated,
        )
        ax.add_patch(self.body)
        self.heading = Line2D(
            [], [], color=BODY_EDGE, lw=1.6, alpha=alpha, zorder=zorder + 0.1, animated=animated
        )
        ax.add_line(self.heading)
        self.wheels: list[Polygon] = []
        for _ in range(params.n_wheels):
            w = Polygon(
                np.zeros((4, 2)),
                closed=True,
                facecolor=WHEEL_COLOR,
                edgecolor="black",
                lw=0.5,
                alpha=alpha,
                zorder=zorder + 0.2,
                animated=animated,
            )
            ax.add_patch(w)
            self.wheels.append(w)
        # wheel numbers as mathtext markers: paths, far cheaper to redraw per frame than Text
        self.labels: list[Line2D] = []
        if labels:
            for j in range(params.n_wheels):
                label = Line2D(
                    [], [], ls="none", marker=f"${j + 1}$", ms=6.5, color=BODY_EDGE, mew=0.0,
                    zorder=zorder + 0.3, animated=animated,
                )  # fmt: skip
                ax.add_line(label)
                self.labels.append(label)
        self.update(q)

    @property
    def artists(self) -> list[Artist]:
        """Every artist, in drawing order."""
        return [self.body, self.heading, *self.wheels, *self.labels]

    def update(self, q: ArrayLike, wheel_colors: Sequence[str] | None = None) -> None:
        """Move to pose ``q`` and (optionally) recolour the wheels (one colour per wheel)."""
        q = np.asarray(q, dtype=float)
        L = self.params.body_radius
        self.body.set_center((q[0], q[1]))
        self.heading.set_data(
            [q[0], q[0] + 0.8 * L * np.cos(q[2])], [q[1], q[1] + 0.8 * L * np.sin(q[2])]
        )
        for w, corners in zip(self.wheels, wheel_polygons(self.params, q), strict=True):
            w.set_xy(corners)
        if wheel_colors is not None:
            if len(wheel_colors) != len(self.wheels):
                raise ValueError(
                    f"wheel_colors needs {len(self.wheels)} colours, got {len(wheel_colors)}"
                )
            for w, c in zip(self.wheels, wheel_colors, strict=True):
                w.set_facecolor(c)
        if self.labels:
            a = q[2] + np.asarray(self.params.wheel_angles)
            r = 1.55 * L
            for label, ai in zip(self.labels, a, strict=True):
                label.set_data([q[0] + r * np.cos(ai)], [q[1] + r * np.sin(ai)])
