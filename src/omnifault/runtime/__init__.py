"""The robot-side stack for a real robot's control loop: :class:`Navigator` (pose in, wheel
speeds out), with the real-time concerns a simulation hides (irregular sample times, missing or
late poses, a compute deadline, a watchdog), and the probing self-test in place before departure
(:mod:`.self_test`)."""

from omnifault.config.runtime import NavigatorSettings
from omnifault.runtime.navigator import STATUSES, Command, Navigator, NavigatorState, Planner
from omnifault.runtime.self_test import (
    ProbeDesign,
    SelfTestReport,
    design_probe,
    detector_probe,
    run_self_test,
)

__all__ = [
    "STATUSES",
    "Command",
    "Navigator",
    "NavigatorSettings",
    "NavigatorState",
    "Planner",
    "ProbeDesign",
    "SelfTestReport",
    "design_probe",
    "detector_probe",
    "run_self_test",
]
