"""Probing inside a mission: a small square wave that turns a wheel the plan leaves the detector
blind to.

When the plan would not show wheel ``j``'s failure within the blindness window
(:mod:`omnifault.estimation.blindness`), the navigator adds to the planned command a zero-mean
square wave ``w_k v_j`` (on the blind wheels in turn, one cycle each): ``w = +1`` for ``h``
control periods, ``-1`` for ``2 h``, ``+1`` for ``h``, so the extra wheel angles and the extra
heading average zero over a cycle. A failed wheel ignores the probe, a healthy one obeys it:
the pose measurements tell them apart.

The wave's wheel speeds ``v_j`` (:func:`probe_vector`, ``direction``):

* ``corner`` (the default): the body twist that turns wheel ``j`` fastest for the extra
  motion it gives: the rotation that turns the heading ``margin * max_heading_deg`` over a
  half period, plus a translation along the wheel's drive direction that moves the body
  ``CORNER_TRANSLATION_SHARE * margin * max_displacement_m`` (the rest of the displacement
  bound is left to the planned motion the extra heading turns aside), within the wheel-speed
  limits. It turns every wheel; wheel ``j`` most.
* ``wheel``: wheel ``j`` alone at the largest amplitude ``a`` (:func:`probe_amplitude`) that
  keeps the half period's extra displacement ``|c_j,xy| a h dt`` and heading ``|c_j,z| a h dt``
  (``c_j`` the ``j``-th column of the pseudo-inverse of the wheel matrix) within ``margin``
  times their bounds.

Why a rotation: the detector allows for up to 150 ms of unmodelled motor lag after every
command change (:mod:`omnifault.estimation.robust`), so the evidence of a wave comes from its
steady stretches, and it grows with how far the wheel turns there; within 3 cm a wheel's own
translation turns it ``1.5 * 3 cm / r`` at most, while a rotation of ``H`` turns every wheel
``L H / r`` more without moving the centre of a round robot (``L`` the body radius: 5 cm of
wheel travel per 15 degrees at ``L`` = 0.2 m). The forecast of the detector's divergence
(``detector_forecast``) puts the best sequence an optimiser found for a locked wheel (SLSQP,
robot driving at 0.3 m/s along the wheel's axle) at 20 nats in 1.1 s within 1.8 cm and 3
degrees, and at 43-57 nats in 1.0 s with 12-18 degrees; the blind start
(``benchmarks/active_diagnosis.py``) measures the closed loop.

:class:`MissionProber` holds when a spell starts and stops (blind for ``blind_before_s``,
clear of obstacles; no longer blind, a decision, ``max_spell_s``, the goal, or enough evidence)
and records the time spent probing and the largest displacement of the extra commands
actually sent (each period's difference from the planned command, moved from the pose the
robot has: the planner aims from there). Enough evidence: the divergence the spell's sent
commands give between healthy and each probed wheel locked, with the bank's own wheel-speed
variances (as the self-test's verdict, :mod:`omnifault.runtime.self_test`), has reached what
a decision needs divided by ``(1 - resolution_gamma)^2`` (a partial wheel's divergence scales
with ``(1 - gamma)^2``) while the healthy hypothesis holds the detector's decision threshold:
then the wheel would have shown, and the spell ends; after ``rest_s`` a wheel still blind is
checked again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from omnifault.config.runtime import MissionProbeSettings
from omnifault.estimation import FaultDetector
from omnifault.estimation.blindness import bank_wheel_variances, forecast_divergence
from omnifault.model import RobotParams, body_twist, inverse_kinematics, step_exact

FloatArray = NDArray[np.float64]


def wheel_column(params: RobotParams, wheel: int) -> FloatArray:
    """Body twist ``[vx, vy, omega]`` [m/s, m/s, rad/s] of wheel ``wheel`` (1-based) turning at
    1 rad/s while the other wheels are commanded 0 (healthy model)."""
    if not 1 <= wheel <= params.n_wheels:
        raise ValueError(f"wheel must be in 1..{params.n_wheels}, got {wheel}")
    e = np.zeros(params.n_wheels)
    e[wheel - 1] = 1.0
    return np.asarray(body_twist(params, e), dtype=float)


def probe_amplitude(
    params: RobotParams, wheel: int, dt: float, settings: MissionProbeSettings | None = None
) -> float:
    """Largest square-wave amplitude [rad/s] on ``wheel`` (1-based) whose half period moves a
    healthy robot at most ``margin * max_displacement_m`` and turns it at most ``margin *
    max_heading_deg``, within the wheel-speed limit.

    >>> round(probe_amplitude(RobotParams(), 1, 0.1), 3)
    1.35
    """
    s = settings if settings is not None else MissionProbeSettings()
    c = wheel_column(params, wheel)
    hold = s.half_period_steps * dt
    a = float(params.wheel_speed_limits[wheel - 1])
    xy, z = math.hypot(c[0], c[1]), abs(c[2])
    if xy > 0:
        a = min(a, s.margin * s.max_displacement_m / (xy * hold))
    if z > 0:
        a = min(a, s.margin * math.radians(s.max_heading_deg) / (z * hold))
    return a


#: Share of the displacement bound the corner wave's translation takes: the rest is left to the
#: planned motion the extra heading turns aside. Measured on the blind starts (a healthy robot
#: at 0.3 m/s, its true path against the passive run's on the same seed, 120 missions; and the
#: 69 locked-wheel blind starts, diagnosed within 1.5 s): share 0.5 with 25 deg strays up to
#: 3.1 cm (3 of 120 beyond 3 cm), 64 of 69 within 1.5 s; 0.3 with 25 deg 2.7 cm, 62 of 69;
#: 0.2 with 30 deg 2.95 cm, 68 of 69; the rotation alone with 35 deg 2.8 cm, 69 of 69.
CORNER_TRANSLATION_SHARE = 0.2


def probe_vector(
    params: RobotParams, wheel: int, dt: float, settings: MissionProbeSettings | None = None
) -> FloatArray:
    """The square wave's wheel speeds (n,) [rad/s] of a spell on ``wheel`` (1-based): the wave
    adds ``+v``, ``-v``, ``+v`` to the planned command (see the module notes).

    ``direction: wheel``: ``probe_amplitude`` on that wheel alone. ``direction: corner``: the
    body twist that turns that wheel fastest within the bounds over a half period ``T``: the
    translation ``CORNER_TRANSLATION_SHARE * margin * max_displacement_m / T`` along the
    wheel's drive direction and the rotation ``margin * max_heading_deg / T`` of the sense that
    turns it forward, scaled down to the wheel-speed limits.

    >>> np.round(probe_vector(RobotParams(), 1, 0.1, MissionProbeSettings(direction="wheel")), 2)
    array([1.35, 0.  , 0.  ])
    >>> np.round(probe_vector(RobotParams(), 1, 0.1), 2)
    array([3.32, 3.05, 3.05])
    """
    s = settings if settings is not None else MissionProbeSettings()
    n = params.n_wheels
    if not 1 <= wheel <= n:
        raise ValueError(f"wheel must be in 1..{n}, got {wheel}")
    if s.direction == "wheel":
        v = np.zeros(n)
        v[wheel - 1] = probe_amplitude(params, wheel, dt, s)
        return v
    row = np.asarray(params.S_body, dtype=float)[wheel - 1]  # wheel j's speed per body twist, x r
    hold = s.half_period_steps * dt
    twist = np.zeros(3)
    xy = math.hypot(row[0], row[1])
    if xy > 0:
        twist[:2] = (CORNER_TRANSLATION_SHARE * s.margin * s.max_displacement_m / hold
                     * row[:2] / xy)  # fmt: skip
    twist[2] = math.copysign(s.margin * math.radians(s.max_heading_deg) / hold, row[2])
    v = np.asarray(inverse_kinematics(params, 0.0, twist), dtype=float)
    lim = np.asarray(params.wheel_speed_limits, dtype=float)
    return v * min(1.0, float(np.min(lim / np.maximum(np.abs(v), 1e-12))))


def half_period_excursion(
    params: RobotParams, vector: FloatArray, dt: float, half_period_steps: int
) -> tuple[float, float]:
    """``(displacement [m], heading [rad])`` of a healthy robot after one half period of the
    square wave ``vector`` (n,) alone (exact steps from rest at the origin)."""
    u = np.asarray(vector, dtype=float)
    q = np.zeros(3)
    for _ in range(half_period_steps):
        q = step_exact(params, q, u, dt)
    return float(math.hypot(q[0], q[1])), float(abs(q[2]))


def probe_sequence(
    vectors: Sequence[FloatArray], half_period_steps: int, steps: int
) -> FloatArray:
    """The extra commands (steps, n) [rad/s] of a spell from its first step: each wheel's
    vector (:func:`probe_vector`) in turn one cycle, ``+v`` for ``half_period_steps``, ``-v``
    for twice that, ``+v`` again."""
    return np.array([wave_step(vectors, half_period_steps, k) for k in range(steps)])


def wave_step(vectors: Sequence[FloatArray], h: int, k: int) -> FloatArray:
    """The extra command of step ``k`` of a spell (the prober's and :func:`probe_sequence`'s):
    the vector of cycle ``k // 4h`` (in turn) times the sign of the wave ``+h, -2h, +h``."""
    return _sign(k, h) * np.asarray(vectors[(k // (4 * h)) % len(vectors)], dtype=float)


def _sign(k: int, h: int) -> float:
    """Sign of step ``k`` of the wave ``+h, -2h, +h``: the extra heading it gives averages
    zero over the cycle as well as the extra wheel angle, so a probe on a moving robot does not
    turn its planned motion aside on average. (A shorter lead and trail at a higher rate,
    which leaves more of the cycle to the steady sweep, was measured slower: the larger command
    change is taken for motor lag for longer.)"""
    return 1.0 if (k % (4 * h)) < h or (k % (4 * h)) >= 3 * h else -1.0


@dataclass
class ProbingRecord:
    """What probing did over a mission: time spent probing [s], spells started, and the largest
    open-loop displacement [m] and heading change [rad] of the extra commands as sent (after
    the motor limits) from a spell's start, on the healthy model."""

    probing_s: float = 0.0
    spells: int = 0
    excursion_m: float = 0.0
    heading_rad: float = 0.0


class MissionProber:
    """When to probe and with what, step by step (the navigator's part; pure state, no I/O).

    Parameters
    ----------
    params : RobotParams
        The robot's geometry and limits.
    dt : float
        Control period [s].
    settings : MissionProbeSettings
        Bounds, half period, blind time before a spell, longest spell, rest.
    """

    def __init__(self, params: RobotParams, dt: float, settings: MissionProbeSettings) -> None:
        self.params, self.dt, self.settings = params, dt, settings
        self._vector = [probe_vector(params, j, dt, settings)
                        for j in range(1, params.n_wheels + 1)]  # fmt: skip
        self.reset()

    def reset(self) -> None:
        self.record = ProbingRecord()
        self._blind_for = 0.0
        self._rest_until = -math.inf
        self._k = -1  # step within the spell; -1: no spell
        self._wheels: tuple[int, ...] = ()
        self._extra = np.zeros(3)
        self._sent: list[FloatArray] = []
        self._poses: list[FloatArray] = []

    @property
    def active(self) -> bool:
        """A spell is on."""
        return self._k >= 0

    def vector(self, wheel: int) -> FloatArray:
        """The square wave's wheel speeds (n,) [rad/s] of a spell on ``wheel`` (1-based)."""
        return self._vector[wheel - 1]

    def extra(
        self, t: float, blind: Sequence[int], allowed: bool, pose: FloatArray
    ) -> FloatArray | None:
        """The extra command (n,) [rad/s] for this step, or None (no probing now).

        ``blind`` are the wheels (1-based) the plan leaves the detector blind to; ``allowed``
        is False when probing must stop (a decision in force, the goal, an obstacle near, no
        plan this step); ``pose`` is where the step starts (for the excursion record)."""
        s = self.settings
        self._blind_for = self._blind_for + self.dt if blind else 0.0
        if self.active and (not blind or not allowed):
            self._k = -1
        if self.active and self._k * self.dt >= s.max_spell_s - 1e-9:
            self._k = -1
            self._rest_until = t + s.rest_s
            self._blind_for = 0.0
        if not self.active:
            if not (allowed and blind and self._blind_for >= s.blind_before_s - 1e-9
                    and t >= self._rest_until - 1e-9):  # fmt: skip
                return None
            self._k = 0
            self._wheels = tuple(blind)
            self.record.spells += 1
            self._extra = np.zeros(3)
            self._sent, self._poses = [], []
        elif tuple(blind) != self._wheels and self._k % (4 * s.half_period_steps) == 0:
            # the blind set changed: take the new one at the end of a cycle
            self._wheels = tuple(blind)
        out = wave_step([self._vector[j - 1] for j in self._wheels], s.half_period_steps,
                        self._k)
        self._poses.append(np.array(pose, dtype=float))
        self._k += 1
        self.record.probing_s += self.dt
        return out

    def end_if_shown(self, t: float, det: FaultDetector) -> bool:
        """At the end of a cycle, end the spell (and rest) once its sent commands would have
        shown every probed wheel failed (see the module notes); True if it ended."""
        if not self.active or not self._sent or self._k % (4 * self.settings.half_period_steps):
            return False  # checked at the end of a cycle: the wave ends at zero mean
        out = det.output()
        if out.probabilities.size == 0 or out.probabilities[0] < det.settings.threshold:
            return False  # the bank is not yet sure the robot is healthy
        s = self.settings
        n = self.params.n_wheels
        w = np.array(self._sent)
        G = np.ones((len(self._wheels), n))
        for i, j in enumerate(self._wheels):
            G[i, j - 1] = 0.0
        R = np.diag(det.pose_std**2)
        var = bank_wheel_variances(det.settings, det.dt, det.wheel_std, w)
        cum = forecast_divergence(
            self.params, det.dt, R, R, w, np.array(self._poses), G, None, None, None,
            det.wheel_std, det.settings.process_noise_floor, var,
        )
        if not (cum[-1] >= det.decision_log_odds / (1.0 - s.resolution_gamma) ** 2).all():
            return False
        self._k = -1
        self._rest_until = t + s.rest_s
        self._blind_for = 0.0
        return True

    def sent(self, planned: FloatArray, sent: FloatArray) -> None:
        """The planned and the sent command of a probing step: the displacement of their
        difference since the spell started is recorded (each period's moved from the pose the
        robot had at its start)."""
        self._sent.append(np.array(sent, dtype=float))
        # the planner aims its command from the pose the robot has, so what the probe adds
        # over a period is the motion of the difference from there
        phi = float(self._poses[-1][2]) if self._poses else 0.0
        start = np.array([0.0, 0.0, phi])
        self._extra += step_exact(self.params, start, np.asarray(sent) - planned, self.dt) - start
        d = self._extra
        r = self.record
        r.excursion_m = max(r.excursion_m, float(math.hypot(d[0], d[1])))
        r.heading_rad = max(r.heading_rad, abs(float(math.remainder(d[2], math.tau))))
