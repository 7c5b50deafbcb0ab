"""Which obstacles fill the compiled obstacle slots of the NMPC at a step.

The compiled problem has ``K = settings.max_obstacles`` obstacle slots; a room may have any
number of obstacles. Only the ones the robot can reach within the horizon matter: an
obstacle is *within reach* when the gap between the robot and its inflated disc is below
``N dt v_top + margin`` (``v_top`` the top translational speed the wheels allow). When more
than ``K`` are within reach, the ``K`` closest to the previous plan (or to the robot when
there is none) are kept. Obstacles keep their slot from step to step while they stay
chosen, so the warm-started duals of a slot keep belonging to the same obstacle.

A moving obstacle counts where it is predicted over the horizon, stage by stage: it is within
reach when at some stage ``k`` the gap to its predicted disc is below ``k dt v_top + margin``
(the robot can be there then), and its distance to the previous plan is measured between
positions at the same time (:func:`horizon_reach_gaps`, :func:`horizon_plan_distances`). For a
static obstacle the first is the rule above.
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
    return nearest_first(near, key, slots), int(near.size)


def nearest_first(near: IndexArray, key: FloatArray, slots: int) -> IndexArray:
    """The ``slots`` entries of ``near`` with the smallest ``key`` (ties: first), ascending."""
    chosen = near[np.argsort(key, kind="stable")[:slots]]
    return np.sort(chosen)


def horizon_reach_gaps(
    centres: FloatArray, radii: FloatArray, robot_xy: FloatArray, step_reach: float
) -> FloatArray:
    """Smallest gap over the stages between where the robot may be and each predicted disc.

    Parameters
    ----------
    centres : ndarray, shape (M, N+1, 2)
        Predicted centres at the stages ``k = 0..N`` [m].
    radii : ndarray, shape (M, N+1)
        Inflated radii per stage [m].
    robot_xy : ndarray, shape (2,)
        Robot position now [m].
    step_reach : float
        How far the robot can move in one stage, ``dt v_top`` [m].

    Returns
    -------
    ndarray, shape (M,)
        ``min_k |c_k - p| - R_k - k step_reach`` [m]: below the reach margin, the obstacle is
        within reach. For a disc that does not move it is the gap minus ``N step_reach``.

    >>> c = np.array([[[3.0, 0.0], [2.0, 0.0], [1.0, 0.0]]])   # coming at 10 m per stage
    >>> horizon_reach_gaps(c, np.full((1, 3), 0.5), np.zeros(2), 0.1).round(3).tolist()
    [0.3]
    """
    d = np.hypot(centres[..., 0] - robot_xy[0], centres[..., 1] - robot_xy[1]) - radii
    k = np.arange(centres.shape[1])
    return (d - step_reach * k).min(axis=1)


def horizon_plan_distances(
    centres: FloatArray, radii: FloatArray, guide_xy: FloatArray
) -> FloatArray:
    """Smallest distance ``(M,)`` [m] between the previous plan and each predicted disc, at the
    same times: the plan's pose ``k + 1`` (planned one step ago) against stage ``k``."""
    n = min(centres.shape[1], guide_xy.shape[0] - 1)
    if n <= 0:
        return np.full(centres.shape[0], np.inf)
    rel = centres[:, :n, :] - guide_xy[None, 1 : n + 1, :]
    return (np.hypot(rel[..., 0], rel[..., 1]) - radii[:, :n]).min(axis=1)


def assign_slots(previous: IndexArray, chosen: IndexArray) -> IndexArray:
    """Slot contents (obstacle index, -1 empty) for the ``chosen`` obstacles: an obstacle
    chosen before keeps its slot, new ones fill the free slots in ascending order.

    >>> assign_slots(np.array([4, 7, -1]), np.array([2, 7])).tolist()
    [2, 7, -1]
    """
    # a handful of slots: plain Python sets beat numpy's isin by far here
    keep = set(chosen.tolist())
    out = [j if j in keep else -1 for j in previous.tolist()]
    placed = set(out)
    new = iter([j for j in chosen.tolist() if j not in placed])
    for i, j in enumerate(out):
        if j < 0:
            nxt = next(new, None)
            if nxt is None:
                break
            out[i] = nxt
    return np.array(out, dtype=np.intp)
