"""Closed-loop simulation: plants, sensor, the loop, results and metrics."""

from omnifault.sim.loop import CONTROLLERS, Simulator, make_plant, run_scenario
from omnifault.sim.metrics import distance_to_polyline
from omnifault.sim.plant import KinematicPlant, Plant, PoseSensor
from omnifault.sim.result import SimResult

__all__ = [
    "CONTROLLERS",
    "KinematicPlant",
    "Plant",
    "PoseSensor",
    "SimResult",
    "Simulator",
    "distance_to_polyline",
    "make_plant",
    "run_scenario",
]
