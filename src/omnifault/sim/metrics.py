"""Mission metrics: typed records of ``metrics.json`` and how they are computed from a run.

:class:`MissionMetrics` (with :class:`DetectionMetrics`, :class:`SolverMetrics` and
:class:`FaultRecord`) is what ``metrics.json`` holds, key for key: ``to_dict()`` writes it and
``from_dict()`` reads it back. Detection is scored by the one scorer of the package,
:func:`omnifault.estimation.score_detection`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.estimation import FaultDecision, score_detection
from omnifault.model import Fault, clearance
from omnifault.sim.mission import Mission

FloatArray = NDArray[np.float64]

#: Mission statuses.
STATUSES: tuple[str, ...] = ("completed", "timeout", "uncontrollable", "collision")


@dataclass(frozen=True)
class FaultRecord:
    """A true fault: wheel (1-based), onset [s], kind, and its end [s] (None: permanent)."""

    wheel: int
    time_s: float
    kind: str
    until_s: float | None = None


@dataclass(frozen=True)
class DetectionMetrics:
    """How the detector did on the first fault.

    ``detected`` is ``None`` (and so are the other fields but ``false_alarms`` and the
    detector's own record) when detection does not apply to the controller (the oracle);
    ``bound_s`` is ``None`` unless the information bound was asked for (and there is a fault
    with a kinematic model to bound). ``kind`` is the detector's final answer and
    ``kind_confidence`` its posterior probability. ``decisions`` is the decision history
    (``{time_s, wheel, kind, event}``, event ``decided``, ``second fault``, ``kind`` or
    ``recovered``), ``rejected_samples`` the pose samples the outlier gate rejected and
    ``calibration`` the final estimate ``{wheel_scale: [...], body_scale, wheel_scale_std:
    [...], body_scale_std, motor_lag_s}`` (true over nominal radii; the motors' identified lag
    [s], None while none is in force: :mod:`omnifault.estimation.lag`). ``blind_s`` ``{"wheel
    1": s, ...}`` is how long the plan left each wheel's failure out of sight (None: the
    controller does not say; :mod:`omnifault.estimation.blindness`), ``self_test`` the report of
    the self-test before departure (None when none ran;
    :class:`omnifault.runtime.SelfTestReport`). ``probing_s`` is the time the navigator spent
    probing inside the mission and ``probe_excursion_m`` / ``probe_heading_deg`` the largest
    open-loop displacement and heading change of the extra commands it sent over a spell, on the
    healthy model, each period's from the pose the robot had (None: the controller does not
    probe; :mod:`omnifault.runtime.mission_probe`).
    """

    detected: bool | None = False
    wheel: int | None = None
    time_s: float | None = None
    delay_s: float | None = None
    bound_s: float | None = None
    false_alarms: int = 0
    kind: str | None = None
    kind_confidence: float | None = None
    decisions: list[dict[str, Any]] = field(default_factory=list)
    rejected_samples: int = 0
    calibration: dict[str, Any] | None = None
    blind_s: dict[str, float] | None = None
    self_test: dict[str, Any] | None = None
    probing_s: float | None = None
    probe_excursion_m: float | None = None
    probe_heading_deg: float | None = None


@dataclass(frozen=True)
class SolverMetrics:
    """Solve times [ms] of the steps whose planner ran, the failures and fallbacks, and the
    obstacles: most kept as constraints at one step, and steps at which some obstacle within
    the horizon's reach had no room in the compiled slots."""

    steps: int = 0
    median_ms: float | None = None
    p95_ms: float | None = None
    max_ms: float | None = None
    failures: int = 0
    fallbacks: int = 0
    obstacles_considered_max: int = 0
    obstacles_dropped_steps: int = 0


@dataclass(frozen=True)
class EncounterMetrics:
    """Contacts with obstacles (:mod:`omnifault.sim.encounters`).

    ``contacts`` counts episodes of negative clearance (per obstacle), ``contacts_unavoidable``
    those in which the obstacle closed in faster than the robot could move away from it;
    ``first_contact_s`` is when the first began. With moving obstacles the clearance is
    checked within each control period, against where the obstacles truly are then;
    ``min_clearance_moving_m`` is the smallest to a moving one.
    """

    moving_obstacles: int = 0
    contacts: int = 0
    contacts_unavoidable: int = 0
    first_contact_s: float | None = None
    min_clearance_moving_m: float | None = None


@dataclass(frozen=True)
class MissionMetrics:
    """``metrics.json`` of one run.

    ``collisions`` counts the control periods with a contact (footprint overlapping an
    obstacle: at the step's pose with static obstacles only; with moving ones anywhere within
    the period), ``collisions_unavoidable`` those of them whose every contact was unavoidable
    (see :class:`EncounterMetrics`).

    ``fault_case`` is what the controller's model said at the end: ``none``, ``single``,
    ``double-controllable`` (two failed wheels that leave the base controllable: it drove on)
    or ``double-uncontrollable`` (it stopped); None for a controller that does not say.
    ``stop_after_decision_s`` (``double-uncontrollable`` only): from the decision to a zero
    command, plus the braking time of the last command at the wheel-rate limit if there is one.
    """

    scenario: str
    seed: int
    controller: str
    status: str
    completed: bool
    waypoints_reached: int
    waypoints_total: int
    time_to_goal_s: float | None
    tracking_rmse_m: float
    min_clearance_m: float | None
    collisions: int
    collisions_unavoidable: int = 0
    faults: list[FaultRecord] = field(default_factory=list)
    detection: DetectionMetrics = field(default_factory=DetectionMetrics)
    solver: SolverMetrics = field(default_factory=SolverMetrics)
    encounters: EncounterMetrics = field(default_factory=EncounterMetrics)
    fault_case: str | None = None
    stop_after_decision_s: float | None = None
    wall_time_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The ``metrics.json`` mapping (keys in file order)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MissionMetrics:
        """Read a ``metrics.json`` mapping back (unknown keys are an error)."""
        d = dict(d)
        d["faults"] = [FaultRecord(**f) for f in d.get("faults") or []]
        d["detection"] = DetectionMetrics(**(d.get("detection") or {}))
        d["solver"] = SolverMetrics(**(d.get("solver") or {}))
        d["encounters"] = EncounterMetrics(**(d.get("encounters") or {}))
        return cls(**d)

    def replace(self, **changes: Any) -> MissionMetrics:
        return dataclasses.replace(self, **changes)


def solver_metrics(
    solve_ms: ArrayLike,
    statuses: Sequence[str],
    considered: ArrayLike = (),
    dropped: ArrayLike = (),
) -> SolverMetrics:
    """Solve-time statistics of the steps whose planner ran (not ``done``/``uncontrollable``
    /``skipped``/``scripted``/``stopped`` by the watchdog) and the obstacle counts per step."""
    c = np.asarray(considered, dtype=np.int64)
    d = np.asarray(dropped, dtype=np.int64)
    obstacles = {
        "obstacles_considered_max": int(c.max(initial=0)),
        "obstacles_dropped_steps": int(np.count_nonzero(d)),
    }
    ms = np.asarray(solve_ms, dtype=float)
    idle = ("skipped", "uncontrollable", "done", "scripted", "stopped")
    ran = np.array([s not in idle for s in statuses], dtype=bool)
    ms = ms[ran] if ran.size else ms[:0]
    failures = sum(s == "failed" for s in statuses)
    fallbacks = sum(s == "fallback" for s in statuses)
    if ms.size == 0:
        return SolverMetrics(failures=failures, fallbacks=fallbacks, **obstacles)
    return SolverMetrics(
        steps=int(ms.size),
        median_ms=float(np.median(ms)),
        p95_ms=float(np.percentile(ms, 95)),
        max_ms=float(np.max(ms)),
        failures=int(failures),
        fallbacks=int(fallbacks),
        **obstacles,
    )


def distance_to_polyline(points: ArrayLike, polyline: ArrayLike) -> FloatArray:
    """Distance [m] from each point ``(K, 2+)`` to the polyline ``(W, 2)`` (segments joined)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
    poly = np.asarray(polyline, dtype=float)[:, :2]
    if poly.shape[0] == 1:
        return np.linalg.norm(pts - poly[0], axis=1)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    len2 = np.maximum(np.sum(ab**2, axis=1), 1e-300)
    ap = pts[:, None, :] - a[None, :, :]
    s = np.clip(np.sum(ap * ab[None], axis=2) / len2[None], 0.0, 1.0)
    closest = a[None] + s[..., None] * ab[None]
    return np.min(np.linalg.norm(pts[:, None, :] - closest, axis=2), axis=1)


def rms(values: ArrayLike) -> float:
    v = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(v**2))) if v.size else float("nan")


def format_value(v: Any, digits: int = 2, missing: str = "–") -> str:
    """A metric for a table: floats to ``digits`` decimals, booleans as yes/no, None as
    ``missing``."""
    if v is None:
        return missing
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def contact_episodes(clear: ArrayLike) -> int:
    """Runs of consecutive negative entries of a per-step clearance ``(K,)``, or summed over
    the columns of ``(K, M)`` (one per obstacle); NaN is not negative.

    >>> contact_episodes([[1.0, -1.0], [-1.0, -1.0], [1.0, 2.0], [-1.0, 2.0]])
    3
    """
    neg = np.asarray(clear, dtype=float) < 0
    if neg.ndim == 1:
        neg = neg[:, None]
    if not neg.size:
        return 0
    return int(np.count_nonzero(neg[1:] & ~neg[:-1]) + np.count_nonzero(neg[0]))


def clearance_and_tracking(q: ArrayLike, mission: Mission) -> tuple[FloatArray, FloatArray]:
    """Per step: smallest clearance to any obstacle at its position (``x, y``) [m] (NaN
    without obstacles) and distance to the reference polyline [m]."""
    qa = np.asarray(q, dtype=float).reshape(-1, 3)
    K = qa.shape[0]
    obstacles = list(mission.obstacles)
    if obstacles and K:
        clear = np.min(clearance(qa, obstacles, mission.footprint_radius), axis=1)
    else:
        clear = np.full(K, np.nan)
    track = distance_to_polyline(qa, mission.path) if K else np.zeros(0)
    return clear, track


def detection_metrics(
    decisions: Sequence[FaultDecision],
    faults: Sequence[Fault],
    *,
    applicable: bool = True,
    kind: str | None = None,
    bound_s: float | None = None,
    kind_confidence: float | None = None,
    events: Sequence[dict[str, Any]] = (),
    rejected_samples: int = 0,
    calibration: dict[str, Any] | None = None,
    blind_s: dict[str, float] | None = None,
    self_test: dict[str, Any] | None = None,
    probing_s: float | None = None,
    probe_excursion_m: float | None = None,
    probe_heading_deg: float | None = None,
) -> DetectionMetrics:
    """Score the detector's ``decisions`` against the true ``faults`` of the run.

    ``applicable=False`` (the oracle) reports detection as not applicable (``None``) but still
    counts false alarms; ``kind`` is the fault model the detector ended with (and
    ``kind_confidence`` its probability); ``events``, ``rejected_samples``, ``calibration``,
    ``blind_s``, ``self_test``, ``probing_s``, ``probe_excursion_m`` and
    ``probe_heading_deg`` are the record,
    reported as they are.
    """
    score = score_detection(decisions, faults)
    record: dict[str, Any] = dict(
        decisions=list(events), rejected_samples=rejected_samples, calibration=calibration,
        blind_s=blind_s, self_test=self_test, probing_s=probing_s,
        probe_excursion_m=probe_excursion_m, probe_heading_deg=probe_heading_deg,
    )
    if not applicable and faults:
        return DetectionMetrics(detected=None, false_alarms=score.false_alarms, **record)
    return DetectionMetrics(
        detected=score.detected,
        wheel=score.wheel,
        time_s=score.time_s,
        delay_s=score.delay_s,
        bound_s=bound_s,
        false_alarms=score.false_alarms,
        kind=kind if score.detected else None,
        kind_confidence=kind_confidence if score.detected and kind is not None else None,
        **record,
    )
