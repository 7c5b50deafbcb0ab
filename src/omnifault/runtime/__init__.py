"""The robot-side stack for a real robot's control loop: :class:`Navigator` (pose in, wheel
speeds out), with the real-time concerns a simulation hides (irregular sample times, missing or
late poses, a compute deadline, a watchdog)."""

from omnifault.config.runtime import NavigatorSettings
from omnifault.runtime.navigator import STATUSES, Command, Navigator, NavigatorState, Planner

__all__ = ["STATUSES", "Command", "Navigator", "NavigatorSettings", "NavigatorState", "Planner"]
