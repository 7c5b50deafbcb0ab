"""What a run logger is fed: plain arrays, from a simulator or from a robot.

:class:`RobotScene` holds what does not change during a run (geometry, map, hypotheses),
:class:`StepRecord` what one control period produced. Neither knows where the numbers come
from: :mod:`omnifault.sim.recording` builds them from the closed loop, a robot-side navigator
builds them from its own estimator and planner (without a ground truth).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RobotScene:
    """The robot and its map, fixed for a run.

    Attributes
    ----------
    wheel_angles : (n,) array
        Angular position of each wheel on the body [rad].
    body_radius, wheel_radius : float
        Centre to wheel contact, and wheel radius [m].
    footprint_radius : float
        Radius of the robot's outline [m].
    dt : float
        Control period [s] (the spacing of the poses of a plan).
    obstacles : (M, 3) array
        Circular obstacles ``[x, y, radius]`` [m].
    waypoints : (W, 2) array
        Waypoint positions [m].
    start : (2,) array
        Where the route begins [m] (the first point of the drawn route).
    hypotheses : tuple of str
        Labels of the mode probabilities (``healthy``, ``wheel 1 locked``, ...).
    name : str
        What is driven (scenario or robot name): the diagnostics' hardware id.
    """

    wheel_angles: FloatArray
    body_radius: float
    wheel_radius: float
    footprint_radius: float
    dt: float
    obstacles: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    waypoints: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    start: FloatArray = field(default_factory=lambda: np.zeros(2))
    hypotheses: tuple[str, ...] = ()
    name: str = "omnifault"

    @classmethod
    def build(
        cls,
        wheel_angles: ArrayLike,
        body_radius: float,
        wheel_radius: float,
        footprint_radius: float,
        dt: float,
        obstacles: ArrayLike = (),
        waypoints: ArrayLike = (),
        start: ArrayLike = (0.0, 0.0),
        hypotheses: Sequence[str] = (),
        name: str = "omnifault",
    ) -> RobotScene:
        """A scene from array-likes, checked (``ValueError`` naming the field)."""
        angles = np.asarray(wheel_angles, dtype=float).reshape(-1)
        if angles.size < 3:
            raise ValueError(f"wheel_angles must hold >= 3 angles, got {angles.size}")
        for label, v in (("body_radius", body_radius), ("wheel_radius", wheel_radius),
                         ("footprint_radius", footprint_radius), ("dt", dt)):  # fmt: skip
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{label} must be a finite number > 0, got {v!r}")
        obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        wps = np.asarray(waypoints, dtype=float)
        wps = wps.reshape(-1, wps.shape[-1])[:, :2] if wps.size else np.zeros((0, 2))
        return cls(
            wheel_angles=angles, body_radius=float(body_radius), wheel_radius=float(wheel_radius),
            footprint_radius=float(footprint_radius), dt=float(dt), obstacles=obs,
            waypoints=wps, start=np.asarray(start, dtype=float).reshape(-1)[:2],
            hypotheses=tuple(hypotheses), name=name,
        )  # fmt: skip

    @property
    def n_wheels(self) -> int:
        return int(self.wheel_angles.shape[0])

    @property
    def joint_names(self) -> list[str]:
        """``wheel_1 .. wheel_n`` (the numbering of ``trajectory.csv``)."""
        return [f"wheel_{j}" for j in range(1, self.n_wheels + 1)]

    @property
    def probability_keys(self) -> list[str]:
        """Diagnostic keys of the mode probabilities: ``p_healthy``, ``p_wheel_1_locked``, ...
        (the column names of ``trajectory.csv``)."""
        return [f"p_{slug(h)}" for h in self.hypotheses]


@dataclass(slots=True)
class StepRecord:
    """One control period, stamped at its start ``t``.

    Attributes
    ----------
    t : float
        Time [s] (simulation time, or a robot's clock).
    x_hat : (3,) array
        Pose estimate ``[x, y, phi]`` [m, m, rad].
    omega_cmd : (n,) array
        Wheel-speed command [rad/s] held over the period.
    covariance : (3, 3) array or None
        Covariance of ``x_hat`` (None: unknown, logged as zeros).
    twist_hat : (3,) array or None
        Body twist ``[vx, vy, wz]`` [m/s, m/s, rad/s] of the estimate.
    q_true, twist_true : (3,) arrays or None
        True pose and body twist (a simulator's; None on a robot: no ``/ground_truth/odom``).
    omega_actual : (n,) array or None
        Wheel speeds actually turned (or measured) [rad/s] (None: no ``/wheels/state``).
    probabilities : (H,) array
        Mode probabilities, in the order of :attr:`RobotScene.hypotheses`.
    decided_mode : int
        0 healthy, ``j`` wheel ``j`` decided failed, -1 uncontrollable.
    kind : str
        Fault kind of the decided wheel (``locked``, ``stuck``, ...; "" while healthy).
    status : str
        The planner's status of this period (``converged``, ``fallback``, ...).
    plan : (N+1, 3) array or None
        Planned poses, one control period apart, from ``t``.
    waypoint_index : int
        0-based index of the waypoint being tracked.
    """

    t: float
    x_hat: FloatArray
    omega_cmd: FloatArray
    covariance: FloatArray | None = None
    twist_hat: FloatArray | None = None
    q_true: FloatArray | None = None
    twist_true: FloatArray | None = None
    omega_actual: FloatArray | None = None
    probabilities: FloatArray = field(default_factory=lambda: np.zeros(0))
    decided_mode: int = 0
    kind: str = ""
    status: str = ""
    plan: FloatArray | None = None
    waypoint_index: int = 0


@dataclass
class StepBatch:
    """Consecutive control periods as columns (``B`` rows): what :meth:`RunLogger.log_batch`
    encodes at once. Fields as in :class:`StepRecord`, stacked; an optional field is None for
    the whole batch or given for every row; ``plan`` rows without a plan are NaN.

    Attributes
    ----------
    t : (B,); x_hat : (B, 3); omega_cmd : (B, n)
    covariance : (B, 3, 3) or None; twist_hat, q_true, twist_true : (B, 3) or None
    omega_actual : (B, n) or None; probabilities : (B, H)
    decided_mode, waypoint_index : (B,) int
    kind, status : list of B str
    plan : (B, N+1, 3) or None
    """

    t: FloatArray
    x_hat: FloatArray
    omega_cmd: FloatArray
    probabilities: FloatArray
    decided_mode: NDArray[np.int64]
    waypoint_index: NDArray[np.int64]
    kind: list[str]
    status: list[str]
    covariance: FloatArray | None = None
    twist_hat: FloatArray | None = None
    q_true: FloatArray | None = None
    twist_true: FloatArray | None = None
    omega_actual: FloatArray | None = None
    plan: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def from_records(cls, records: Sequence[StepRecord]) -> StepBatch:
        """Stack records (an optional field missing from some record is dropped for all)."""
        if not records:
            raise ValueError("a batch needs at least one record")

        def stack(name: str) -> FloatArray | None:
            values = [getattr(r, name) for r in records]
            if any(v is None for v in values):
                return None
            return np.array(values, dtype=float)

        H = len(records[0].probabilities)
        return cls(
            t=np.array([r.t for r in records], dtype=float),
            x_hat=np.array([r.x_hat for r in records], dtype=float),
            omega_cmd=np.array([r.omega_cmd for r in records], dtype=float),
            probabilities=np.array([r.probabilities for r in records], dtype=float).reshape(
                len(records), H),
            decided_mode=np.array([r.decided_mode for r in records], dtype=np.int64),
            waypoint_index=np.array([r.waypoint_index for r in records], dtype=np.int64),
            kind=[r.kind for r in records], status=[r.status for r in records],
            covariance=stack("covariance"), twist_hat=stack("twist_hat"), q_true=stack("q_true"),
            twist_true=stack("twist_true"), omega_actual=stack("omega_actual"),
            plan=stack_plans([r.plan for r in records]),
        )  # fmt: skip


def stack_plans(plans: Sequence[ArrayLike | None]) -> FloatArray | None:
    """Plans ``(B, N+1, 3)``, NaN rows where a period had none (None: no plan at all)."""
    if all(p is None for p in plans):
        return None
    arrays = [None if p is None else np.asarray(p, dtype=float) for p in plans]
    n = max(len(p) for p in arrays if p is not None)
    out = np.full((len(arrays), n, 3), np.nan)
    for i, p in enumerate(arrays):
        if p is not None:
            out[i, : len(p)] = p
    return out


def slug(label: str) -> str:
    """``"wheel 1 locked"`` -> ``"wheel_1_locked"`` (as the columns of ``trajectory.csv``)."""
    return "".join(c if c.isalnum() else "_" for c in label.lower()).strip("_")
