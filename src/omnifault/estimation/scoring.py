"""Score a detector's decisions against the true faults of a run."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

from omnifault.estimation.decision import FaultDecision
from omnifault.model import Fault


@dataclass(frozen=True)
class DetectionScore:
    """Outcome of the first fault of a run.

    Attributes
    ----------
    detected : bool
        A decision was taken at or after the first onset.
    wheel : int or None
        Wheel of that decision.
    correct_wheel : bool
        It names the wheel of the first fault.
    time_s, delay_s : float or None
        Decision time and delay after onset [s].
    false_alarms : int
        Decisions before the first onset (every decision when the run is fault-free).
    """

    detected: bool
    wheel: int | None
    correct_wheel: bool
    time_s: float | None
    delay_s: float | None
    false_alarms: int

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def score_detection(decisions: Sequence[FaultDecision], faults: Sequence[Fault]) -> DetectionScore:
    """Compare ``decisions`` (times since the detector's reset) with the true ``faults``."""
    if not faults:
        return DetectionScore(False, None, False, None, None, len(decisions))
    first = min(faults, key=lambda f: f.time)
    onset = first.time
    early = [d for d in decisions if d.time_s < onset - 1e-9]
    late = [d for d in decisions if d.time_s >= onset - 1e-9]
    if not late:
        return DetectionScore(False, None, False, None, None, len(early))
    d = late[0]
    return DetectionScore(True, d.wheel, d.wheel == first.wheel, d.time_s, d.time_s - onset,
                          len(early))
