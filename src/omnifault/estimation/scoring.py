"""Score a detector's decisions against the true faults of a run: the one scorer of the project.

Contract of :func:`score_detection`
-----------------------------------
* Times are seconds since the detector's reset, for the decisions and the fault onsets alike.
* The *first fault* is the one with the earliest onset (ties: the first listed).
* A decision at or after that onset minus :data:`ONSET_TOLERANCE_S` counts as a detection; one
  before it is a false alarm. With no fault every decision is a false alarm.
* The *detection* is the first decision at or after the onset; every later decision (a second
  fault, true or not) is listed in :attr:`DetectionScore.second_fault_decisions`.
* The scorer does not judge whether detection was possible (e.g. an oracle controller that never
  turns the failed wheel): that is the caller's business.

The simulator's metrics (``detection``) and the FDI benchmark's runs are built from these fields.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from omnifault.estimation.decision import FaultDecision
from omnifault.model import Fault

#: A decision this much [s] before the onset still counts as taken at the onset: decision times
#: are sample counts times ``dt`` and onsets often fall on a sample, both rounded.
ONSET_TOLERANCE_S = 1e-9


@dataclass(frozen=True)
class DetectionScore:
    """Outcome of the first fault of a run (or of a fault-free run).

    Attributes
    ----------
    detected : bool
        A decision was taken at or after the first onset (False when fault-free).
    wheel : int or None
        Wheel of that decision; when there is none, of the first decision (a false alarm); None
        without decisions.
    correct_wheel : bool
        Detected, and the wheel is the first fault's.
    time_s, delay_s : float or None
        Time of the detection [s since reset] and its delay after the onset [s].
    false_alarms : int
        Decisions before the first onset (every decision when the run is fault-free).
    first_false_alarm_s : float or None
        Time of the first of them [s].
    second_fault_decisions : tuple of FaultDecision
        Decisions after the detection.
    """

    detected: bool
    wheel: int | None
    correct_wheel: bool
    time_s: float | None
    delay_s: float | None
    false_alarms: int
    first_false_alarm_s: float | None = None
    second_fault_decisions: tuple[FaultDecision, ...] = ()

    @property
    def second_faults(self) -> int:
        """Number of decisions after the detection."""
        return len(self.second_fault_decisions)

    def to_dict(self) -> dict[str, object]:
        """Plain values (decisions as :meth:`FaultDecision.to_dict`), for JSON."""
        return {
            "detected": self.detected,
            "wheel": self.wheel,
            "correct_wheel": self.correct_wheel,
            "time_s": self.time_s,
            "delay_s": self.delay_s,
            "false_alarms": self.false_alarms,
            "first_false_alarm_s": self.first_false_alarm_s,
            "second_fault_decisions": [d.to_dict() for d in self.second_fault_decisions],
        }


def score_detection(decisions: Sequence[FaultDecision], faults: Sequence[Fault]) -> DetectionScore:
    """Compare ``decisions`` (in the order taken) with the true ``faults`` of the run.

    Examples
    --------
    >>> import numpy as np
    >>> d = FaultDecision(5.3, 2, "locked", np.ones(3), np.zeros(3), 0.99)
    >>> sc = score_detection([d], [Fault(wheel=2, time=5.0)])
    >>> sc.detected, sc.correct_wheel, round(sc.delay_s, 3), sc.false_alarms
    (True, True, 0.3, 0)
    >>> score_detection([d], []).false_alarms
    1
    """
    if not faults:
        early, late = list(decisions), []
        first_wheel = None
        onset = 0.0
    else:
        first = min(faults, key=lambda f: f.time)
        onset, first_wheel = first.time, first.wheel
        early = [d for d in decisions if d.time_s < onset - ONSET_TOLERANCE_S]
        late = [d for d in decisions if d.time_s >= onset - ONSET_TOLERANCE_S]
    first_fa = early[0].time_s if early else None
    if not late:
        wheel = decisions[0].wheel if decisions else None
        return DetectionScore(False, wheel, False, None, None, len(early), first_fa)
    d = late[0]
    return DetectionScore(
        True, d.wheel, d.wheel == first_wheel, d.time_s, d.time_s - onset, len(early), first_fa,
        tuple(late[1:]),
    )
