"""Fault detection and isolation: EKF, EKF bank with Bayesian mode probabilities, decision logic.

Modules: :mod:`.ekf` (one filter), :mod:`.detector` (:class:`FaultDetector`, which runs
:mod:`.bank`, :mod:`.robust`, :mod:`.calibration`, :mod:`.probabilities`, :mod:`.decision`,
:mod:`.recovery`, :mod:`.kind` and :mod:`.free_wheel`), :mod:`.output` (what it reports),
:mod:`.bound` and :mod:`.history` (the information bound on the delay), :mod:`.blindness`
(the same divergence forward over planned commands: which failures a plan would not show),
:mod:`.scoring`
(decisions against true faults), :mod:`.settings`; :mod:`.obstacle_tracker`
(:class:`ObstacleTracker`: constant-velocity Kalman filters of moving obstacles and their
forecasts over a horizon).

>>> from omnifault.estimation import FaultDetector, DetectorSettings
>>> from omnifault.model import RobotParams
>>> det = FaultDetector(RobotParams(), dt=0.1, settings=DetectorSettings())
>>> det.hypotheses
('healthy', 'wheel 1 failed', 'wheel 2 failed', 'wheel 3 failed')
"""

from omnifault.estimation.bound import divergence_curves, information_bound
from omnifault.estimation.decision import FaultDecision
from omnifault.estimation.detector import FaultDetector, Phase
from omnifault.estimation.ekf import EKF
from omnifault.estimation.obstacle_tracker import PREDICTION_MODES, ObstacleTracker
from omnifault.estimation.output import STATUSES, DetectorOutput, DetectorStatus
from omnifault.estimation.scoring import ONSET_TOLERANCE_S, DetectionScore, score_detection
from omnifault.estimation.settings import DetectorSettings

__all__ = [
    "EKF",
    "ONSET_TOLERANCE_S",
    "PREDICTION_MODES",
    "STATUSES",
    "DetectionScore",
    "DetectorOutput",
    "DetectorSettings",
    "DetectorStatus",
    "FaultDecision",
    "FaultDetector",
    "ObstacleTracker",
    "Phase",
    "divergence_curves",
    "information_bound",
    "score_detection",
]
