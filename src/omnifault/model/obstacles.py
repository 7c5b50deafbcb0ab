"""Circular obstacles and clearance."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class Obstacle:
    """A circle at ``(x, y)`` [m] with ``radius`` [m] > 0."""

    x: float
    y: float
    radius: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "radius"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"obstacle {name} must be a finite number, got {v!r}")
        if self.radius <= 0:
            raise ValueError(f"obstacle radius must be > 0 m, got {self.radius}")


def clearance(
    p: ArrayLike, obstacles: Sequence[Obstacle], footprint_radius: float = 0.0
) -> NDArray[np.float64]:
    """Centre distance minus obstacle radius minus footprint [m].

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


def min_clearance(
    p: ArrayLike, obstacles: Sequence[Obstacle], footprint_radius: float = 0.0
) -> float | None:
    """Smallest clearance over all points and obstacles; ``None`` without obstacles."""
    if not obstacles:
        return None
    return float(np.min(clearance(p, obstacles, footprint_radius)))
