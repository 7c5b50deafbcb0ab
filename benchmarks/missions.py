"""Missions shared by the benchmarks: built once here, run by ``mission.py`` and
``mujoco_missions.py``."""

from __future__ import annotations

from omnifault.config import Scenario, load_scenario, scenario_from_dict


def sixty_second_mission() -> Scenario:
    """The paper's waypoints twice with wheel 3 locked at 10 s: exactly 600 control steps of
    0.1 s on any plant (the second lap is not finished by 60 s, so the run does not end early).
    """
    d = load_scenario("paper").model_dump(mode="json")
    d["name"] = "paper-60s"
    d["waypoints"] = d["waypoints"] * 2
    d["duration"] = 60.0
    d["faults"] = [{"wheel": 3, "time": 10.0, "kind": "locked"}]
    return scenario_from_dict(d, "60 s benchmark mission")
