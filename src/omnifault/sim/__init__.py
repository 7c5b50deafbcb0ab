"""Closed-loop simulation: mission, controllers, plants, sensor, the loop, results and metrics."""

from omnifault.sim.controllers import (
    CONTROLLERS,
    DONE,
    UNCONTROLLABLE,
    Controller,
    ControlStep,
    NMPCController,
    Planner,
    StepObserver,
    make_detector,
)
from omnifault.sim.loop import Simulator, as_scenario, make_plant, run_scenario
from omnifault.sim.metrics import (
    DetectionMetrics,
    FaultRecord,
    MissionMetrics,
    SolverMetrics,
    distance_to_polyline,
)
from omnifault.sim.mission import Mission
from omnifault.sim.plant import KinematicPlant, Plant, PoseSensor
from omnifault.sim.recording import RunRecorder, write_result
from omnifault.sim.result import SimResult
from omnifault.sim.trace import Trace

__all__ = [
    "CONTROLLERS",
    "DONE",
    "UNCONTROLLABLE",
    "ControlStep",
    "Controller",
    "DetectionMetrics",
    "FaultRecord",
    "KinematicPlant",
    "Mission",
    "MissionMetrics",
    "NMPCController",
    "Plant",
    "Planner",
    "PoseSensor",
    "RunRecorder",
    "SimResult",
    "Simulator",
    "SolverMetrics",
    "StepObserver",
    "Trace",
    "as_scenario",
    "distance_to_polyline",
    "make_detector",
    "make_plant",
    "run_scenario",
    "write_result",
]
