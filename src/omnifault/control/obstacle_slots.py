"""Which obstacles fill the compiled obstacle slots of the NMPC at a step.

The compiled problem has ``K = settings.max_obstacles`` obstacle slots; a room may have any
number of obstacles. Only the ones the robot can reach within the horizon matter: an
obstacle is *within reach* when the gap between the robot and its inflated disc is below
``N dt v_top + margin`` (``v_top`` the top translational speed the wheels allow). When more
than ``K`` are within reach, the ``K`` closest to the previous plan (or to the robot when
there is none) are kept. Obstacles keep their slot from step to step while they stay
chosen, so the warm-started duals of a slot keep belonging to the same obstacle.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from omnifault.model import RobotParams, body_twist

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp]


def top_speed_per_wheel_speed(params: RobotParams) -> float:
    """Largest translational body speed [m/s] per rad/s of a common wheel-speed bound.

    The speed is a convex function of the wheel speeds, so its maximum over the box
    ``|omega_j| <= 1`` is at a vertex; all ``2^n`` are tried.

    >>> round(top_speed_per_wheel_speed(RobotParams()), 4)  # r = 0.05 m, three wheels
    0.0667
    """
    best = 0.0
    for signs in itertools.product((-1.0, 1.0), repeat=params.n_wheels):
        v = body_twist(params, np.array(signs))
        best = max(best, float(np.hypot(v[0], v[1])))
    return best


def select_obstacles(
    centres: FloatArray,
    radii: FloatArray,
    robot_xy: FloatArray,
    reach: float,
    slots: int,
    guide_xy: FloatArray | None = None,
) -> tuple[IndexArray, int]:
    """Obstacles for ``slots`` slots: ascending indices and the number within reach.

    Parameters
    ----------
    centres : ndarray, shape (M, 2)
        Obstacle centres [m].
    radii : ndarray, shape (M,)
        Inflated radii (obstacle + footprint + margin) [m].
    robot_xy : ndarray, shape (2,)
        Robot position [m].
    reach : float
        Gap below which an obstacle is within reach [m].
    slots : int
        How many may be chosen.
    guide_xy : ndarray, shape (K, 2), optional
        Positions of the previous plan: within reach, obstacles closest to it win.
    """
    gap = np.hypot(centres[:, 0] - robot_xy[0], centres[:, 1] - robot_xy[1]) - radii
    near = np.flatnonzero(gap < reach)
    if near.size <= slots:
        return near, int(near.size)
    if guide_xy is not None and len(guide_xy):
        rel = centres[near, None, :] - guide_xy[None, :, :]
        key = np.sqrt((rel**2).sum(axis=2)).min(axis=1) - radii[near]
    else:
        key = gap[near]
    chosen = near[np.argsort(key, kind="stable")[:slots]]
    return np.sort(chosen), int(near.size)


def assign_slots(previous: IndexArray, chosen: IndexArray) -> IndexArray:
    """Slot contents (obstacle index, -1 empty) for the ``chosen`` obstacles: an obstacle
    chosen before keeps its slot, new ones fill the free slots in ascending order.

    >>> assign_slots(np.array([4, 7, -1]), np.array([2, 7])).tolist()
    [2, 7, -1]
    """
    out = np.where(np.isin(previous, chosen), previous, -1)
    new = chosen[~np.isin(chosen, out)]
    free = np.flatnonzero(out < 0)[: new.size]
    out[free] = new
    return out
