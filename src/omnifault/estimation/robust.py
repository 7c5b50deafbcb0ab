"""Outlier-robust evidence: the gate on samples no hypothesis explains, the Huber likelihood, the
cap on one sample's evidence, and the process noise of unmodelled actuator dynamics.

Design
------
The bank's Bayes rule multiplies per-sample likelihoods, so with Gaussian residuals one bad
sample (a pose glitch, a skid, a bump, a base hop after a command jump) can carry tens of nats:
the glitch is far from every prediction, but by different amounts, and the difference of two
large NIS values is large. Three mechanisms, each for one failure:

* **Gate** (:meth:`RobustEvidence.gate`). A sample whose *smallest* NIS over every filter of the
  bank (the hypotheses and the free-spinning filter) exceeds ``outlier_gate`` is explained by no
  hypothesis: it is rejected, every filter keeps its prediction and nothing is learned from it
  (counted in ``rejected``). Taking the smallest NIS matters: a real fault is far from the
  healthy prediction but close to its own hypothesis (restarted every sample from the decided
  state), so it is never gated. After ``relocalise_after`` consecutive rejections the pose really
  moved (a skid of several centimetres, a kick, a jump of the localisation): every filter is
  restarted at the measured pose (``relocalisations``).
* **Huber likelihood** (:func:`huber_log_likelihoods`). Beyond ``huber_nis`` a hypothesis'
  log-likelihood falls with ``sqrt(NIS)`` instead of ``NIS``: a sample that passes the gate but
  is far from most predictions moves the odds by a few nats, not by the difference of two
  squares.
* **Cap** (:func:`capped`). The log-likelihood ratio of a hypothesis against the decided one is
  capped at ``max_sample_evidence * h`` per sample, below the decision's log-odds ``h``: every
  decision (and recovery) rests on at least two samples that agree. The cap shifts the
  hypotheses above the decided one together, so the best of them keeps gaining against the
  others (isolation is not slowed). A locked wheel at speed gives
  far more than the cap per sample, so the nominal delay is unchanged (two samples after onset);
  a single glitch that one fault hypothesis happens to explain is reversed by the next sample.

**Unmodelled actuator dynamics** (:class:`CommandChangeNoise`). A motor lag ``tau`` makes the
mean speed of a step after a command change ``Delta`` miss the command by about
``Delta (tau / dt) (1 - exp(-dt / tau))`` (0.73 ``Delta`` for 150 ms at 10 Hz), decaying by
``exp(-dt / tau)`` per step; an acceleration limit does much the same. Rather than a motor model
with an unknown ``tau`` (``n`` more states and a parameter that is not observable while the
commands are steady), the wheel-speed variance of a step gets ``(c d_i)^2`` with
``d_i = |Delta u_i| + exp(-dt / motor_lag_s) d_i`` the past command changes of wheel ``i``,
each decaying with the lag - the bound of the lag's error ``sum_m Delta u_(k-m) c_m``. A ramp
of ``Delta`` per step then gets about ``2 c Delta`` (its lag error is ``Delta tau / dt``, 1.5
``Delta`` at 150 ms); the last change alone (measured first) left the hard acceleration after a
recovered jam unexplained and 7 of 57 jams were decided again within seconds. Large after the
jumps that follow a decision (where the second-fault false alarms came from), zero in steady
driving, where the fault evidence is. For the steps of a probe, once the motors' lag is
identified (:mod:`.lag`), the bank is stepped with the command through that lag and a tenth
of this allowance.

Measured
--------
``python benchmarks/robustness_quick.py --hours 2 --faults 8 --jams 0 --cells
issue,worst,grid-0,grid-3,grid-4 --estimator '{...}'``: five off-model cells (lag 80-150 ms,
radius and body errors up to 5 %, slip, latency, glitches), 2.1 fault-free hours, 40 single
faults, and 0.2 hours before the onsets of those:

=============================================  =====================  ======  =====  ========
variant                                        false alarms (pre)     isol.   kind   2nd flt
=============================================  =====================  ======  =====  ========
defaults                                       0 (0)                  40/40   40/40  0
``command_change_noise`` 0                     11 (12)                36/40   21/36  6
``calibrate`` false                            16 (22)                32/40   28/32  14
``calibrate`` false, ``speed_error_rel`` 0.05  15 (10)                37/40   35/37  7
``outlier_gate`` and ``huber_nis`` off         0 (0)                  40/40   40/40  0
=============================================  =====================  ======  =====  ========

Delay medians 0.45 / 0.43 / 0.91 / 0.53 / 0.44 s. On these cells the cap alone keeps the
glitches (1 % of the samples, 10 cm) from deciding; the gate is what takes the filters
through a real jump of the pose (re-localisation, ``tests/test_robust_detector.py``) and
reports the glitches (``rejected_samples``, 120-370 per hour in the cells with 0.5-1 %
glitches: about the injected rate). The cap costs the nominal plant one sample where a single
sample used to decide: ``benchmarks/fdi.py --quick`` locked-wheel delay median 0.255 s (0.251 s
before), p95 0.340 s (0.340 s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation.settings import DetectorSettings

FloatArray = NDArray[np.float64]


def huber_log_likelihoods(ll: Sequence[float], nis: Sequence[float], k2: float) -> list[float]:
    """Log-likelihoods with the quadratic ``-NIS / 2`` replaced by Huber's
    ``-(k sqrt(NIS) - k^2 / 2)`` beyond ``NIS = k2 = k^2``."""
    k = math.sqrt(k2)
    out = list(ll)
    for h, v in enumerate(nis):
        if v > k2:
            out[h] += 0.5 * v - (k * math.sqrt(v) - 0.5 * k2)
    return out


def capped(ll: Sequence[float], ref: int, cap: float) -> list[float]:
    """``ll`` with no entry more than ``cap`` nats above the decided one's ``ll[ref]``.

    The entries above ``ll[ref]`` are lowered together by the excess of the best of them (but
    not below ``ll[ref]``): the best gains exactly ``cap`` against the decided hypothesis and
    still gains against the others - a plain clip at ``ll[ref] + cap`` would hold two fault
    hypotheses that both beat the decided one by more than the cap at a constant ratio, and the
    right wheel would never be isolated. Entries at or below ``ll[ref]`` are kept.
    """
    base = ll[ref]
    excess = max(ll) - base - cap
    if excess <= 0:
        return list(ll)
    return [x if x <= base else max(x - excess, base) for x in ll]


class RobustEvidence:
    """The gate and its counters; the robust log-likelihoods of one sample.

    Attributes
    ----------
    rejected : int
        Samples rejected by the gate since reset.
    consecutive : int
        Rejected samples in a row up to now.
    relocalisations : int
        Times every filter was restarted at the measured pose.
    """

    def __init__(self, settings: DetectorSettings, cap: float) -> None:
        s = settings
        self.gate_nis = s.outlier_gate if s.outlier_gate is not None else math.inf
        self.huber = s.huber_nis
        self.cap = cap  # [nats]: max_sample_evidence times the decision's log-odds
        self.relocalise_after = s.relocalise_after
        self.reset()

    def reset(self) -> None:
        self.rejected = 0
        self.consecutive = 0
        self.relocalisations = 0

    def gate(self, nis: Sequence[float]) -> bool:
        """Count one sample with the NIS of every filter; True when it is rejected."""
        if min(nis) <= self.gate_nis:
            self.consecutive = 0
            return False
        self.rejected += 1
        self.consecutive += 1
        return True

    def relocalise_now(self) -> bool:
        """True (and the run of rejections restarted) when the pose must be taken as it is."""
        if self.consecutive < self.relocalise_after:
            return False
        self.consecutive = 0
        self.relocalisations += 1
        return True

    def log_likelihoods(self, ll: Sequence[float], nis: Sequence[float], ref: int) -> list[float]:
        """Huber-robust, capped log-likelihoods (H,) of one accepted sample."""
        out = list(ll) if self.huber is None else huber_log_likelihoods(ll, nis, self.huber)
        return capped(out, ref, self.cap)


class CommandChangeNoise:
    """Wheel-speed variance of a step: wheel noise plus the unmodelled actuator dynamics.

    Parameters
    ----------
    n : int
        Wheels.
    dt : float
        Sample time [s].
    wheel_std : float
        Wheel-speed noise [rad/s].
    settings : DetectorSettings
        ``command_change_noise``, ``motor_lag_s``.
    """

    def __init__(self, n: int, dt: float, wheel_std: float, settings: DetectorSettings) -> None:
        self.c = settings.command_change_noise
        self.lag = settings.motor_lag_s
        self.set_sample_time(dt)
        self.base = wheel_std**2
        self.n = n
        self.reset()

    def set_sample_time(self, dt: float) -> None:
        """Decay of the lag error over ``dt`` seconds."""
        self.decay = math.exp(-dt / self.lag) if self.lag > 0 else 0.0

    def reset(self, last: FloatArray | None = None) -> None:
        """No command change in memory; ``last`` (n,) the command before the next one (0)."""
        self._last = np.zeros(self.n) if last is None else np.array(last, dtype=float)
        self._d = np.zeros(self.n)
        self.var = np.full(self.n, self.base)

    @property
    def change(self) -> FloatArray:
        """``d`` (n,): the past command changes of each wheel, each decayed [rad/s]."""
        return self._d

    def step(self, omega: FloatArray) -> FloatArray:
        """Variances [rad^2/s^2] (n,) for the step commanded ``omega``."""
        change = np.abs(omega - self._last)
        self._last = omega.copy()
        # the lag's error is the sum of the past changes, each decaying with the lag
        self._d = change + self.decay * self._d
        return self.variance(self.c)

    def variance(self, c: float) -> FloatArray:
        """Variances (n,) of this step with the allowance ``c`` (``command_change_noise`` in
        :meth:`step`; an identified lag's in its place, :mod:`.lag`); they stay in force."""
        self.var = self.base + (c * self._d) ** 2
        return self.var

    def over(self, commands: FloatArray) -> FloatArray:
        """Variances (N, n) of the steps commanded ``commands`` (N, n) from the present state,
        as :meth:`step` would give them one by one, without changing the state (a forecast)."""
        w = np.atleast_2d(commands)
        if self.c <= 0:
            return np.repeat(self.var[None], w.shape[0], axis=0)
        change = np.abs(np.diff(np.vstack([self._last[None], w]), axis=0))
        k = np.arange(w.shape[0])
        lag = np.subtract.outer(k, k)
        T = np.where(lag >= 0, self.decay ** np.maximum(lag, 0), 0.0)
        d = T @ change + (self.decay ** (k + 1))[:, None] * self._d
        return self.base + (self.c * d) ** 2
