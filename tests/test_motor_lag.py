"""Motor-lag identification (:mod:`omnifault.estimation.lag`): the lag learned from the pose
through the plant's own motor model, a failed wheel kept out of it, passive steps unchanged,
probing steps sharper."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from omnifault.estimation import DetectorSettings, FaultDetector
from omnifault.estimation.lag import lag_factors
from omnifault.model import RobotParams, calibrated_twist, se2_exp, wrap_angle
from omnifault.sim.motors import Motors

P3 = RobotParams()
DT = 0.1


def stepped(k: int, rng: np.random.Generator, levels: np.ndarray) -> np.ndarray:
    """Wheel commands [rad/s] that jump to new random levels every 0.8 s (a lag shows after a
    jump)."""
    if k % 8 == 0:
        levels[:] = rng.uniform(-6.0, 6.0, 3)
    return levels.copy()


def run(
    tau: float,
    seconds: float,
    *,
    gamma: tuple[float, float, float] = (1.0, 1.0, 1.0),
    probing: bool = False,
    settings: DetectorSettings | None = None,
    seed: int = 0,
    accel: float | None = None,
) -> tuple[FaultDetector, list]:
    """The detector on a robot whose motors lag ``tau`` [s] (the kinematic plant's motor
    model, :class:`omnifault.sim.motors.Motors`), wheel effectiveness ``gamma``."""
    rng = np.random.default_rng(seed)
    det = FaultDetector(P3, DT, settings or DetectorSettings())
    q = np.zeros(3)
    det.reset(q)
    motors = Motors(3, tau, accel)
    levels = np.zeros(3)
    outs = []
    for k in range(round(seconds / DT)):
        w = stepped(k, rng, levels)
        a = motors.advance(w, DT) * np.asarray(gamma) + rng.normal(0, 0.05, 3)
        q = np.asarray(se2_exp(q, calibrated_twist(P3, a, np.ones(3), 1.0), DT))
        z = q + rng.normal(0, 0.01, 3)
        z[2] = float(wrap_angle(z[2]))
        outs.append(det.step(w, z, probing=probing))
    return det, outs


@pytest.mark.parametrize("tau", [0.02, 0.07, 0.13])
def test_the_lag_factors_are_the_plant_motor_model(tau: float) -> None:
    rng = np.random.default_rng(int(tau * 100))
    m = Motors(3, tau)
    m.speed = rng.uniform(-5, 5, 3)
    s0 = m.speed.copy()
    u = rng.uniform(-5, 5, 3)
    mean = m.advance(u, DT)
    a, f = lag_factors(tau, DT)
    np.testing.assert_allclose(mean, u + (s0 - u) * f, rtol=1e-12)
    np.testing.assert_allclose(m.speed, u + (s0 - u) * a, rtol=1e-12)


@pytest.mark.parametrize("tau", [0.0, 0.05, 0.1, 0.15])
def test_the_motor_lag_is_identified_within_a_grid_step(tau: float) -> None:
    det, _ = run(tau, 20.0, seed=int(tau * 100))
    lag = det.motor_lag
    assert lag.tau is not None
    assert abs(lag.tau - tau) <= 0.03 + 1e-9
    assert det.decisions == []


def test_a_failed_wheel_from_the_start_does_not_hide_the_lag() -> None:
    """Wheel 2 at half its command from the first step: the healthy model misfits, the lag
    models of wheel 2's hypothesis fit, and the lag is still found."""
    det, _ = run(0.1, 20.0, gamma=(1.0, 0.5, 1.0), seed=3)
    lag = det.motor_lag
    assert lag.row == 2
    assert lag.tau is not None and abs(lag.tau - 0.1) <= 0.03 + 1e-9


def test_passive_steps_are_those_of_the_detector_without_identification() -> None:
    """``lag_allowance: probing``: a step that carries no probe is stepped exactly as before
    the identification (the full allowance covers what the lag model does not)."""
    a, oa = run(0.12, 15.0, gamma=(1.0, 1.0, 0.6), seed=5)
    b, ob = run(0.12, 15.0, gamma=(1.0, 1.0, 0.6), seed=5,
                settings=DetectorSettings(identify_motor_lag=False))  # fmt: skip
    assert a.motor_lag.tau is not None and b.motor_lag.tau is None
    for x, y in zip(oa, ob, strict=True):
        np.testing.assert_array_equal(x.probabilities, y.probabilities)
        np.testing.assert_array_equal(x.x_hat, y.x_hat)
    assert [d.time_s for d in a.decisions] == [d.time_s for d in b.decisions]


def test_probing_steps_decide_a_partial_wheel_sooner_with_the_lag_known() -> None:
    """Motors lagging 120 ms, wheel 3 at 60 % of its command: the identified lag replaces
    the allowance for the probing steps and the wheel is named sooner."""
    times = {}
    for probing in (False, True):
        det, _ = run(0.12, 30.0, gamma=(1.0, 1.0, 0.6), seed=7, probing=probing)
        assert det.decisions and det.decisions[0].wheel == 3
        times[probing] = det.decisions[0].time_s
    assert times[True] < times[False]


def test_an_acceleration_limit_keeps_the_allowance_or_a_lag_that_fits() -> None:
    """Motors that ramp at 20 rad/s^2 (not a first-order lag): no false alarm while probing,
    whatever the identification takes them for."""
    det, _ = run(0.05, 30.0, accel=20.0, seed=9, probing=True)
    assert det.decisions == []


def test_lag_allowance_always_uses_the_lag_on_every_step() -> None:
    s = DetectorSettings(lag_allowance="always")
    a, oa = run(0.12, 10.0, seed=5, settings=s)
    b, ob = run(0.12, 10.0, seed=5, probing=True)
    c, oc = run(0.12, 10.0, seed=5)
    for x, y in zip(oa, ob, strict=True):
        np.testing.assert_array_equal(x.probabilities, y.probabilities)
    # and not as the passive steps of the default: the lag was in force and used
    assert a.motor_lag.tau is not None
    assert any(not np.array_equal(x.x_hat, y.x_hat) for x, y in zip(oa, oc, strict=True))


@pytest.mark.parametrize(
    "grid", [[], [0.1, 0.05], [0.0, 0.0], [-0.1, 0.1], [0.0, 3.0], list(np.linspace(0, 1, 17))]
)
def test_a_bad_lag_grid_is_rejected(grid: list[float]) -> None:
    with pytest.raises(ValidationError, match="motor_lag_grid_s"):
        DetectorSettings(motor_lag_grid_s=[float(t) for t in grid])


def test_without_identification_nothing_is_identified() -> None:
    det, _ = run(0.1, 5.0, settings=DetectorSettings(identify_motor_lag=False))
    assert det.motor_lag.tau is None and det.motor_lag.learned_steps == 0


def test_four_wheels_leave_the_identification_off_by_default() -> None:
    """On a base of four wheels the default keeps the allowance (a partial wheel named during a
    probing spell was later taken for a free-spinning one); three wheels identify."""
    det = FaultDetector(RobotParams.preset("mecanum4"), DT)
    assert not det.motor_lag.enabled and det.motor_lag.tau is None
    assert FaultDetector(P3, DT).motor_lag.enabled


@pytest.mark.parametrize("wheel", [1, 2, 3])
def test_lag_allowance_always_does_not_decide_a_one_period_skid(wheel: int) -> None:
    """The lag at every step still lets the next samples reverse a one-period skid: the
    "explains" test judges the samples the lag does not explain with the full allowance
    (without it, wheel 2's skid at 12.05 s was decided)."""
    from test_robust_detector import drive

    for t in (12.05, 23.35, 31.75):
        det, _ = drive(t + 5.0, locked={wheel: (t, t + 0.1)}, seed=wheel,
                       settings=DetectorSettings(lag_allowance="always"))  # fmt: skip
        assert det.decisions == []
