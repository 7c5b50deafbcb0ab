"""Circular obstacles, static or moving, their clearance, and forecasts of moving ones.

An :class:`Obstacle` is a circle. A static one (the default) stays at ``(x, y)``. A moving one
follows a known law of motion, which the simulator uses as the truth (the robot senses it,
see :mod:`omnifault.sim.obstacle_sensor`): a constant velocity ``(vx, vy)`` (at ``(x, y)`` at
time ``at_time``, 0 by default), or a piecewise-linear path in time through knots
``(t, x, y)``, held at the first knot before it and at the last knot after it.

An :class:`ObstacleForecast` is what a tracker predicts for the moving obstacles over a
horizon (centres and position uncertainty per stage); the NMPC takes it as its per-stage
obstacle parameters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: A path knot: time [s], x [m], y [m].
Knot = tuple[float, float, float]


def _finite(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"obstacle {name} must be a finite number, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class Obstacle:
    """A circle of ``radius`` [m] > 0; static at ``(x, y)`` [m] unless it moves.

    Parameters
    ----------
    x, y : float
        Position [m]: of a static obstacle; at ``at_time`` of a constant-velocity one; at
        t = 0 of a path obstacle (set from the path).
    radius : float
        Radius [m] > 0.
    vx, vy : float, optional
        Constant velocity [m/s]; giving either makes the obstacle moving (the other is 0).
    at_time : float
        Time [s] at which a constant-velocity obstacle is at ``(x, y)`` (default 0: its
        position at the start).
    path : sequence of (t, x, y), optional
        Knots of a piecewise-linear motion [s, m, m], at least two, times strictly increasing;
        before the first knot the obstacle waits there, after the last it stays there. Use
        :meth:`along_path`.

    Examples
    --------
    >>> Obstacle(1.0, 2.0, 0.3).moving
    False
    >>> Obstacle(0.0, -2.0, 0.3, vy=0.5, at_time=4.0).position(0.0).tolist()
    [0.0, -4.0]
    >>> Obstacle.along_path(0.3, [(1, 0, 0), (3, 2, 0)]).positions([0, 2, 9]).tolist()
    [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    """

    x: float
    y: float
    radius: float
    vx: float | None = None
    vy: float | None = None
    at_time: float = 0.0
    path: tuple[Knot, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("x", "y", "radius", "at_time"):
            _finite(name, getattr(self, name))
        if self.radius <= 0:
            raise ValueError(f"obstacle radius must be > 0 m, got {self.radius}")
        for name in ("vx", "vy"):
            v = getattr(self, name)
            if v is not None:
                _finite(name, v)
        if self.path is None:
            return
        if self.vx is not None or self.vy is not None or self.at_time != 0.0:
            raise ValueError("an obstacle moves along a path or at a velocity, not both")
        knots = tuple(
            (_finite("path time", k[0]), _finite("path x", k[1]), _finite("path y", k[2]))
            for k in self.path
        )
        if len(knots) < 2:
            raise ValueError(f"obstacle path needs at least two knots [t, x, y], got {len(knots)}")
        times = [k[0] for k in knots]
        if any(b <= a for a, b in zip(times[:-1], times[1:], strict=True)):
            raise ValueError(f"obstacle path times must increase strictly, got {times}")
        object.__setattr__(self, "path", knots)
        x0, y0 = self._path_positions(np.zeros(1))[0]
        object.__setattr__(self, "x", float(x0))
        object.__setattr__(self, "y", float(y0))

    @classmethod
    def along_path(cls, radius: float, path: Sequence[Sequence[float]]) -> Obstacle:
        """An obstacle moving through the knots ``path = [(t, x, y), ...]``."""
        knots = tuple((float(k[0]), float(k[1]), float(k[2])) for k in path)
        if not knots:
            raise ValueError("obstacle path needs at least two knots [t, x, y], got 0")
        return cls(knots[0][1], knots[0][2], radius, path=knots)

    @property
    def moving(self) -> bool:
        """The obstacle has a law of motion (even one at zero speed): the robot has to sense
        and track it; a static one is on its map."""
        return self.path is not None or self.vx is not None or self.vy is not None

    @property
    def velocity(self) -> tuple[float, float]:
        """Constant velocity ``(vx, vy)`` [m/s] (zero for static and path obstacles)."""
        return (self.vx or 0.0, self.vy or 0.0)

    def _path_positions(self, t: FloatArray) -> FloatArray:
        assert self.path is not None
        k = np.asarray(self.path)
        return np.column_stack([np.interp(t, k[:, 0], k[:, 1]), np.interp(t, k[:, 0], k[:, 2])])

    def positions(self, times: ArrayLike) -> FloatArray:
        """Centres ``(K, 2)`` [m] at the times ``(K,)`` [s]."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if self.path is not None:
            return self._path_positions(t)
        vx, vy = self.velocity
        dt = t - self.at_time
        return np.column_stack([self.x + vx * dt, self.y + vy * dt])

    def position(self, t: float) -> FloatArray:
        """Centre ``(2,)`` [m] at time ``t`` [s]."""
        if not self.moving:
            return np.array([self.x, self.y])
        return self.positions([t])[0]

    def velocities(self, times: ArrayLike) -> FloatArray:
        """Velocities ``(K, 2)`` [m/s] at the times ``(K,)`` (on a path: of the segment that
        starts at or before ``t``; zero before the first and after the last knot)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if self.path is None:
            return np.tile(np.array(self.velocity), (t.size, 1))
        k = np.asarray(self.path)
        seg = np.diff(k, axis=0)
        v = np.vstack([np.zeros((1, 2)), seg[:, 1:] / seg[:, :1], np.zeros((1, 2))])
        return v[np.searchsorted(k[:, 0], t, side="right")]


def clearance(
    p: ArrayLike, obstacles: Sequence[Obstacle], footprint_radius: float = 0.0
) -> NDArray[np.float64]:
    """Centre distance minus obstacle radius minus footprint [m], obstacles where they are
    (``x, y``; see :func:`clearance_at` for moving obstacles at given times).

    ``p`` is ``(2,)`` or ``(K, 2)`` (extra columns such as ``phi`` are ignored); returns
    ``(M,)`` or ``(K, M)`` for ``M`` obstacles.
    """
    pts = np.atleast_2d(np.asarray(p, dtype=float))[:, :2]
    if not obstacles:
        out = np.zeros((pts.shape[0], 0))
    else:
        c = np.array([[o.x, o.y] for o in obstacles])
        r = np.array([o.radius for o in obstacles])
        out = np.linalg.norm(pts[:, None, :] - c[None, :, :], axis=2) - r - footprint_radius
    return out[0] if np.ndim(p) == 1 else out


def obstacle_positions(obstacles: Sequence[Obstacle], times: ArrayLike) -> FloatArray:
    """Centres ``(K, M, 2)`` [m] of ``M`` obstacles at the times ``(K,)`` [s]."""
    t = np.atleast_1d(np.asarray(times, dtype=float))
    if not obstacles:
        return np.zeros((t.size, 0, 2))
    return np.stack([o.positions(t) for o in obstacles], axis=1)


def clearance_at(
    p: ArrayLike, times: ArrayLike, obstacles: Sequence[Obstacle], footprint_radius: float = 0.0
) -> FloatArray:
    """Clearance ``(K, M)`` [m] of the positions ``p`` ``(K, 2+)`` at the times ``(K,)`` [s]
    to the obstacles where they are at those times."""
    pts = np.atleast_2d(np.asarray(p, dtype=float))[:, :2]
    c = obstacle_positions(obstacles, times)
    r = np.array([o.radius for o in obstacles])
    return np.linalg.norm(pts[:, None, :] - c, axis=2) - r - footprint_radius


def min_clearance(
    p: ArrayLike, obstacles: Sequence[Obstacle], footprint_radius: float = 0.0
) -> float | None:
    """Smallest clearance over all points and obstacles; ``None`` without obstacles."""
    if not obstacles:
        return None
    return float(np.min(clearance(p, obstacles, footprint_radius)))


@dataclass(frozen=True, eq=False)
class ObstacleForecast:
    """Where ``M`` moving obstacles are predicted over a horizon of ``N`` stages.

    Attributes
    ----------
    centres : ndarray, shape (M, N+1, 2)
        Predicted centres at ``t + k dt``, ``k = 0..N`` [m].
    sigma : ndarray, shape (M, N+1)
        Standard deviation of each predicted centre along its most uncertain direction [m].
    radii : ndarray, shape (M,)
        Obstacle radii [m].
    """

    centres: FloatArray
    sigma: FloatArray
    radii: FloatArray

    def __post_init__(self) -> None:
        c, s, r = (np.asarray(a, dtype=float) for a in (self.centres, self.sigma, self.radii))
        if c.ndim != 3 or c.shape[2] != 2 or s.shape != c.shape[:2] or r.shape != c.shape[:1]:
            raise ValueError(
                "ObstacleForecast needs centres (M, N+1, 2), sigma (M, N+1) and radii (M,); "
                f"got {c.shape}, {s.shape}, {r.shape}"
            )
        if not (np.isfinite(c).all() and np.isfinite(s).all() and np.isfinite(r).all()):
            raise ValueError("ObstacleForecast must be finite (got NaN or inf)")
        if (s < 0).any() or (r <= 0).any():
            raise ValueError("ObstacleForecast needs sigma >= 0 and radii > 0")
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "sigma", s)
        object.__setattr__(self, "radii", r)

    @property
    def count(self) -> int:
        return int(self.radii.shape[0])

    @property
    def stages(self) -> int:
        """``N + 1``."""
        return int(self.centres.shape[1])
