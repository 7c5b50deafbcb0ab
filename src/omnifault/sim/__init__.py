"""Closed-loop simulation: mission, controllers, plants, pose and obstacle sensors, the loop,
contacts with obstacles, results and metrics."""

from omnifault.sim.controllers import (
    CONTROLLERS,
    DONE,
    UNCONTROLLABLE,
    BlindnessWatch,
    Controller,
    ControlStep,
    MissionProbing,
    NMPCController,
    ObstacleObserver,
    Planner,
    StepObserver,
    make_detector,
)
from omnifault.sim.encounters import Contact, EncounterMonitor, escape_speed
from omnifault.sim.loop import Simulator, as_scenario, make_plant, run_scenario, self_test
from omnifault.sim.metrics import (
    DetectionMetrics,
    EncounterMetrics,
    FaultRecord,
    MissionMetrics,
    SolverMetrics,
    distance_to_polyline,
)
from omnifault.sim.mission import Mission
from omnifault.sim.obstacle_sensor import ObstacleSensor
from omnifault.sim.plant import KinematicPlant, PathSampling, Plant, PoseSensor
from omnifault.sim.recording import RunRecorder, write_result
from omnifault.sim.result import SimResult
from omnifault.sim.trace import Trace

__all__ = [
    "CONTROLLERS",
    "DONE",
    "UNCONTROLLABLE",
    "BlindnessWatch",
    "MissionProbing",
    "Contact",
    "ControlStep",
    "Controller",
    "DetectionMetrics",
    "EncounterMetrics",
    "EncounterMonitor",
    "FaultRecord",
    "KinematicPlant",
    "Mission",
    "MissionMetrics",
    "NMPCController",
    "ObstacleObserver",
    "ObstacleSensor",
    "PathSampling",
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
    "escape_speed",
    "make_detector",
    "make_plant",
    "run_scenario",
    "self_test",
    "write_result",
]
