"""omnifault: fault-tolerant navigation of omnidirectional mobile robots."""

from omnifault.model import Fault, FaultKind, FaultSchedule, Obstacle, RobotParams

__version__ = "0.1.0"

__all__ = ["Fault", "FaultKind", "FaultSchedule", "Obstacle", "RobotParams", "__version__"]
