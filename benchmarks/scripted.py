"""Scripted wheel-speed trajectories and the controller that plays them in the closed loop.

:class:`ScriptedController` is an :class:`omnifault.sim.Controller`: its commands are a function
of time, and it runs the mission's fault detector (:func:`omnifault.sim.make_detector`) on the
measurements, so the package's :class:`omnifault.sim.Simulator` scores the detector as in any
mission. It also records what the FDI benchmark needs: the detector's status at rest and the
wall time of every detector step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from time import perf_counter

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation import FaultDetector
from omnifault.model import RobotParams, inverse_kinematics
from omnifault.sim import DONE, ControlStep, Mission, make_detector

FloatArray = NDArray[np.float64]

#: Commands ``(K, n)`` [rad/s] at the times ``t (K,)`` [s].
Commands = Callable[[FloatArray], FloatArray]


@dataclass(frozen=True)
class Trajectory:
    """A scripted motion: ``qdot(t) -> (phi (K,), qdot (3, K))``, world-frame velocities."""

    name: str
    qdot: Callable[[FloatArray], tuple[FloatArray, FloatArray]]

    def commands(self, params: RobotParams, t: FloatArray) -> FloatArray:
        """Wheel speeds ``(K, n)`` [rad/s] that drive the motion at the times ``t``."""
        phi, qd = self.qdot(t)
        w = inverse_kinematics(params, phi, qd)
        return np.asarray(w, dtype=float).T.reshape(t.size, params.n_wheels)

    def for_robot(self, params: RobotParams) -> Commands:
        """The commands as a function of time for the robot ``params``."""
        return partial(self.commands, params)


def straight(heading_deg: float, speed: float) -> Trajectory:
    h = math.radians(heading_deg)

    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        z = np.zeros_like(t)
        return z, np.vstack([speed * math.cos(h) + z, speed * math.sin(h) + z, z])

    return Trajectory(f"line {heading_deg:g} deg {speed:g} m/s", f)


def rotation(rate: float) -> Trajectory:
    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        z = np.zeros_like(t)
        return rate * t, np.vstack([z, z, rate + z])

    return Trajectory(f"rotate {rate:g} rad/s", f)


def arc(speed: float, rate: float) -> Trajectory:
    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        phi = rate * t
        return phi, np.vstack([speed * np.cos(phi), speed * np.sin(phi), rate + 0 * t])

    return Trajectory(f"arc {speed:g} m/s {rate:g} rad/s", f)


def figure_eight(amplitude: float = 1.2, period: float = 16.0) -> Trajectory:
    om = 2 * math.pi / period

    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        phi = 0.4 * np.sin(om * t)
        qd = np.vstack([
            amplitude * om * np.cos(om * t),
            amplitude * om * np.cos(2 * om * t),
            0.4 * om * np.cos(om * t),
        ])
        return phi, qd

    return Trajectory("figure-eight", f)


def stop_and_go(speed: float = 0.4, heading_deg: float = 30.0, go: float = 4.0,
                stop: float = 3.0) -> Trajectory:
    h = math.radians(heading_deg)

    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        moving = (np.mod(t, go + stop) < go).astype(float)
        z = np.zeros_like(t)
        return z, np.vstack([speed * math.cos(h) * moving, speed * math.sin(h) * moving, z])

    return Trajectory("stop-and-go", f)


def still() -> Trajectory:
    def f(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        z = np.zeros_like(t)
        return z, np.vstack([z, z, z])

    return Trajectory("standing still", f)


def default_trajectories() -> list[Trajectory]:
    """Straight lines (6 headings x 2 speeds), rotations, an arc, figure-eight, stop-and-go,
    standing still."""
    out = [straight(h, v) for v in (0.2, 0.5) for h in (0, 45, 100, 160, 225, 300)]
    out += [rotation(0.6), rotation(-1.0), arc(0.3, 0.3), figure_eight(), stop_and_go(),
            still()]
    return out


class ScriptedController:
    """Plays scripted wheel-speed commands and runs the mission's fault detector.

    The command held over ``[t_k, t_k + dt)`` is ``commands(t)[k]``, evaluated once per mission
    at ``t_k = k dt``. The detector is stepped with the command of the last period and the new
    measurement, as in the paper's system; its decisions do not change the commands.

    Attributes (of the last mission)
    --------------------------------
    rest_steps : int
        Detector updates after a period in which every wheel was commanded to stand still.
    rest_undetermined : int
        Those of them after which the detector said ``undetermined``.
    step_s : list of float
        Wall time of every :meth:`FaultDetector.step` [s].
    """

    def __init__(self, commands: Commands, name: str = "scripted") -> None:
        self.commands = commands
        self.name = name
        self._det: FaultDetector | None = None
        self._hypotheses: tuple[str, ...] = ()
        self.rest_steps = 0
        self.rest_undetermined = 0
        self.step_s: list[float] = []

    @property
    def hypotheses(self) -> tuple[str, ...]:
        return self._hypotheses

    @property
    def detector(self) -> FaultDetector | None:
        return self._det

    @property
    def scores_detection(self) -> bool:
        return True

    @property
    def waypoints_reached(self) -> int:
        return 0

    def reset(self, mission: Mission, z0: FloatArray | None) -> None:
        self._dt = mission.dt
        det = self._det = make_detector(mission)
        det.reset(z0 if z0 is not None else mission.start)
        self._hypotheses = det.hypotheses
        t = np.arange(mission.steps, dtype=float) * mission.dt
        self._u = np.asarray(self.commands(t), dtype=float).reshape(mission.steps, -1)
        self._rest = np.all(np.abs(self._u) < 1e-9, axis=1)
        self._zeros = np.zeros(self._u.shape[1])
        self.rest_steps = 0
        self.rest_undetermined = 0
        self.step_s = []

    def step(self, t: float, z: FloatArray | None, plan: bool = True) -> ControlStep:
        det = self._det
        if det is None:
            raise RuntimeError("reset() the controller with a mission first")
        k = int(round(t / self._dt))
        if k > 0:
            t0 = perf_counter()
            out = det.step(self._u[k - 1], z)
            self.step_s.append(perf_counter() - t0)
            if self._rest[k - 1]:
                self.rest_steps += 1
                self.rest_undetermined += out.status == "undetermined"
        else:
            out = det.output()
        u = self._u[k] if plan else self._zeros
        return ControlStep(
            u=u, status="scripted" if plan else DONE, solve_ms=0.0,
            x_hat=np.asarray(out.x_hat, dtype=float), gamma=out.gamma_hat,
            probabilities=out.probabilities,
            decided_mode=-1 if out.status == "uncontrollable" else out.decided_mode,
            kind=out.kind or "",
        )
