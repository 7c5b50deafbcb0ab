"""What the fault detector reports after each step: its status and the :class:`DetectorOutput`."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation.decision import FaultDecision

FloatArray = NDArray[np.float64]


class DetectorStatus(StrEnum):
    """Status of the detector; a ``str``, so ``status == "fault"`` holds for ``FAULT``.

    ``HEALTHY``: no decision, the healthy mode probable, every wheel observable now.
    ``UNDETERMINED``: no decision, and the robot is at rest, or some wheel would not show a lock
    now, or the healthy mode is no longer probable. ``FAULT``: one wheel decided failed.
    ``UNCONTROLLABLE``: a second wheel decided failed: stop the robot.
    """

    HEALTHY = "healthy"
    FAULT = "fault"
    UNDETERMINED = "undetermined"
    UNCONTROLLABLE = "uncontrollable"


#: The status values, as plain strings.
STATUSES: tuple[str, ...] = tuple(s.value for s in DetectorStatus)


@dataclass(frozen=True)
class DetectorOutput:
    """What the detector knows after one step.

    Every array is fresh at each step (the detector keeps no reference to it).

    Attributes
    ----------
    t : float
        Time since reset [s].
    x_hat : (3,)
        Pose estimate of the decided mode [m, m, rad].
    probabilities : (H,)
        Mode probabilities, in the order of ``hypotheses``.
    hypotheses : tuple of str
        Labels of the hypotheses.
    status : DetectorStatus
        ``healthy``, ``undetermined``, ``fault`` or ``uncontrollable`` (see
        :class:`DetectorStatus`).
    decision : FaultDecision or None
        The latest decision in force (the first, then the second).
    gamma_hat, offset_hat : (n,)
        Fault vectors the controller should use now.
    decided_mode : int
        Index of the decided hypothesis (0 healthy, ``j`` wheel ``j``; after a second fault the
        slot of the double-fault hypothesis).
    new_decision : bool
        A decision was taken at this step.
    updated : bool
        The measurement was used (False: missing or non-finite, update skipped).
    log_likelihoods, nis : (H,)
        Per-filter innovation log-likelihood and NIS.
    separation : (H,)
        Per-sample KL divergence [nats] of the measurement predicted by each hypothesis (freshly
        started: nominal mean and parameter prior) from the decided mode's, same state.
    locked_separation : (H,)
        Its mean part: what a wheel locked at the prior mean would show. Below ``freeze_kl`` the
        hypothesis is blind now (status ``undetermined``); for all of them, the robot is at rest.
    innovations : (H, 3); innovation_cov : (H, 3, 3)
    frozen : (H,) bool
        Hypotheses whose probability was frozen at this step.
    kind : str or None
        Current classification of the decided fault: ``locked``, ``stuck``, ``partial``, or
        ``free`` once the wheel was found free-spinning (None while healthy).
    """

    t: float
    x_hat: FloatArray
    probabilities: FloatArray
    hypotheses: tuple[str, ...]
    status: DetectorStatus
    decision: FaultDecision | None
    gamma_hat: FloatArray
    offset_hat: FloatArray
    decided_mode: int
    new_decision: bool = False
    updated: bool = True
    log_likelihoods: FloatArray = field(default_factory=lambda: np.zeros(0))
    nis: FloatArray = field(default_factory=lambda: np.zeros(0))
    separation: FloatArray = field(default_factory=lambda: np.zeros(0))
    locked_separation: FloatArray = field(default_factory=lambda: np.zeros(0))
    innovations: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    innovation_cov: FloatArray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    frozen: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    kind: str | None = None
