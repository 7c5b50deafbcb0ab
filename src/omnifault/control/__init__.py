"""Fault-aware NMPC with obstacle avoidance, and waypoint references (paper section IV).

>>> from omnifault.control import NMPC, NMPCSettings, StepInfo, WaypointReference
"""

from omnifault.control.nmpc import NMPC, STATUSES, StepInfo
from omnifault.control.reference import WaypointReference
from omnifault.control.settings import NMPCSettings, SolverSettings

__all__ = ["NMPC", "STATUSES", "NMPCSettings", "SolverSettings", "StepInfo", "WaypointReference"]
