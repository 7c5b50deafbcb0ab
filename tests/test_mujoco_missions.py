"""Fault-aware missions on the MuJoCo plant, and the free-spinning wheel.

A free-spinning wheel (motor dead, no brake) is held at no speed: the base's momentum sets it.
The detector isolates it as ``wheel j failed`` and then adopts its ``wheel j free-spinning``
model; without that hypothesis the lag of the decided filter is taken for a second failure and
the robot is stopped (see ``omnifault.estimation.detector``, ``benchmarks/mujoco_missions.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError

from omnifault.config import scenario_from_dict
from omnifault.estimation import DetectorSettings, FaultDetector
from omnifault.model import RobotParams, step_exact, wrap_angle

P3 = RobotParams()
DT = 0.1


# --------------------------------------------------------------------------- detector alone
def exciting(t: float) -> np.ndarray:
    """Wheel speeds that vary in size and sign on every wheel [rad/s]."""
    return np.array([
        4 * math.sin(0.5 * t) + 2.5,
        5 * math.cos(0.3 * t) - 1.0,
        3.5 * math.sin(0.7 * t + 1.0) + 1.5,
    ])


def run_free_like(
    wheel: int, onset: float, kind: str, settings: DetectorSettings | None = None,
    duration: float = 30.0, seed: int = 0, second: tuple[int, float] | None = None,
):
    """Kinematic truth with wheel ``wheel`` locked, or free-spinning as momentum would make it.

    The free wheel's speed is not the command: it keeps its speed at the onset, decays with a
    5 s time constant and follows 0.3 x the speed changes of the other two wheels (the inertial
    coupling of the MuJoCo base is of that size). ``second = (wheel, onset)`` locks another
    wheel later.
    """
    rng = np.random.default_rng(seed)
    det = FaultDetector(P3, DT, settings or DetectorSettings())
    q = np.zeros(3)
    det.reset(q + rng.normal(0, 0.01, 3))
    j = wheel - 1
    others = [i for i in range(3) if i != j]
    a_prev = exciting(0.0)
    outs = []
    for k in range(int(round(duration / DT))):
        t = k * DT
        w = exciting(t)
        a = w + rng.normal(0, 0.05, 3)
        if t >= onset:
            if kind == "locked":
                a[j] = 0.0
            else:
                a[j] = a_prev[j] * math.exp(-DT / 5.0) + 0.3 * float(
                    np.sum(a[others] - a_prev[others])
                )
        if second is not None and t >= second[1]:
            a[second[0] - 1] = 0.0
        a_prev = a
        q = np.asarray(step_exact(P3, q, a, DT))
        z = q + rng.normal(0, 0.01, 3)
        z[2] = float(wrap_angle(z[2]))
        outs.append(det.step(w, z))
    return det, outs


@pytest.mark.parametrize("wheel", [1, 2, 3])
def test_free_like_wheel_is_adopted_as_free_and_no_second_fault(wheel):
    det, outs = run_free_like(wheel, 10.0, "free")
    assert [d.wheel for d in det.decisions] == [wheel]
    assert det.decisions[0].time_s >= 10.0
    last = outs[-1]
    assert last.status == "fault" and last.kind == "free"
    assert last.gamma_hat[wheel - 1] == 0.0
    assert last.hypotheses[wheel] == f"wheel {wheel} free-spinning"
    assert last.hypotheses[0] == "healthy" and len(last.probabilities) == 4
    # the kind turned to free some time after the decision, never before it
    t_free = next(o.t for o in outs if o.kind == "free")
    assert t_free > det.decisions[0].time_s


@pytest.mark.parametrize("wheel", [1, 2, 3])
def test_locked_wheel_is_not_taken_for_free_spinning(wheel):
    det, outs = run_free_like(wheel, 10.0, "locked")
    assert [d.wheel for d in det.decisions] == [wheel]
    assert all(o.kind in (None, "locked") for o in outs)
    last = outs[-1]
    assert last.hypotheses[wheel] == f"wheel {wheel} failed"
    assert last.hypotheses[0] == "healthy"
    np.testing.assert_array_equal(last.offset_hat, 0.0)


@pytest.mark.parametrize("wheel", [1, 3])
def test_without_the_free_hypothesis_the_lag_is_not_taken_for_a_second_fault(wheel):
    """The held (stuck/locked) model of a free wheel lags behind it; that lag used to be read as
    a second fault within seconds. A second fault now needs second_fault_confirm_samples above
    the threshold and a second wheel that calibration cannot explain, so the wheel stays
    decided with a held model; without the free-spinning filter no decision is withdrawn."""
    off = DetectorSettings(watch_free_wheel=False)
    det, outs = run_free_like(wheel, 10.0, "free", settings=off)
    assert [d.wheel for d in det.decisions] == [wheel]
    assert all(o.kind != "free" for o in outs)
    assert not any(e.event == "recovered" for e in det.events)
    assert outs[-1].status == "fault"


def test_second_fault_while_the_free_test_runs():
    det, outs = run_free_like(1, 5.0, "locked", second=(3, 12.0), duration=20.0)
    assert [d.wheel for d in det.decisions] == [1, 3]
    assert outs[-1].status == "uncontrollable"
    assert all(o.kind != "free" for o in outs)
    assert outs[-1].hypotheses == ("healthy", "wheel 1 failed", "wheels 1, 2 failed",
                                   "wheels 1, 3 failed")


def test_free_walk_std_is_validated():
    with pytest.raises(ValidationError, match="free_walk_std"):
        DetectorSettings(free_walk_std=0.0)
    with pytest.raises(ValidationError, match="free_walk_std"):
        DetectorSettings(free_walk_std=-1.0)


# --------------------------------------------------------------------------- MuJoCo missions
def short_mission(wheel: int, kind: str, estimator: dict | None = None, seed: int = 3) -> dict:
    """Two waypoints, an obstacle 0.1 m from the straight path, wheel ``wheel`` failing at 2 s."""
    data = {
        "name": "short-physics",
        "duration": 20.0,
        "start": [0.0, 0.0, 0.0],
        "waypoints": [[1.5, 0.0], [1.5, 1.5]],
        "obstacles": [{"x": 0.75, "y": 0.55, "radius": 0.2}],
        "faults": [{"wheel": wheel, "time": 2.0, "kind": kind}],
        "noise": {"seed": seed},
        "plant": "mujoco",
    }
    if estimator:
        data["estimator"] = estimator
    return data


@pytest.fixture(scope="module")
def sim():
    pytest.importorskip("mujoco")
    from omnifault.sim import Simulator

    return Simulator()


@pytest.mark.parametrize("wheel", [1, 2, 3])
def test_locked_wheel_mission_completes_on_the_physics_plant(sim, wheel):
    sc = scenario_from_dict(short_mission(wheel, "locked"))
    assert sc.plant.type == "mujoco"
    res = sim.run(sc, controller="fault-aware")
    m = res.metrics
    assert m.status == "completed"
    assert m.waypoints_reached == 2
    det = m.detection
    assert det.detected and det.wheel == wheel
    assert det.delay_s is not None and 0.0 <= det.delay_s <= 1.0
    assert det.false_alarms == 0
    assert m.collisions == 0 and m.min_clearance_m is not None and m.min_clearance_m > 0.05
    # the model the controller ended with: wheel locked, the others driven
    expected = np.ones(3)
    expected[wheel - 1] = 0.0
    np.testing.assert_array_equal(res.model_gamma[-1], expected)
    assert det.kind != "free"  # not reclassified as free
    assert m.tracking_rmse_m < 0.06


@pytest.mark.parametrize("wheel", [1, 3])
def test_free_spinning_wheel_isolated_adopted_and_mission_completed(sim, wheel):
    res = sim.run(short_mission(wheel, "free"), controller="fault-aware")
    m = res.metrics
    det = m.detection
    assert det.detected and det.wheel == wheel and det.false_alarms == 0
    # a free wheel shows later than a locked one (it coasts), but within a few seconds
    assert det.delay_s is not None and 0.0 < det.delay_s <= 3.0
    assert det.kind == "free"
    assert m.status == "completed" and m.waypoints_reached == 2
    assert m.collisions == 0
    assert np.all(res.model_gamma[-1][[i for i in range(3) if i != wheel - 1]] == 1.0)
    assert res.model_gamma[-1][wheel - 1] == 0.0
    # the physics wheel really did spin on its own (it is not the locked model)
    after = res.t >= 2.0 + 0.5
    assert np.max(np.abs(res.omega_actual[after, wheel - 1])) > 1.0


def test_free_spinning_wheel_without_its_hypothesis_is_not_stopped_as_a_second_fault(sim):
    """Without the free-spinning hypothesis the held model lags behind the wheel; the robot
    used to be stopped as uncontrollable on that lag. The second-fault rule (sustained
    evidence, a second wheel beyond calibration) keeps it going with the held model."""
    res = sim.run(short_mission(1, "free", {"watch_free_wheel": False}), controller="fault-aware")
    m = res.metrics
    assert m.detection.wheel == 1 and m.detection.kind != "free"
    assert not any(e["event"] == "second fault" for e in m.detection.decisions)
    assert m.status == "completed"


# --------------------------------------------------------------------------- the benchmark
def test_benchmark_rows_score_the_missions(sim, benchmark_module):
    """``benchmarks/mujoco_missions.py``: a row per mission from the typed metrics, with the
    information bound, and the kind the detector ended with."""
    mm = benchmark_module("mujoco_missions")
    base = scenario_from_dict(short_mission(2, "locked"))
    kinematic = mm.variant(base, "kinematic", faults=mm.locked_at(2, 2.0))
    assert kinematic.plant.type == "kinematic" and kinematic.faults[0].time == 2.0
    rows = {plant: mm.run("short", plant, mm.variant(base, plant)) for plant in mm.PLANTS}
    for plant, r in rows.items():
        assert r["plant"] == plant and r["status"] == r["expected_status"] == "completed"
        assert r["ok"] and r["waypoints"] == "2/2"
        assert r["true_wheel"] == r["detected_wheel"] == 2 and r["isolation_correct"] is True
        assert r["bound_s"] is not None and 0.0 < r["bound_s"] < 2.0
        assert r["fault_kind"] == "held" and r["false_alarms"] == 0
    assert mm.held_or_free(True, True, "free") == "free"
    assert mm.held_or_free(True, False, None) is None
    assert mm.held_or_free(False, None, None) is None
    df = pd.DataFrame({"detection_detected": [True, True, False, None],
                       "detection_kind": ["locked", "free", None, None]})
    assert mm.final_fault_kinds(df) == {"held": 1, "free": 1}
    sixty = benchmark_module("missions").sixty_second_mission()
    assert sixty.duration == 60.0 and len(sixty.waypoints) == 10
    assert [(f.wheel, f.time, f.kind.value) for f in sixty.faults] == [(3, 10.0, "locked")]
