"""Withdrawing a decision: the healthy hypothesis regains the threshold, and the probe that lets a
wheel that turns again show it.

Design
------
After the first decision the bank keeps the healthy hypothesis (restarted from the decided
state while it rests at the floor, like every dormant hypothesis). When the wheel turns again (a
transient jam: a stone, a cable caught for a second) the healthy model predicts the motion and
the decided one does not - for a sample or two only: the decided filter estimates its wheel's
``(g, o)`` and follows the wheel back towards ``g = 1``, after which the two predictions agree
and the healthy probability stalls below the threshold. So the healthy model is tested against
a *latched* filter, one more filter of the bank that holds the decided fault with fixed vectors
(the kind's current ``gamma, offset``), restarted from the decided state while the test has no
evidence: a CUSUM of the healthy filter's robust log-likelihood against the latched one's, at
most the per-sample cap of :mod:`.robust` per sample, on the same footing as a decision.

The latched model can be beaten by more than a wheel that drives again: a second failed wheel
makes it wrong too, and a free-spinning wheel (motor dead, dragged by the base) is held at no
model's speed. So the CUSUM counts only while the wheel *follows its command* (a sample where
it does not takes one sample's cap away; the CUSUM is bounded by four caps), and a recovery
is confirmed only then and while the healthy hypothesis is at least as probable as every
second-fault hypothesis. "Follows" uses the free-spinning filter (:mod:`.free_wheel`, ``g = 0``
and a fast-walking speed), which estimates the wheel's actual speed: it must match the command
within ``calibration_range`` (at least ``offset_snap``) plus ``snap_sigmas`` standard deviations,
be told apart from zero by the same margin, and the command must have moved by
``recovery_min_command_change`` within the last two seconds (a free wheel coasting at a steady
command cannot be told from one that drives; the probe swings by twice its amplitude every half
period). A free or stuck wheel ignores the probe, a wheel that drives again follows it. The
same conditions hold for the healthy hypothesis' own probability; without the free-spinning
filter no decision is withdrawn, and a wheel found free-spinning is no longer tested (a dead
motor is not a jam, and a free model follows a slowly changing command by chance for seconds
at a time). When the CUSUM holds the decision's log-odds, or the healthy hypothesis holds the
threshold in the bank, for ``recovery_confirm_samples`` samples, the decision is withdrawn
(:class:`RecoveryWatch`): status ``recovered``, the bank back on its healthy models, the
decision and the recovery kept in the history. While the robot is at rest nothing is counted.
While the CUSUM holds a quarter of the decision's log-odds the fault kind is not changed and
the free-spinning test does not conclude (a wheel that turns again first looks partial, or
free, and a partial wheel gets no probe). The "follows" check alone is too loose for that (the
free-spinning filter's speed is uncertain by about 1 rad/s): holding the kind on it kept
partial wheels at ``locked`` (wheel-speed error 0.72 rad/s at the end of the FDI benchmark's
partial runs, against 0.07 before).

**The probe.** A controller that knows wheel ``j`` does not drive commands it nothing (its
command has no effect in the model, and costs effort): a wheel that turns again would never be
seen. While the decided wheel's model says it does not drive (``gamma = 0``, within
``recovery_window_s`` of the decision) the detector hands out a probe command for it: a wave of
``recovery_probe`` rad/s and period ``recovery_probe_period_s`` from the decision, flat at the
amplitude two thirds of the time (a sine twice as large, clipped: a plain sine is near zero too
often, and a wheel released then stays unseen), its rate kept within the robot's acceleration
limit. A locked, stuck or free-spinning wheel ignores it (brake, fault, dead motor), so the
motion is unchanged while the fault lasts; a wheel that turns again moves the base by
centimetres and a few hundredths of a radian per sample. The varying probe also makes ``gamma``
and the offset of the decided wheel separately observable (a constant command only shows
``gamma omega + o``), which the fault-kind comparison uses (:mod:`.kind`).

Measured (``python benchmarks/robustness_quick.py --hours 10 --faults 16 --jams 6``: 57 jams of
1 s, a wheel locked at a random time and released, over the 10 cells): 53 decided (4 too short
and slow to be seen at all), all 53 withdrawn, 50 within 1 s of the release (median 0.58 s,
p95 1.22 s); one was decided again a few seconds later. The three late ones were first
decided ``stuck`` and their kind moved before the latched test had evidence. Without the
latched filter (the healthy probability in the bank alone) 22 of 36; without the "follows its
command" condition free-spinning wheels were withdrawn and decided again several times per run
(``tests/test_mujoco_missions.py``). Permanent locked, stuck, partial and free faults: no
decision withdrawn in 152 runs.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation.settings import DetectorSettings

FloatArray = NDArray[np.float64]


class RecoveryWatch:
    """The recovery counter and the probe of the decided wheel.

    Parameters
    ----------
    settings : DetectorSettings
        ``allow_recovery``, ``recovery_confirm_samples``, ``recovery_probe``,
        ``recovery_probe_period_s``, ``recovery_window_s``, ``recovery_min_command_change``.
    n : int
        Wheels.
    dt : float
        Sample time [s].
    max_wheel_accel : float or None
        The robot's acceleration limit [rad/s^2]: the probe's amplitude is lowered to keep
        its rate within it.
    """

    def __init__(
        self, settings: DetectorSettings, n: int, dt: float, max_wheel_accel: float | None
    ) -> None:
        s = settings
        self.enabled = s.allow_recovery
        self.need = s.recovery_confirm_samples
        self.period = s.recovery_probe_period_s
        amp = s.recovery_probe
        if max_wheel_accel is not None:
            # the clipped wave 2 A sin(2 pi t / T) changes at most at 4 pi A / T
            amp = min(amp, max_wheel_accel * self.period / (4.0 * math.pi))
        self.amplitude = amp if s.allow_recovery else 0.0
        self.window = s.recovery_window_s
        self.min_change = s.recovery_min_command_change
        self._zeros = np.zeros(n)
        self._recent: deque[float] = deque(maxlen=max(1, round(2.0 / dt)))
        self.stop()

    def command(self, omega: FloatArray) -> None:
        """Record the command of the step (the decided wheel's, for :attr:`command_varied`)."""
        if self.wheel >= 0:
            self._recent.append(float(omega[self.wheel]))

    @property
    def command_varied(self) -> bool:
        """The decided wheel's command moved by ``recovery_min_command_change`` [rad/s] within
        the last two seconds."""
        r = self._recent
        return bool(r) and max(r) - min(r) >= self.min_change

    def start(self, t: float, wheel_index: int) -> None:
        """A first decision on wheel ``wheel_index`` (0-based) at time ``t`` [s]."""
        self.t0, self.wheel, self.count, self.cusum = t, wheel_index, 0, 0.0
        self._recent.clear()

    def stop(self) -> None:
        self.t0, self.wheel, self.count, self.cusum = math.nan, -1, 0, 0.0
        self._recent.clear()

    @property
    def active(self) -> bool:
        """A decision is in force and may be withdrawn."""
        return self.enabled and self.wheel >= 0

    @property
    def dormant(self) -> bool:
        """Active with no evidence for the healthy model: the latched filter is restarted."""
        return self.active and self.cusum <= 0.0

    def accumulate(
        self, ll_healthy: float, ll_latched: float, cap: float, follows: bool = True
    ) -> None:
        """Add one sample's (robust) log-likelihoods of the healthy and the latched filter; no
        sample adds more than ``cap`` nats. A sample where the wheel does not follow its
        command takes ``cap`` away instead. The CUSUM stays within ``[0, 4 cap]``."""
        step = min(ll_healthy - ll_latched, cap) if follows else -cap
        self.cusum = min(max(0.0, self.cusum + step), 4.0 * cap)

    def observe(
        self, p_healthy: float, threshold: float, log_odds: float, plausible: bool
    ) -> bool:
        """Count one sample: the healthy hypothesis at ``threshold`` in the bank or the CUSUM
        at ``log_odds``, while a recovery is ``plausible`` (the healthy hypothesis ahead of
        every second-fault one, the wheel following its command); True when the recovery is
        confirmed."""
        if not self.active:
            return False
        ok = plausible and (p_healthy >= threshold or self.cusum >= log_odds)
        self.count = self.count + 1 if ok else 0
        return self.count >= self.need

    def probe(self, t: float, gamma_hat: FloatArray) -> FloatArray:
        """The probe command (n,) [rad/s] for the step from time ``t``."""
        j = self.wheel
        if j < 0 or self.amplitude <= 0 or gamma_hat[j] != 0.0 or t - self.t0 > self.window:
            return self._zeros
        p = self._zeros.copy()
        wave = 2.0 * math.sin(2.0 * math.pi * (t - self.t0) / self.period)
        p[j] = self.amplitude * min(max(wave, -1.0), 1.0)
        return p
