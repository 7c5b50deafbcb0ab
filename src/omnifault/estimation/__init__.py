"""Fault detection and isolation: EKF, EKF bank with Bayesian mode probabilities, decision logic.

>>> from omnifault.estimation import FaultDetector, DetectorSettings
>>> from omnifault.model import RobotParams
>>> det = FaultDetector(RobotParams(), dt=0.1, settings=DetectorSettings())
>>> det.hypotheses
('healthy', 'wheel 1 failed', 'wheel 2 failed', 'wheel 3 failed')
"""

from omnifault.estimation.bound import divergence_curves, information_bound
from omnifault.estimation.detector import (
    STATUSES,
    DetectorOutput,
    FaultDecision,
    FaultDetector,
)
from omnifault.estimation.ekf import EKF
from omnifault.estimation.scoring import DetectionScore, score_detection
from omnifault.estimation.settings import DetectorSettings

__all__ = [
    "EKF",
    "STATUSES",
    "DetectionScore",
    "DetectorOutput",
    "DetectorSettings",
    "FaultDecision",
    "FaultDetector",
    "divergence_curves",
    "information_bound",
    "score_detection",
]
