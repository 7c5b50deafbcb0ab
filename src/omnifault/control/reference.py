"""References over the NMPC horizon built from waypoints."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.control.settings import NMPCSettings
from omnifault.model import wrap_angle

FloatArray = NDArray[np.float64]


class WaypointReference:
    """Waypoint sequencing and the reference poses for each NMPC step.

    Two modes (``settings.reference``):

    * ``'setpoint'`` (the paper's): the current waypoint is the reference at every stage;
    * ``'path'`` (default): the reference slides along the segment from the previous waypoint
      (or the start) to the current one at ``settings.path_speed``, starting from the robot's
      projection on the segment and stopping at the waypoint. The robot is always pulled a
      short way ahead along the path, also around an obstacle sitting on it, instead of being
      pulled straight at a goal behind the obstacle.

    In both modes the current waypoint is passed once the robot is within ``tolerance`` of it.
    Waypoints given as ``[x, y]`` keep the start heading; ``[x, y, phi]`` waypoints set the
    heading (interpolated along the segment in path mode, along the shorter arc).

    Parameters
    ----------
    waypoints : array_like, shape (W, 2) or (W, 3)
        Waypoints [m] (and headings [rad]).
    start : array_like, shape (3,)
        Start pose ``[x, y, phi]``.
    settings : NMPCSettings
        Uses ``horizon``, ``dt``, ``reference`` and ``path_speed``.
    tolerance : float
        Waypoint radius [m], > 0.

    Examples
    --------
    >>> ref = WaypointReference([[1.0, 0.0]], [0.0, 0.0, 0.0], NMPCSettings(horizon=5))
    >>> ref.update(np.zeros(3))[:, 0].round(2).tolist()
    [0.0, 0.03, 0.06, 0.09, 0.12, 0.15]
    """

    def __init__(
        self,
        waypoints: ArrayLike,
        start: ArrayLike,
        settings: NMPCSettings,
        tolerance: float = 0.10,
    ) -> None:
        try:
            wp = np.asarray(waypoints, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"waypoints must be an array (W, 2) or (W, 3), got {waypoints!r}"
            ) from None
        if wp.ndim != 2 or wp.shape[0] < 1 or wp.shape[1] not in (2, 3):
            raise ValueError(
                f"waypoints must have shape (W, 2) or (W, 3) with W >= 1, got {wp.shape}"
            )
        if not np.all(np.isfinite(wp)):
            raise ValueError("waypoints must be finite (got NaN or inf)")
        try:
            st = np.asarray(start, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"start must be a pose [x, y, phi], got {start!r}") from None
        if st.shape != (3,) or not np.all(np.isfinite(st)):
            raise ValueError(f"start must be a finite pose of shape (3,), got {st.tolist()}")
        if (
            isinstance(tolerance, bool)
            or not isinstance(tolerance, int | float)
            or not math.isfinite(tolerance)
            or tolerance <= 0
        ):
            raise ValueError(f"tolerance must be a finite number > 0 m, got {tolerance!r}")
        if not isinstance(settings, NMPCSettings):
            raise ValueError(f"settings must be NMPCSettings, got {type(settings).__name__}")
        self.settings = settings
        self.tolerance = float(tolerance)
        self.start = st.copy()
        self.has_heading = wp.shape[1] == 3
        poses = np.empty((wp.shape[0], 3))
        poses[:, :2] = wp[:, :2]
        poses[:, 2] = wp[:, 2] if self.has_heading else st[2]
        self.waypoints = poses
        self.N = settings.horizon
        self._steps = np.arange(self.N + 1) * settings.dt * settings.path_speed
        self.reached = 0

    @property
    def n_waypoints(self) -> int:
        return int(self.waypoints.shape[0])

    @property
    def done(self) -> bool:
        """All waypoints reached."""
        return self.reached >= self.n_waypoints

    @property
    def index(self) -> int:
        """0-based index of the current target waypoint (the last one once done)."""
        return min(self.reached, self.n_waypoints - 1)

    @property
    def target(self) -> FloatArray:
        return self.waypoints[self.index].copy()

    def reset(self) -> None:
        self.reached = 0

    def _advance(self, x: FloatArray) -> None:
        while not self.done:
            w = self.waypoints[self.reached]
            d = math.hypot(x[0] - w[0], x[1] - w[1])
            if d > self.tolerance:
                break
            self.reached += 1

    def update(self, x: ArrayLike) -> FloatArray:
        """Advance past reached waypoints and return the reference, shape (N+1, 3)."""
        xv = np.asarray(x, dtype=float)
        if xv.shape != (3,) or not np.all(np.isfinite(xv)):
            raise ValueError(f"x must be a finite pose of shape (3,), got {np.asarray(x).tolist()}")
        self._advance(xv)
        target = self.waypoints[self.index]
        out = np.empty((self.N + 1, 3))
        if self.done or self.settings.reference == "setpoint":
            out[:] = target
            return out
        prev = self.start if self.reached == 0 else self.waypoints[self.reached - 1]
        seg = target[:2] - prev[:2]
        length = float(math.hypot(seg[0], seg[1]))
        if length < 1e-9:
            out[:] = target
            return out
        direction = seg / length
        s0 = float(np.clip((xv[:2] - prev[:2]) @ direction, 0.0, length))
        s = np.minimum(s0 + self._steps, length)
        out[:, :2] = prev[:2] + s[:, None] * direction
        if self.has_heading:
            dphi = float(wrap_angle(target[2] - prev[2]))
            out[:, 2] = prev[2] + dphi * (s / length)
        else:
            out[:, 2] = target[2]
        return out


_COS_TURN = math.cos(math.radians(45.0))

#: A moving obstacle whose velocity across the direction of travel is above this [m/s] is
#: passed behind (on the side it comes from).
CROSSING_SPEED = 0.05


def _pick_side(
    pts: FloatArray,
    centre: FloatArray,
    radius: float | FloatArray,
    t: FloatArray,
    nrm: FloatArray,
    robot_xy: FloatArray,
    guide_xy: FloatArray | None,
    velocity: FloatArray | None = None,
    tie: float = 0.02,
) -> int:
    """``centre`` is ``(2,)``, or ``(K, 2)`` per reference point (then ``radius`` ``(K,)``)."""
    if guide_xy is not None and len(guide_xy) and (centre.ndim == 1 or len(guide_xy) == len(pts)):
        # the side the previous plan passes the obstacle on: keeps reference and plan in step
        rel = guide_xy - centre
        near = np.abs(rel @ t) < radius
        if near.any():
            g = float(np.mean(rel[near] @ nrm))
            if abs(g) >= tie:
                return 1 if g > 0 else -1
    if velocity is not None:
        across = float(velocity @ nrm)
        if abs(across) > CROSSING_SPEED:  # crossing the path: behind it, where it has been
            return -1 if across > 0 else 1
    lateral = float(np.mean((pts - centre) @ nrm))  # where the (straight) reference passes
    if abs(lateral) >= tie:
        return 1 if lateral > 0 else -1
    now = centre if centre.ndim == 1 else centre[0]
    r = float((robot_xy - now) @ nrm)
    return 1 if r >= -tie else -1


def shape_around_obstacles(
    ref: FloatArray,
    centres: FloatArray,
    radii: FloatArray,
    sides: NDArray[np.int8],
    robot_xy: FloatArray,
    guide_xy: FloatArray | None = None,
    side_dirs: FloatArray | None = None,
    clearance: float = 0.0,
    velocities: FloatArray | None = None,
) -> FloatArray:
    """Move reference poses that fall inside a circle around it, sideways to the path.

    A point ``p`` inside circle ``m`` (centre ``o``, radius ``R``) is moved perpendicular to
    the direction of travel ``t`` of the reference (its chord ``ref[-1] - ref[0]``) onto the
    circle of radius ``R' = R + clearance``:
    ``o + ((p - o).t) t + side sqrt(R'^2 - ((p - o).t)^2) n``. The end of the reference (the
    waypoint a path reference stops at) stays where it is unless it is inside ``R`` itself,
    so a waypoint close to an obstacle is still reached. The reference then runs
    around the obstacle instead of through it, so the controller is pulled around it rather
    than into a stall in front of it. ``sides[m]`` (+1 left, -1 right, 0 undecided) is kept
    while the obstacle is in the way, so the detour does not flip from step to step. An
    undecided side is chosen, in this order, as the side the previous plan ``guide_xy``
    passes the obstacle on (reference and plan agree), for an obstacle crossing the path
    (``velocities``) the side it comes from (the reference passes behind it), the side of
    the centre the reference passes (the shorter detour), and the side the robot is on (left
    when all of them are on the line, within 2 cm). The side is
    chosen again when the direction of travel has turned by more than 45 degrees since
    (a new leg of the path), if ``side_dirs`` remembers the directions. ``sides`` and
    ``side_dirs`` are updated in place. Returns ``ref`` itself when no point is inside a
    circle, else a shaped copy (heading column unchanged).

    A moving obstacle is given per reference point: ``centres[m, k]`` and ``radii[m, k]`` are
    where it is predicted when the reference is at point ``k``, so each point keeps clear of
    the obstacle at its own time (not of where the obstacle was).

    Parameters
    ----------
    ref : ndarray, shape (K, 3)
        Reference poses.
    centres : ndarray, shape (M, 2) or (M, K, 2)
        Circle centres [m], fixed or per reference point.
    radii : ndarray, shape (M,) or (M, K)
        Circle radii [m] (the obstacle constraints), fixed or per reference point.
    sides : ndarray of int8, shape (M,)
        Detour side memory.
    robot_xy : ndarray, shape (2,)
        Robot position [m].
    guide_xy : ndarray, shape (K', 2), optional
        Positions of the previous plan.
    side_dirs : ndarray, shape (M, 2), optional
        Direction of travel when each side was chosen.
    clearance : float
        How far outside the circle the moved points are put [m].
    velocities : ndarray, shape (M, 2), optional
        Velocities of the circles [m/s] (zero rows for fixed ones).
    """
    m_count = centres.shape[0]
    if m_count == 0:
        return ref
    per_point = centres.ndim == 3
    cxy = centres if per_point else centres[:, None, :]  # (M, K or 1, 2)
    rr = radii if per_point else radii[:, None]  # (M, K or 1)
    pts = ref[:, :2]
    r_out = rr + clearance
    dx = pts[:, 0] - cxy[:, :, 0]  # (M, K)
    dy = pts[:, 1] - cxy[:, :, 1]
    d2 = dx * dx + dy * dy
    inside = d2 < r_out * r_out
    if not inside.any():  # the common case, decided with the fewest operations
        sides[:m_count] = 0
        return ref
    # the goal (and its repeats at the end of a path reference) is kept unless infeasible
    goal = np.all(pts == pts[-1], axis=1)
    inside &= ~(goal[None, :] & (d2 >= rr**2))
    hit = inside.any(axis=1)
    sides[:m_count][~hit] = 0
    if not hit.any():
        return ref
    chord = ref[-1, :2] - ref[0, :2]
    length = float(np.hypot(chord[0], chord[1]))
    if length < 1e-6:  # a set-point: no direction of travel
        sides[:m_count] = 0
        return ref
    t = chord / length
    nrm = np.array([-t[1], t[0]])
    out = ref.copy()
    for m in np.flatnonzero(hit):
        p = out[:, :2]
        relm = p - cxy[m]
        dm = relm[:, 0] ** 2 + relm[:, 1] ** 2
        ins = (dm < r_out[m] ** 2) & ~(goal & (dm >= rr[m] ** 2))
        if not ins.any():  # already moved out by a previous circle
            continue
        if sides[m] != 0 and side_dirs is not None and float(side_dirs[m] @ t) < _COS_TURN:
            sides[m] = 0  # a new leg: its own detour
        if sides[m] == 0:
            v = None if velocities is None else velocities[m]
            sides[m] = _pick_side(ref[:, :2], cxy[m] if per_point else centres[m],
                                  rr[m] if per_point else radii[m], t, nrm, robot_xy, guide_xy,
                                  v)  # fmt: skip
            if side_dirs is not None:
                side_dirs[m] = t
        a = relm[ins] @ t
        ro = r_out[m][ins] if per_point else r_out[m]
        lat = sides[m] * np.sqrt(np.maximum(ro**2 - a**2, 0.0))
        c_ins = cxy[m][ins] if per_point else centres[m]
        out[ins, :2] = c_ins + a[:, None] * t + lat[:, None] * nrm
    return out
