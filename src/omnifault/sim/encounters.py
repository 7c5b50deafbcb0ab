"""Clearance to obstacles where they truly are, between control steps, and contact episodes.

With moving obstacles a check at the control steps alone could miss a contact inside a
period, so the simulator asks the plant for poses within each period
(:class:`~omnifault.sim.plant.PathSampling`: the exact motion at sub-steps on the kinematic
plant, physics steps on MuJoCo) and :class:`EncounterMonitor` measures the clearance of each
of them to every obstacle at its true position at that time.

A *contact* is an episode of negative clearance to one obstacle. Each is classified when it
begins: it was *unavoidable* when the obstacle closed in faster than the robot could move
away from it, i.e. the obstacle's velocity towards the robot (along the line of centres)
exceeds the robot's top speed in that direction under its true fault at that moment
(:func:`escape_speed`: every working wheel at its speed bound, the fault's gamma and stuck
offsets applied, at the robot's heading then), moving into none of the other obstacles it
is (within :data:`CORNER_GAP` of) touching: a robot chased into a corner cannot back away
at all. Such a contact is reported as unavoidable, not as a failure of the planner; every
other one is the planner's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog

from omnifault.model import RobotParams, body_twist, clearance_at
from omnifault.sim.mission import Mission

FloatArray = NDArray[np.float64]

#: An obstacle closer than this [m] to the robot's footprint blocks the robot's motion
#: towards it when the escape from another one is measured.
CORNER_GAP = 0.05


def escape_speed(
    params: RobotParams,
    phi: float,
    direction: ArrayLike,
    gamma: ArrayLike | None = None,
    offset: ArrayLike | None = None,
    blocked: ArrayLike | None = None,
) -> float:
    """Top speed [m/s] of the base along a world ``direction`` (unit vector) at heading
    ``phi`` [rad], every wheel within ``params.max_wheel_speed`` and the fault vectors
    ``gamma``, ``offset`` applied. ``blocked`` ``(B, 2)`` are unit vectors (from an obstacle
    the robot touches towards the robot) the velocity must not point against.

    The speed is linear in the wheel speeds: without ``blocked`` the best is a corner of the
    box, with it a small linear programme (SciPy's HiGHS).

    >>> round(escape_speed(RobotParams(), 0.0, [0.0, 1.0]), 4)        # healthy, along +y
    1.3333
    >>> round(escape_speed(RobotParams(), 0.0, [0.0, 1.0], [1, 1, 0]), 4)   # wheel 3 locked
    1.0
    >>> escape_speed(RobotParams(), 0.0, [0.0, 1.0], blocked=[[0.0, -1.0]])   # a wall ahead
    0.0
    """
    n = params.n_wheels
    g = np.ones(n) if gamma is None else np.asarray(gamma, dtype=float)
    o = np.zeros(n) if offset is None else np.asarray(offset, dtype=float)
    J = np.column_stack([body_twist(params, e) for e in np.eye(n)])[:2]  # body vx, vy per wheel
    c, s = np.cos(phi), np.sin(phi)

    def along(d: ArrayLike) -> FloatArray:  # world direction -> speed per actual wheel speed
        dv = np.asarray(d, dtype=float)
        return np.array([c * dv[0] + s * dv[1], -s * dv[0] + c * dv[1]]) @ J

    a = along(direction)
    umax = params.max_wheel_speed
    walls = np.zeros((0, 2)) if blocked is None else np.asarray(blocked, dtype=float)
    if not len(walls):
        return float(umax * np.abs(a * g).sum() + a @ o)
    # actual wheel speed w = g * cmd + o with |cmd| <= umax; each wall: along(n_b) . w >= 0
    B = np.array([along(nb) for nb in walls.reshape(-1, 2)])
    res = linprog(-(a * g), A_ub=-(B * g), b_ub=B @ o, bounds=[(-umax, umax)] * n,
                  method="highs")  # fmt: skip
    if not res.success:  # the walls leave no motion at all
        return 0.0
    return float(max(a @ (g * res.x + o), 0.0))


@dataclass(frozen=True)
class Contact:
    """The start of one contact episode with one obstacle.

    Attributes
    ----------
    obstacle : int
        Index into the mission's obstacles.
    time_s : float
        When the footprint first overlapped it [s].
    closing_speed_mps : float
        The obstacle's velocity towards the robot then [m/s] (0 for a static obstacle).
    escape_speed_mps : float
        The robot's top speed away from it then [m/s] (:func:`escape_speed`).
    unavoidable : bool
        ``closing_speed_mps > escape_speed_mps``.
    """

    obstacle: int
    time_s: float
    closing_speed_mps: float
    escape_speed_mps: float
    unavoidable: bool


class EncounterMonitor:
    """Clearance per control period (over the samples within it) against the obstacles'
    true positions, and the contact episodes with their classification.

    Call :meth:`period` once per control period with the pose at its start and the plant's
    samples within it (their end included; none: the start alone).
    """

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.obstacles = list(mission.obstacles)
        self._moving = np.array([o.moving for o in self.obstacles], dtype=bool)
        M = len(self.obstacles)
        self._touching = np.zeros(M, dtype=bool)
        self._episode_unavoidable = np.zeros(M, dtype=bool)
        self.contacts: list[Contact] = []
        self._clear: list[float] = []
        self._unavoidable_period: list[bool] = []
        self._min_moving = np.inf

    def period(self, t: float, q: ArrayLike, samples: ArrayLike | None = None) -> None:
        """One control period from time ``t`` [s] at pose ``q``; ``samples`` ``(S, 4)`` rows
        ``[t, x, y, phi]`` within it."""
        start = np.concatenate([[t], np.asarray(q, dtype=float)[:3]])[None]
        within = np.zeros((0, 4)) if samples is None else np.asarray(samples, dtype=float)
        pts = np.vstack([start, within.reshape(-1, 4)])
        c = clearance_at(pts[:, 1:3], pts[:, 0], self.obstacles, self.mission.footprint_radius)
        if self._moving.any():
            self._min_moving = min(self._min_moving, float(c[:, self._moving].min()))
        neg = c < 0
        unavoidable = bool(neg.any())
        if neg.any() or self._touching.any():
            for i in range(pts.shape[0]):
                for j in np.flatnonzero(neg[i] & ~self._touching):
                    self._begin(int(j), pts[i])
                if neg[i].any() and not self._episode_unavoidable[neg[i]].all():
                    unavoidable = False
                self._touching = neg[i].copy()
        self._clear.append(float(c.min()))
        self._unavoidable_period.append(unavoidable)

    def _begin(self, j: int, sample: FloatArray) -> None:
        t, x, y, phi = (float(v) for v in sample)
        o = self.obstacles[j]
        centre = o.position(t)
        rel = np.array([x, y]) - centre
        dist = float(np.hypot(rel[0], rel[1]))
        n = rel / dist if dist > 1e-12 else np.array([1.0, 0.0])
        closing = float(o.velocities([t])[0] @ n) if o.moving else 0.0
        gamma, offset = self.mission.faults.vectors(t)
        esc = escape_speed(self.mission.params, phi, n, gamma, offset, self._walls(j, t, x, y))
        hit = Contact(j, t, closing, esc, closing > esc)
        self._episode_unavoidable[j] = hit.unavoidable
        self.contacts.append(hit)

    def _walls(self, j: int, t: float, x: float, y: float) -> FloatArray:
        """Unit vectors from every other obstacle within :data:`CORNER_GAP` of the footprint
        at time ``t`` towards the robot at ``(x, y)``."""
        others = [o for i, o in enumerate(self.obstacles) if i != j]
        if not others:
            return np.zeros((0, 2))
        p = np.array([[x, y]])
        gap = clearance_at(p, [t], others, self.mission.footprint_radius)[0]
        near = [o for o, g in zip(others, gap, strict=True) if g < CORNER_GAP]
        rel = np.array([p[0] - o.position(t) for o in near]).reshape(-1, 2)
        norm = np.hypot(rel[:, 0], rel[:, 1])
        return rel[norm > 1e-12] / norm[norm > 1e-12, None]

    @property
    def clearance(self) -> FloatArray:
        """Smallest clearance in each period so far ``(K,)`` [m]."""
        return np.asarray(self._clear, dtype=float)

    @property
    def unavoidable_periods(self) -> NDArray[np.bool_]:
        """Periods ``(K,)`` in contact with obstacles, every contact of them unavoidable."""
        return np.asarray(self._unavoidable_period, dtype=bool)

    @property
    def min_clearance_moving(self) -> float | None:
        """Smallest clearance to a moving obstacle [m] (None without one)."""
        return None if not np.isfinite(self._min_moving) else float(self._min_moving)
