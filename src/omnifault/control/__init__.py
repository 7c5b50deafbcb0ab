"""Fault-aware NMPC with obstacle avoidance, and waypoint references (paper section IV).

>>> from omnifault.control import NMPC, NMPCSettings, StepInfo, WaypointReference
"""

from omnifault.control.backend import Backend, BackendFactory
from omnifault.control.buffers import SolverBuffers
from omnifault.control.codes import SolverStatus, WarmStart
from omnifault.control.nmpc import NMPC
from omnifault.control.outcome import STATUSES, StepInfo
from omnifault.control.reference import WaypointReference
from omnifault.control.settings import NMPCSettings, SolverSettings
from omnifault.control.weights import is_degraded, tracking_weights

__all__ = [
    "NMPC",
    "STATUSES",
    "Backend",
    "BackendFactory",
    "NMPCSettings",
    "SolverBuffers",
    "SolverSettings",
    "SolverStatus",
    "StepInfo",
    "WarmStart",
    "WaypointReference",
    "is_degraded",
    "tracking_weights",
]
