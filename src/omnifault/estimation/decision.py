"""The fault decision: the latched :class:`FaultDecision`, its rule and the fault's classification.

Design
------
**Decision.** Wheel ``j`` is declared failed when its probability is at least ``threshold`` at
``confirm_samples`` consecutive samples (:class:`ConfirmCounter`); the decision latches and
carries time, wheel, kind and the estimated fault vectors. Starting from the floor the log-odds
must climb ``h = log(threshold / (1 - threshold)) - log(eps)`` nats
(:func:`decision_log_odds`): by Lorden's bound the mean time between false alarms is at least
``exp(h) / (H - 1)`` samples (about 3e7 samples = 900 hours at 10 Hz with the defaults), and
``h`` is also the threshold of the information bound (:mod:`omnifault.estimation.bound`). The
false-alarm protection is in ``h``, so ``confirm_samples = 1`` by default: a second sample adds
a full sample to every delay (benchmark: median 0.25 -> 0.33 s) for a protection that raising
``h`` gives more cheaply; it is there for sensors with outliers.

**Classification.** The decided hypothesis' filter estimates its wheel's ``(gamma, offset)``;
:func:`classify` constrains and snaps that estimate and names the fault ``locked``, ``stuck``,
``partial`` or, once the free-spinning test has found it
(:mod:`omnifault.estimation.free_wheel`), ``free``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation.settings import DetectorSettings

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FaultDecision:
    """A latched fault decision.

    Attributes
    ----------
    time_s : float
        Time of the decision [s since reset].
    wheel : int
        Failed wheel, 1-based.
    kind : str
        ``locked``, ``stuck`` or ``partial`` (from the estimated parameters at decision time; a
        free-spinning wheel is recognised later, see
        :attr:`omnifault.estimation.DetectorOutput.kind`).
    gamma, offset : (n,) arrays
        Fault vectors the controller should use from then on (estimate at decision time).
    probability : float
        Probability of the decided hypothesis at decision time.
    """

    time_s: float
    wheel: int
    kind: str
    gamma: FloatArray
    offset: FloatArray
    probability: float

    def to_dict(self) -> dict[str, object]:
        return {
            "time_s": self.time_s,
            "wheel": self.wheel,
            "kind": self.kind,
            "gamma": [float(g) for g in self.gamma],
            "offset": [float(o) for o in self.offset],
            "probability": self.probability,
        }


#: Events of the decision history.
EVENTS = ("decided", "second fault", "kind", "recovered")


@dataclass(frozen=True)
class DecisionEvent:
    """One entry of the decision history.

    Attributes
    ----------
    time_s : float
        When [s since reset].
    wheel : int
        The wheel it is about (1-based).
    kind : str
        The fault kind held after the event (for ``recovered``: the kind that was withdrawn).
    event : str
        ``decided`` (first fault), ``second fault``, ``kind`` (the decided fault's kind changed)
        or ``recovered`` (the decision was withdrawn: the healthy model is back).
    confidence : float or None
        Posterior probability of that kind, when known.
    """

    time_s: float
    wheel: int
    kind: str
    event: str
    confidence: float | None = None

    def to_dict(self) -> dict[str, object]:
        return {"time_s": self.time_s, "wheel": self.wheel, "kind": self.kind,
                "event": self.event}  # fmt: skip


@dataclass
class ConfirmCounter:
    """The ``m`` of the decision rule: consecutive samples one hypothesis was above threshold.

    Attributes
    ----------
    candidate : int
        Slot above the threshold at the last sample (-1: none).
    count : int
        Consecutive samples it has been there.
    """

    candidate: int = -1
    count: int = 0

    def observe(self, slot: int, above: bool) -> int:
        """Count one sample of the most probable fault ``slot``; returns the count."""
        if above:
            self.count = self.count + 1 if slot == self.candidate else 1
            self.candidate = slot
        else:
            self.clear()
        return self.count

    def clear(self) -> None:
        self.candidate, self.count = -1, 0


def most_probable_fault(log_p: Sequence[float], skip: int = 0) -> tuple[int, float]:
    """Slot ``>= 1`` (not ``skip``) of the most probable fault hypothesis, and its probability.

    The first of equally probable slots wins.
    """
    best, pbest = -1, -1.0
    for h in range(1, len(log_p)):
        if h == skip:
            continue
        ph = math.exp(log_p[h])
        if ph > pbest:
            best, pbest = h, ph
    return best, pbest


def decision_log_odds(threshold: float, rest_level: float, n_hypotheses: int) -> float:
    """``h`` [nats]: rise of a fault's log-odds against the decided mode that a decision needs.

    From the level ``rest_level`` every fault hypothesis rests at (floor or Markov level) to
    ``threshold``.
    """
    lvl = rest_level
    return math.log(threshold / (1 - threshold)) - math.log(lvl / (1 - (n_hypotheses - 1) * lvl))


def isolation_log_odds(threshold: float) -> float:
    """Log-odds [nats] a fault needs over another fault hypothesis of equal prior."""
    return math.log(threshold / (1 - threshold))


def classify(
    x: FloatArray,
    P: FloatArray,
    settings: DetectorSettings,
    max_wheel_speed: float,
    free: bool = False,
) -> tuple[float, float, str]:
    """Estimated ``(gamma, offset)`` of a hypothesis' wheel, constrained, snapped, named.

    Parameters
    ----------
    x : (5,) array
        Filter state ``[x, y, phi, gamma, offset]``.
    P : (5, 5) array
        Its covariance.
    settings : DetectorSettings
        ``gamma_snap``, ``offset_snap``, ``snap_sigmas``; with neither ``estimate_gamma`` nor
        ``estimate_offset`` the fault is a locked wheel.
    max_wheel_speed : float
        Bound of the offset [rad/s].
    free : bool
        The wheel was found free-spinning: the kind is ``free``.

    Returns
    -------
    gamma, offset, kind : float, float [rad/s], str

    Notes
    -----
    ``gamma`` is projected onto [0, 1], and onto 0 while it cannot be told from a wheel that
    no longer drives (below ``gamma_snap`` within ``snap_sigmas`` standard deviations: a
    controller must not count on a wheel that may be dead). The offset is moved to its
    conditional mean given that ``gamma`` (the projection of the Gaussian estimate onto the
    constraint): when the wheel speed has been nearly constant only ``gamma * omega + offset``
    is known, and this keeps that sum right. It is then snapped to 0 the same way.
    """
    s = settings
    if not (s.estimate_gamma or s.estimate_offset):
        return 0.0, 0.0, "locked"
    g, o = float(x[3]), float(x[4])
    pgg, pog, poo = float(P[3, 3]), float(P[4, 3]), float(P[4, 4])
    k = s.snap_sigmas
    gc = min(max(g, 0.0), 1.0)
    if gc - k * math.sqrt(max(pgg, 0.0)) < s.gamma_snap:
        gc = 0.0
    if pgg > 0 and gc != g:
        o += pog / pgg * (gc - g)
        poo = max(poo - pog**2 / pgg, 0.0)
    vmax = max_wheel_speed
    oc = min(max(o, -vmax), vmax)
    if abs(oc) - k * math.sqrt(poo) < s.offset_snap:
        oc = 0.0
    if free:
        kind = "free"
    elif gc == 0.0:
        kind = "locked" if oc == 0.0 else "stuck"
    else:
        kind = "partial"
    return gc, oc, kind
