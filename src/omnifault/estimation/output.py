"""What the fault detector reports after each step: its status and the :class:`DetectorOutput`."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation.decision import DecisionEvent, FaultDecision

FloatArray = NDArray[np.float64]


class DetectorStatus(StrEnum):
    """Status of the detector; a ``str``, so ``status == "fault"`` holds for ``FAULT``.

    ``HEALTHY``: no decision, the healthy mode probable, every wheel observable now.
    ``UNDETERMINED``: no decision, and the robot is at rest, or some wheel would not show a lock
    now, or the healthy mode is no longer probable. ``FAULT``: one wheel decided failed.
    ``UNCONTROLLABLE``: a second wheel decided failed: stop the robot. ``RECOVERED``: a decision
    was withdrawn (the wheel turns again: a transient jam), the healthy model is back and no
    decision is in force.
    """

    HEALTHY = "healthy"
    FAULT = "fault"
    UNDETERMINED = "undetermined"
    UNCONTROLLABLE = "uncontrollable"
    RECOVERED = "recovered"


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
    kind_confidence : float or None
        Posterior probability of ``kind`` (:mod:`.kind`).
    rejected : bool
        This sample was rejected by the outlier gate (:mod:`.robust`).
    rejected_samples, relocalisations : int
        Samples rejected and re-localisations since reset.
    calibration_scale : (n,)
        Estimated true over nominal radius of each wheel (:mod:`.calibration`).
    calibration_body_scale : float
        Estimated true over nominal body radius.
    calibration_std : (n+1,)
        Standard deviations of the wheel scales and of the yaw scale (nominal over true body
        radius).
    events : tuple of DecisionEvent
        The decision history: decided, second fault, kind changes, recovered.
    probe : (n,)
        Command [rad/s] to add on wheels the model says do not drive, so that a wheel that
        turns again shows (zeros when there is none).
    free_wheels : tuple of int
        Decided wheels (1-based) found free-spinning: the controller's model leaves them out
        instead of holding them (more than three wheels, :func:`omnifault.model.wheel_mix`).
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
    kind_confidence: float | None = None
    rejected: bool = False
    rejected_samples: int = 0
    relocalisations: int = 0
    calibration_scale: FloatArray = field(default_factory=lambda: np.ones(0))
    calibration_body_scale: float = 1.0
    calibration_std: FloatArray = field(default_factory=lambda: np.zeros(0))
    events: tuple[DecisionEvent, ...] = ()
    probe: FloatArray = field(default_factory=lambda: np.zeros(0))
    free_wheels: tuple[int, ...] = ()
