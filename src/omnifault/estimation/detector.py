"""Fault detection and isolation with a bank of EKFs and Bayesian mode probabilities.

The bank (multiple-model adaptive estimation, paper section IV-B) runs one EKF per hypothesis:
``healthy`` and, for every wheel ``j``, ``wheel j failed``. All filters share the noise model and
the exact discretisation of :mod:`omnifault.model`; the bank step (predict, Joseph update,
innovations, ``S``, NIS, log-likelihoods of all hypotheses) is one compiled CasADi function.

:class:`FaultDetector` runs the pieces, one module each, in this order every step:

1. :mod:`.lag` steps its lag models under every hypothesis; for a probing step an identified
   motor lag that explains the sample replaces the allowance for command changes;
   :mod:`.bank` restarts the dormant filters (and the free-spinning and latched filters while
   their tests have no evidence) and steps every filter (:class:`.FilterBank`) with the
   calibration in force and the wheel-speed noise of this command change (:mod:`.robust`);
2. :mod:`.robust` gates the sample: one that no filter explains is rejected (the filters keep
   their predictions; a run of rejections re-localises them);
3. :mod:`.calibration` steps the calibration filter on the decided model, learning only while
   the bank is confident;
4. :mod:`.probabilities` freezes the hypotheses that carry no information now and updates the
   others' probabilities with the robust (Huber, capped) log-likelihoods, in the log domain,
   with a floor or a Markov prior;
5. :mod:`.decision` latches a first fault, a second one on sustained evidence only, and
   :mod:`.recovery` withdraws a decision when the wheel turns again;
6. :mod:`.kind` names the decided fault (locked, stuck, partial) with a confidence, and
   :mod:`.free_wheel` tests whether it spins freely.

Their design notes, with what was measured, are in those modules; :mod:`.bound` holds the
information bound on the detection delay and :mod:`.scoring` the scorer of decisions against
true faults.

Design
------
**Phases** (:class:`Phase`). The detector first watches for one failed wheel. After the first
fault the bank is re-based on the decided model (wheel ``j`` at its estimate) and watches every
other wheel; a second failed wheel leaves three wheels with fewer than two driven wheels for
three degrees of freedom and is reported as ``uncontrollable`` so that the controller stops the
robot. On a base with more wheels the two failed wheels are checked with the Lie analysis
(:func:`omnifault.model.controllable`; a wheel counts as locked unless the first was found
free-spinning): two locked wheels of four are ``uncontrollable``, one locked and one free
(phase ``two faults``, status ``fault``) leave a base the controller still drives. A second
fault must hold the threshold for ``second_fault_confirm_samples`` (1 s) and its wheel must be
off by more than a calibration error could explain: the lag of an estimated first fault after
the commands jump, a skid, a hop of the base used to be read as a second failure within a
second. The first wheel's model then stays at its estimate of that moment (:class:`FirstFault`).
A free wheel of four drives nothing the other three do not: it is invisible until a second
failure, which may be decided first. The pair filters of :class:`.FilterBank` (two failed
wheels, one of them free-spinning) compete with the second-fault filters, which stop following
the first wheel's estimate once a second fault rises (the decided filter's estimate drifts to
explain both). While the robot pushes against two locked wheels every model with the second
wheel failed fits, so a pair, which keeps the robot driving, must win with the decision's
log-odds; a confirmed second fault that would stop the robot waits up to
``second_fault_confirm_samples`` more for a pair with evidence, and stops it otherwise.
A decision is withdrawn when the healthy model is back (:mod:`.recovery`): the bank returns to
watching, status ``recovered``, and the history (:attr:`FaultDetector.events`) keeps both.

**Status** (:class:`.DetectorStatus`): ``healthy`` (``recovered`` after a withdrawn decision)
while no decision is in force, the healthy mode is probable and every wheel would show a lock
now; ``undetermined`` when one would not (the freeze), the robot is at rest, or the healthy mode
is no longer probable; ``fault`` and ``uncontrollable`` after the first and the second decision.

**Off the model** (``benchmarks/robustness_quick.py``, kinematic plant with per-wheel radius
errors up to 5 %, body radius up to 5 %, motor lag up to 150 ms, slip up to 2 %, pose latency
0-1 steps, 1 % of poses 10 cm off, and the MuJoCo plant): see the figures in the module notes
of :mod:`.calibration`, :mod:`.robust` and :mod:`.recovery`, and the command lines there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.estimation._functions import mixes
from omnifault.estimation.bank import BankStep, FilterBank
from omnifault.estimation.bound import information_bound
from omnifault.estimation.calibration import Calibration
from omnifault.estimation.decision import (
    ConfirmCounter,
    DecisionEvent,
    FaultDecision,
    classify,
    decision_log_odds,
    isolation_log_odds,
    most_probable_fault,
)
from omnifault.estimation.free_wheel import FreeWheelTest
from omnifault.estimation.history import BoundHistory
from omnifault.estimation.kind import KindTracker, kind_posterior
from omnifault.estimation.lag import MotorLag
from omnifault.estimation.output import STATUSES, DetectorOutput, DetectorStatus
from omnifault.estimation.probabilities import ModeProbabilities, apply_floor, freeze
from omnifault.estimation.recovery import RecoveryWatch
from omnifault.estimation.robust import CommandChangeNoise, RobustEvidence
from omnifault.estimation.settings import DetectorSettings
from omnifault.model import RobotParams, controllable
from omnifault.model.validation import (
    check_dt,
    check_pose,
    check_pose_std,
    check_vector,
    check_wheel_std,
    measurement_or_none,
)

__all__ = [
    "STATUSES",
    "DetectorOutput",
    "DetectorStatus",
    "FaultDecision",
    "FaultDetector",
    "FaultEstimate",
    "FirstFault",
    "Phase",
    "apply_floor",
]

FloatArray = NDArray[np.float64]

_LOG_HALF = -math.log(2.0)
#: probability of a second-fault hypothesis above which the first wheel's model is held
_SECOND_RISING_P = 0.05


class Phase(Enum):
    """What the detector watches for."""

    WATCHING = "watching"  #: no decision: healthy against one failed wheel each
    ONE_FAULT = "one fault"  #: one wheel decided failed; every other wheel watched
    TWO_FAULTS = "two faults"  #: a second wheel decided failed, the base still controllable
    UNCONTROLLABLE = "uncontrollable"  #: a second wheel decided failed: stop the robot

    @property
    def decided(self) -> bool:
        """Two wheels are decided failed (no further decision is taken)."""
        return self is Phase.TWO_FAULTS or self is Phase.UNCONTROLLABLE


@dataclass
class FirstFault:
    """The first decided hypothesis.

    Attributes
    ----------
    slot : int
        Its slot (= the wheel, 1-based).
    frozen_hat : (float, float) or None
        Its wheel's ``(gamma, offset)`` frozen when a second fault is decided.
    """

    slot: int
    frozen_hat: tuple[float, float] | None = None


class FaultEstimate(NamedTuple):
    """What the controller should use now: fault vectors ``gamma, offset`` (n,) and the kind of
    the decided fault (None while healthy). The detector's own: outputs get copies."""

    gamma: FloatArray
    offset: FloatArray
    kind: str | None
    free: tuple[int, ...] = ()  #: decided wheels (1-based) that spin freely


class FaultDetector:
    """Bank of EKFs with Bayesian mode probabilities and a latched fault decision.

    Parameters
    ----------
    params : RobotParams
        Geometry (any number of wheels >= 3); hypotheses are healthy + one per wheel.
    dt : float
        Sample time [s].
    settings : DetectorSettings, optional
        Decision and noise settings (defaults if omitted).
    pose_std : sequence of 3 float
        Pose noise [m, m, rad], used when ``settings.pose_std`` is None.
    wheel_std : float
        Wheel-speed noise [rad/s], used when ``settings.wheel_std`` is None.

    Examples
    --------
    >>> det = FaultDetector(RobotParams(), 0.1)
    >>> det.reset(np.zeros(3))
    >>> out = det.step(np.zeros(3), np.zeros(3))
    >>> out.status.value, len(out.probabilities)
    ('undetermined', 4)
    """

    def __init__(
        self,
        params: RobotParams,
        dt: float,
        settings: DetectorSettings | None = None,
        pose_std: Sequence[float] = (0.01, 0.01, 0.01),
        wheel_std: float = 0.05,
    ) -> None:
        if not isinstance(params, RobotParams):
            raise ValueError(f"params must be a RobotParams, got {type(params).__name__}")
        if settings is None:
            settings = DetectorSettings()
        elif not isinstance(settings, DetectorSettings):
            raise ValueError(
                f"settings must be a DetectorSettings, got {type(settings).__name__}"
            )
        self.params = params
        self.settings = settings
        self.dt = check_dt(dt)
        self.n = params.n_wheels
        self.H = self.n + 1
        ps = settings.pose_std if settings.pose_std is not None else pose_std
        self.pose_std = check_pose_std(ps)
        ws = settings.wheel_std if settings.wheel_std is not None else wheel_std
        self.wheel_std = check_wheel_std(ws)
        self._R = np.diag(self.pose_std**2)
        self._bank = FilterBank(params, self.dt, settings, self.pose_std, self.wheel_std)
        self._probs = ModeProbabilities(settings, self.H)
        self._h = decision_log_odds(settings.threshold, self._probs.rest_level, self.H)
        self._h_iso = isolation_log_odds(settings.threshold)
        self._log_rest = math.log(self._probs.rest_level)
        self._cal = Calibration(params, self.dt, settings, self.pose_std)
        self._robust = RobustEvidence(settings, settings.max_sample_evidence * self._h)
        self._qnoise = CommandChangeNoise(self.n, self.dt, self.wheel_std, settings)
        self._lag = MotorLag(params, self.dt, settings, self.pose_std, self.wheel_std, self.H)
        self._kinds = KindTracker(settings.kind_switch_probability)
        self._watch = RecoveryWatch(settings, self.n, self.dt, params.max_wheel_accel)
        self._prior_var = (settings.gamma_prior_std**2, settings.offset_prior_std**2)
        self._mask_all = np.ones(self.n + 1)
        self._word = "failed" if settings.estimate_gamma or settings.estimate_offset else "locked"
        self._ones, self._zeros = np.ones(self.n), np.zeros(self.n)
        self._healthy = FaultEstimate(self._ones, self._zeros, None)
        self._history = BoundHistory(self.n) if settings.keep_history else None
        self.reset(np.zeros(3))

    @property
    def hypotheses(self) -> tuple[str, ...]:
        """Labels of the hypotheses, in the order of the probabilities."""
        return self._labels

    @property
    def decisions(self) -> list[FaultDecision]:
        """Decisions so far: the latched first fault, then possibly a second one."""
        return list(self._decisions)

    @property
    def events(self) -> list[DecisionEvent]:
        """The decision history: decided, second fault, kind changes, recovered."""
        return list(self._events)

    @property
    def rejected_samples(self) -> int:
        """Samples rejected by the outlier gate (explained by no hypothesis)."""
        return self._robust.rejected

    @property
    def calibration(self) -> Calibration:
        """The online calibration (wheel and body radius scales)."""
        return self._cal

    @property
    def motor_lag(self) -> MotorLag:
        """The motor-lag identification (:mod:`.lag`): the lag in force, its scores."""
        return self._lag

    @property
    def skipped_updates(self) -> int:
        """Steps whose measurement was missing or non-finite (update skipped)."""
        return self._skipped

    @property
    def frozen_steps(self) -> int:
        """Steps at which every probability was frozen (nothing to tell the hypotheses apart)."""
        return self._frozen_steps

    @property
    def probabilities(self) -> FloatArray:
        """Mode probabilities (H,), in the order of :attr:`hypotheses`."""
        return self._probs.probabilities()

    @property
    def decision_log_odds(self) -> float:
        """``h`` [nats]: rise of the log-odds from the floor that a decision needs."""
        return self._h

    @property
    def isolation_log_odds(self) -> float:
        """Log-odds [nats] a fault needs over another fault hypothesis (equal priors)."""
        return self._h_iso

    @property
    def status(self) -> DetectorStatus:
        """Status after the last step (a ``str``: ``"healthy"``, ``"fault"``, ...)."""
        return self._status

    @property
    def phase(self) -> Phase:
        """What the detector watches for now."""
        return self._phase

    def reset(self, q0: ArrayLike, P0: ArrayLike | None = None) -> None:
        """Restart every filter at pose ``q0`` (3,) with pose covariance ``P0`` (3x3).

        ``P0`` defaults to the measurement noise covariance.
        """
        q = check_pose("q0", q0)
        if P0 is None:
            Pq = self._R.copy()
        else:
            Pq = np.asarray(P0, dtype=float)
            if Pq.shape != (3, 3) or not np.all(np.isfinite(Pq)):
                raise ValueError(f"P0 must be a finite 3x3 matrix, got shape {Pq.shape}")
            if not np.allclose(Pq, Pq.T) or np.min(np.linalg.eigvalsh(Pq)) < 0:
                raise ValueError("P0 must be symmetric positive semi-definite")
        H = self.H
        self._k = 0
        self._irregular = False
        self._set_sample_time(self.dt)  # the nominal interval again
        self._t = 0.0
        self._skipped = 0
        self._frozen_steps = 0
        self._decisions: list[FaultDecision] = []
        self._events: list[DecisionEvent] = []
        self._recovered = False
        self._hold_until = 0.0
        self._rejected_now = False
        self._relocalised = False
        self._w = np.zeros(self.n)
        self._bank.reset(q, Pq)
        self._cal.reset(q, Pq)
        self._robust.reset()
        self._qnoise.reset()
        self._lag.reset()
        self._lag.sync(self._bank.hypothesis_models())
        self._watch_healthy()
        self._status = DetectorStatus.HEALTHY
        self._last = self._make_output(
            False, False, np.zeros(H), np.zeros(H), np.zeros(H), np.zeros(H), np.zeros((H, 3)),
            np.repeat(self._R[None], H, 0), np.zeros(H, bool),
        )
        if self._history is not None:
            self._history.clear(Pq)

    def _watch_healthy(self) -> None:
        """No decision in force: healthy decided, one failed wheel watched for."""
        self._ref = 0
        self._phase = Phase.WATCHING
        self._first: FirstFault | None = None
        self._confirm = ConfirmCounter()
        self._free = FreeWheelTest()
        self._pairs = [FreeWheelTest() for _ in self._bank.pair_slots]
        self._deferred = 0
        self._second_free = False
        self._probs.reset(0)
        self._kinds.clear()
        self._watch.stop()
        self._labels = ("healthy",) + tuple(f"wheel {j} {self._word}" for j in range(1, self.H))
        self._estimate = self._healthy
        self._probe = np.zeros(self.n)

    def output(self) -> DetectorOutput:
        """The output of the last step (or of the reset)."""
        return self._last

    def step(
        self,
        omega_cmd: ArrayLike,
        z: ArrayLike | None,
        dt: float | None = None,
        probing: bool = False,
    ) -> DetectorOutput:
        """Predict every hypothesis with ``omega_cmd``, then update with the pose ``z``.

        Parameters
        ----------
        omega_cmd : (n,) array
            Wheel speeds [rad/s] commanded over the interval.
        z : (3,) array or None
            Pose ``[x, y, phi]`` measured at the end of that interval; ``None`` or non-finite
            skips the update (counted in :attr:`skipped_updates`).
        dt : float, optional
            Length of the interval [s] when it is not the nominal ``dt`` (a robot's irregular
            sample times): every filter predicts over it. The information bound assumes the
            nominal sample time and is not given for a run with other intervals.
        probing : bool
            ``omega_cmd`` is (partly) a designed probe (:mod:`omnifault.runtime.mission_probe`,
            the self-test): with ``lag_allowance: probing`` an identified motor lag and its
            small allowance are used for this step only (:mod:`.lag`).
        """
        w = check_vector("omega_cmd", omega_cmd, self.n)
        zv = measurement_or_none(z)
        bank, ref = self._bank, self._ref
        h = self.dt if dt is None else check_dt(dt)
        if h != bank.dt:
            self._set_sample_time(h)
        self._prepare_filters(w)
        self._k += 1
        self._t = self._k * self.dt if not self._irregular else self._t + h
        self._w = w
        self._watch.command(w)
        cal = self._cal
        lag, qn = self._lag, self._qnoise
        var = qn.step(w)
        # the lag models first: the lag in force judges this sample only if it explains it
        lag.evaluate(w, zv, qn.change, bank.hypothesis_models(),
                     (cal.scale, cal.yaw_scale, cal.cov))  # fmt: skip
        tight = (probing or self.settings.lag_allowance == "always") and lag.explains()
        if tight:
            var = qn.variance(lag.noise)
        wm = lag.lagged if tight else w  # what the motors turn over the step
        if self._history is not None:
            self._history.append(self._t, wm, bank.pose(ref), zv is not None)
        bank.set_wheel_variance(var)
        bank.set_calibration(cal.scale, cal.yaw_scale, cal.cov)
        r = bank.step(wm, zv, ref)
        used = zv is not None and not self._reject(r, zv)
        H = self.H
        blind, frozen = freeze(r.sep[:H].tolist(), r.lsep.tolist(), ref, self.settings.freeze_kl)
        est = self._estimate
        lag.commit(used)
        if self._relocalised:  # the lag models restart where the bank's filters did
            lag.sync(bank.hypothesis_models())
            self._relocalised = False
        cal.step(wm, zv if used else None, est.gamma, est.offset, var,
                 self._calibration_mask(used, blind), bank.mix(ref))  # fmt: skip
        if used:
            new = self._learn(r, blind, frozen)
        else:
            self._skipped += zv is None
            new = False
        self._estimate = self._refresh_estimate()
        self._probe = self._watch.probe(self._t, self._estimate.gamma)
        self._status = self._status_now(True in blind)
        if used:
            self._last = self._make_output(
                True, new, r.ll[:H], r.nis[:H], r.sep[:H], r.lsep, r.E, r.S, np.array(frozen)
            )
        else:
            self._last = self._make_output(
                False, False, np.zeros(H), np.zeros(H), r.sep[:H], r.lsep, np.zeros((H, 3)), r.S,
                np.zeros(H, dtype=bool),
            )
        return self._last

    def _reject(self, r: BankStep, z: FloatArray) -> bool:
        """The outlier gate (:mod:`.robust`): True when no filter explains ``z``; the filters
        then keep their predictions, and a run of rejections re-localises them at ``z``."""
        rob = self._robust
        self._rejected_now = rob.gate(r.nis.tolist())
        if not self._rejected_now:
            return False
        self._bank.reject()
        if rob.relocalise_now():
            self._bank.relocalise(z, self._R)
            self._cal.relocalise(z, self._R)
            self._relocalised = True
        return True

    def _calibration_mask(self, used: bool, blind: list[bool]) -> FloatArray | None:
        """Which calibration parameters learn from this sample (None: none): only while the
        bank is confident in its decided model (:mod:`.calibration`)."""
        if not used or self._t < self._hold_until or blind.count(True) == self.H - 1:
            return None
        lp, ref = self._probs.log_p, self._ref
        top = self._log_rest + self.settings.calibration_quiet_log_odds
        for h, x in enumerate(lp):
            # a hypothesis gaining evidence freezes the calibration, unless what it fits is a
            # calibration error itself (its wheel's speed within the calibration band)
            if h != ref and x > top and (h == 0 or not self._within_calibration(h)):
                return None
        first = self._first
        if first is None:
            return self._mask_all
        mask = self._mask_all.copy()
        mask[first.slot - 1] = 0.0
        if self._phase.decided:
            mask[self._ref - 1] = 0.0
        return mask

    def _prepare_filters(self, w: FloatArray) -> None:
        """Before a step: restart the dormant filters; second-fault filters follow the first."""
        bank, ref = self._bank, self._ref
        dormant = self._probs.dormant(ref)
        if dormant:
            bank.restart(dormant, ref)
        first = self._first
        if self._free.dormant and first is not None:
            bank.restart_free(ref, first.slot - 1, w[first.slot - 1])
        dormant_pairs = [k for k, t in zip(bank.pair_slots, self._pairs, strict=True) if t.dormant]
        if dormant_pairs:
            bank.restart_pairs(dormant_pairs)
        if self._phase is Phase.ONE_FAULT and first is not None and not self._second_rising(first):
            bank.follow_first(first.slot)
            if self._watch.dormant and bank.latched_slot is not None:
                est = self._estimate
                bank.restart_latched(ref, est.gamma, est.offset)

    def _second_rising(self, first: FirstFault) -> bool:
        """More than three wheels: a second-fault hypothesis holds more than
        ``_SECOND_RISING_P`` of the probability. The decided filter's estimate of the first
        wheel then drifts to explain the second failure too (a locked wheel read as partial,
        then free), so the second-fault filters keep the first wheel where it was: the
        pair filters (one of the two free-spinning) are tested against that model. Three wheels
        keep following (a second failure there stops the robot whatever the kinds)."""
        if not self._bank.pair_slots:
            return False
        _, p = most_probable_fault(self._probs.log_p, first.slot)
        return p > _SECOND_RISING_P

    def _learn(self, r: BankStep, blind: list[bool], frozen: list[bool]) -> bool:
        """Use a measurement: Bayes' rule, the free-spinning CUSUM, the decision and the
        free-spinning test. Returns True when a decision was taken."""
        H, ref, F = self.H, self._ref, self._bank.free_slot
        ll = self._robust.log_likelihoods(r.ll.tolist(), r.nis.tolist(), ref)
        if not self._probs.update(ll[:H], frozen, ref):
            self._frozen_steps += 1
        at_rest = blind.count(True) == H - 1
        kl_min = self.settings.freeze_kl
        if F is not None and self._free.active and not at_rest and r.sep[F] >= kl_min:
            self._free.accumulate(ll[F], ll[ref])
        # a pair (two failed wheels, one of them free-spinning) must beat the decided model,
        # the second-fault model of its wheel (both held at their estimates, as two locked ones
        # would be) and the pairs of the other kinds of its wheel
        bank = self._bank
        for k, test, h in zip(bank.pair_slots, self._pairs, bank.pair_wheels(), strict=True):
            if test.active and not at_rest and r.sep[k] >= kl_min:
                rival = max(ll[x] for x in bank.pair_siblings(k))
                test.accumulate(ll[k], max(ll[ref], ll[h], rival))
        L = self._bank.latched_slot
        if L is not None and self._watch.active and not at_rest:
            # evidence counts only while the wheel turns at its command; a sample where it does
            # not takes one sample's worth (the cap) away
            self._watch.accumulate(ll[0], ll[L], self._robust.cap, self._follows_command())
        new = self._decide()
        if self._free.active:
            # after the decision: a second fault ends the test
            self._test_free()
        if self._phase is Phase.ONE_FAULT:
            new = self._test_pairs() or new
        return new

    def _decide(self) -> bool:
        """Count the most probable fault against the threshold; latch it once confirmed (a
        second fault for longer); withdraw the decision when the healthy model is back."""
        s = self.settings
        phase = self._phase
        lp = self._probs.log_p
        if phase is Phase.ONE_FAULT and self._watch.observe(
            math.exp(lp[0]), s.threshold, self._h,
            all([lp[0] >= x for h, x in enumerate(lp) if h not in (0, self._ref)])
            and self._follows_command(),
        ):
            self._recover()
            return False
        if phase.decided or (phase is Phase.ONE_FAULT and not s.watch_second_fault):
            return False
        skip = self._first.slot if self._first is not None else 0
        need = s.confirm_samples if skip == 0 else s.second_fault_confirm_samples
        best, pbest = most_probable_fault(self._probs.log_p, skip)
        # a second wheel counts only while calibration cannot explain it, every sample
        above = pbest >= s.threshold and not (skip and self._within_calibration(best))
        if self._confirm.observe(best, above) < need:
            self._deferred = 0
            return False
        if skip and self._defer_stop(skip, best):
            return False
        self._latch(best, pbest)
        return True

    def _defer_stop(self, first: int, second: int) -> bool:
        """Hold a confirmed second fault that would stop the robot while a pair filter of its
        wheel (the base driven on, one of the two wheels free-spinning) gains evidence over it,
        for up to ``second_fault_confirm_samples`` more samples: two locked wheels and a free
        one with a failed one fit alike while the robot hardly moves. The pair must then win
        with the decision's log-odds (:meth:`_test_pairs`, :meth:`_best_pair`); otherwise the
        robot stops. True while held."""
        if self._deferred >= self.settings.second_fault_confirm_samples:
            return False
        if self._second_phase(first, second) is not Phase.UNCONTROLLABLE:
            return False
        bank = self._bank
        if not any(t.active and t.cusum > 0.0 and bank.pair_of(k)[0] == second
                   for k, t in zip(bank.pair_slots, self._pairs, strict=True)):  # fmt: skip
            return False
        self._deferred += 1
        return True

    def _recovery_under_test(self) -> bool:
        """The healthy model gained a quarter of the decision's log-odds on the latched one
        while the wheel followed its command (:mod:`.recovery`)."""
        return self._watch.active and self._watch.cusum >= 0.25 * self._h

    def _follows_command(self) -> bool:
        """The decided wheel turns at its command, as the free-spinning filter estimates its
        speed, and the command moved by ``recovery_min_command_change`` within the last second:
        a wheel that drives again follows it, a free-spinning or stuck one does not (it
        ignores the probe; a free wheel coasting at a steady command cannot be told from one
        that drives). False without that filter (a free wheel could not be told from a
        wheel that drives again). More than three wheels: a free-spinning wheel's speed does
        not show in the motion (the others set the twist), so the speed is the decided filter's
        held wheel, ``g omega + o``, which the rolling constraint makes observable."""
        first, bank, s = self._first, self._bank, self.settings
        assert first is not None
        slot = bank.free_slot if self._free.active else None
        if slot is None:
            return False
        w = float(self._w[first.slot - 1])
        if abs(w) < 2.0 * s.offset_snap or not self._watch.command_varied:
            return False
        if mixes(self.params.n_wheels):
            speed, var = self._wheel_speed(first.slot)
        else:
            speed, var = float(bank.X[slot, 4]), max(float(bank.P[slot, 4, 4]), 0.0)
        tol = max(s.calibration_range * abs(w), s.offset_snap) + s.snap_sigmas * math.sqrt(var)
        # at the command, and told apart from a stopped wheel
        return abs(speed - w) <= tol < abs(speed)

    def _within_calibration(self, slot: int) -> bool:
        """Hypothesis ``slot``'s wheel cannot be told from a calibration error now: the speed
        it gives the wheel, ``g omega + o`` at the current command, is within ``snap_sigmas``
        of the command give or take ``calibration_range`` (and ``offset_snap``). The remaining
        wheels then explain the evidence: a second fault is not declared."""
        s = self.settings
        w = float(self._w[slot - 1])
        speed, var = self._wheel_speed(slot)
        band = s.calibration_range * abs(w) + s.offset_snap
        return abs(speed - w) - s.snap_sigmas * math.sqrt(var) <= band

    def _wheel_speed(self, slot: int) -> tuple[float, float]:
        """Speed ``g omega + o`` that hypothesis ``slot``'s filter gives its wheel at the current
        command, and its variance."""
        x, P = self._bank.X[slot], self._bank.P[slot]
        w = float(self._w[slot - 1])
        speed = float(x[3]) * w + float(x[4])
        var = w * w * float(P[3, 3]) + 2.0 * w * float(P[3, 4]) + float(P[4, 4])
        return speed, max(var, 0.0)

    def _latch(self, slot: int, prob: float) -> None:
        """Latch the decision of hypothesis ``slot`` (probability ``prob``)."""
        first = self._first is None
        if first:
            self._kinds.clear()
        g, o, kind = self._classify(slot, first)
        gamma = self._estimate.gamma.copy()
        offset = self._estimate.offset.copy()
        gamma[slot - 1], offset[slot - 1] = g, o
        self._decisions.append(FaultDecision(self._t, slot, kind, gamma, offset, prob))
        self._event(slot, kind, "decided" if first else "second fault")
        self._confirm.clear()
        self._ref = slot
        self._bank.decide(slot)
        self._hold_until = self._t + self.settings.calibration_hold_s
        if self._first is None:
            self._latch_first(slot)
            return
        held = self._second_phase(self._first.slot, slot)
        if (pair := self._best_pair(slot, held)) is not None:
            # a pair filter explains this wheel better than both wheels held: take it
            self._decisions.pop()
            self._events.pop()
            self._latch_pair(pair)
        else:
            # the first wheel's model stays at its estimate of this moment
            self._phase = held
            j0 = self._first.slot - 1
            self._first.frozen_hat = (float(gamma[j0]), float(offset[j0]))
            self._free.stop()
            self._watch.stop()
            self._stop_pairs()

    def _stop_pairs(self) -> None:
        for test in self._pairs:
            test.stop()

    def _test_pairs(self) -> bool:
        """Decide whether two wheels failed, one of them free-spinning (more than three
        wheels): a pair filter whose CUSUM against the decided filter, that wheel's
        second-fault filter and the pairs of the other kinds holds the decision's log-odds for
        ``second_fault_confirm_samples`` (the second-fault rule) wins, and the two wheels are
        the decided faults. True when it decided."""
        allowed = not self._recovery_under_test()
        need = self.settings.second_fault_confirm_samples
        for k, test in zip(self._bank.pair_slots, self._pairs, strict=True):
            if test.active and test.confirm(self._h, need, allowed):
                self._latch_pair(k)
                return True
        return False

    def _best_pair(self, wheel: int, held: Phase) -> int | None:
        """The pair filter of ``wheel`` with evidence over both wheels held, the largest of its
        kinds; None without one. Evidence is a CUSUM above 0 when both held (phase ``held``)
        leave the base driven too, and the decision's log-odds when they would stop it: with
        two locked wheels every model with that wheel failed fits a robot that hardly moves,
        and a little evidence is no reason to drive on."""
        best, top = None, self._h if held is Phase.UNCONTROLLABLE else 0.0
        for k, test in zip(self._bank.pair_slots, self._pairs, strict=True):
            if test.active and self._bank.pair_of(k)[0] == wheel and test.cusum > top:
                best, top = k, test.cusum
        return best

    def _latch_pair(self, pair_slot: int) -> None:
        """Latch a pair filter's decision: the first wheel free-spinning and the pair's wheel
        free-spinning or held (its kind then classified from its estimate)."""
        first = self._first
        assert first is not None
        bank = self._bank
        h = bank.pair_takes_over(pair_slot)
        second_free = bank.pair_of(pair_slot)[1] == "free"
        if not self._free.found:
            self._free.found = True
            self._kinds.set_free(self._free.cusum)
            self._event(first.slot, "free", "kind")
        self._free.stop()
        self._watch.stop()
        self._stop_pairs()
        self._second_free = second_free
        gamma, offset = self._ones.copy(), self._zeros.copy()
        gamma[first.slot - 1] = 0.0
        kind = "free"
        if second_free:
            gamma[h - 1] = 0.0
        else:
            g, o, kind = self._classify(h)
            gamma[h - 1], offset[h - 1] = g, o
        first.frozen_hat = (0.0, 0.0)
        prob = float(math.exp(self._probs.log_p[h]))
        self._decisions.append(FaultDecision(self._t, h, kind, gamma, offset, prob))
        self._event(h, kind, "second fault")
        self._confirm.clear()
        self._ref = h
        bank.decide(h)
        self._hold_until = self._t + self.settings.calibration_hold_s
        labels = list(self._labels)
        labels[h] = (
            f"wheels {min(first.slot, h)}, {max(first.slot, h)} free-spinning" if second_free
            else f"wheel {first.slot} free-spinning, wheel {h} failed"
        )  # fmt: skip
        self._labels = tuple(labels)
        locked = () if second_free else (h,)
        free = (first.slot, h) if second_free else (first.slot,)
        self._phase = (
            Phase.TWO_FAULTS if controllable(self.params, locked, free) else Phase.UNCONTROLLABLE
        )

    def _second_phase(self, first: int, second: int) -> Phase:
        """``two faults`` when the base stays controllable with wheels ``first`` and ``second``
        failed (the second taken as locked, the first as free if it was found so), else
        ``uncontrollable``."""
        free = (first,) if self._free.found else ()
        locked = tuple(sorted({second} | ({first} - set(free))))
        return Phase.TWO_FAULTS if controllable(self.params, locked, free) else (
            Phase.UNCONTROLLABLE
        )

    def _event(self, wheel: int, kind: str, event: str) -> None:
        conf = self._kinds.confidence if event != "second fault" else None
        self._events.append(DecisionEvent(self._t, wheel, kind, event, conf))

    def _recover(self) -> None:
        """Withdraw the decision in force: the healthy model is back (:mod:`.recovery`)."""
        first = self._first
        assert first is not None
        self._event(first.slot, self._kinds.kind or "locked", "recovered")
        self._bank.restore()
        self._lag.rebase()
        self._lag.sync(self._bank.hypothesis_models())
        self._watch_healthy()
        self._recovered = True
        self._hold_until = self._t + self.settings.calibration_hold_s

    def _latch_first(self, slot: int) -> None:
        """Re-base the bank on the first decided wheel and watch every other one."""
        self._phase = Phase.ONE_FAULT
        self._first = FirstFault(slot)
        self._watch.start(self._t, slot - 1)
        self._labels = tuple(
            lab if h in (0, slot) else f"wheels {min(slot, h)}, {max(slot, h)} failed"
            for h, lab in enumerate(self._labels)
        )
        self._bank.rebase(slot)
        self._lag.rebase()
        self._lag.sync(self._bank.hypothesis_models())
        self._probs.reset(slot)
        if self._bank.free_slot is not None:
            self._bank.start_free_filter(slot - 1)
            self._free.start()
        for test in self._pairs:
            test.start()

    def _test_free(self) -> None:
        """Decide whether the decided wheel spins freely; if so its filter takes that model."""
        # a wheel whose recovery is under test is not taken for a free-spinning one
        first = self._first
        allowed = not self._recovery_under_test() and not (
            first is not None and self._second_rising(first)
        )
        if not self._free.confirm(self._h, self.settings.confirm_samples, allowed):
            return
        ref = self._ref
        self._bank.free_takes_over(ref)
        labels = list(self._labels)
        labels[ref] = f"wheel {ref} free-spinning"
        self._labels = tuple(labels)
        self._kinds.set_free(self._free.cusum)
        self._event(ref, "free", "kind")
        # a dead motor is not a jam: the decision is no longer tested for a recovery (a free
        # model can mimic a wheel that follows its command for seconds at a time)
        self._watch.stop()

    def _classify(self, slot: int, tracked: bool = False) -> tuple[float, float, str]:
        """Fault vectors ``(gamma, offset)`` and kind of hypothesis ``slot``'s wheel. The
        tracked (first decided) wheel's kind is the model comparison of :mod:`.kind`, and its
        vectors follow that kind; any other wheel (a second fault) is :func:`.classify`'s."""
        bank, first, s = self._bank, self._first, self.settings
        x, P = bank.X[slot], bank.P[slot]
        free = self._free.found and first is not None and slot == first.slot
        if free or not tracked or not (s.estimate_gamma and s.estimate_offset):
            g, o, kind = classify(x, P, s, self.params.max_wheel_speed, free)
            if free and tracked:
                kind = "free"
            return g, o, kind
        probs = kind_posterior(x, P, *self._prior_var, s.kind_simplicity_log_odds)
        if self._kinds.observe(probs, hold=self._recovery_under_test()) and self._decisions:
            self._event(slot, str(self._kinds.kind), "kind")
        return _kind_vectors(x, P, str(self._kinds.kind), self.params.max_wheel_speed, s)

    def _refresh_estimate(self) -> FaultEstimate:
        """The fault vectors and kind of the decided fault(s) now."""
        first = self._first
        if first is None:
            return self._healthy
        gamma = self._ones.copy()
        offset = self._zeros.copy()
        j = first.slot
        free = (j,) if self._free.found else ()
        if first.frozen_hat is not None:
            gamma[j - 1], offset[j - 1] = first.frozen_hat
            if self._second_free:
                gamma[self._ref - 1] = 0.0
                return FaultEstimate(gamma, offset, "free", tuple(sorted((j, self._ref))))
            g, o, kind = self._classify(self._ref)
            gamma[self._ref - 1], offset[self._ref - 1] = g, o
            return FaultEstimate(gamma, offset, kind, free)
        g, o, kind = self._classify(j, tracked=True)
        gamma[j - 1], offset[j - 1] = g, o
        return FaultEstimate(gamma, offset, kind, free)

    def _status_now(self, blind_any: bool) -> DetectorStatus:
        if self._phase is Phase.UNCONTROLLABLE:
            return DetectorStatus.UNCONTROLLABLE
        if self._phase is Phase.ONE_FAULT or self._phase is Phase.TWO_FAULTS:
            return DetectorStatus.FAULT
        if blind_any or self._probs.log_p[0] < _LOG_HALF:
            return DetectorStatus.UNDETERMINED
        return DetectorStatus.RECOVERED if self._recovered else DetectorStatus.HEALTHY

    def _make_output(
        self,
        updated: bool,
        new: bool,
        ll: FloatArray,
        nis: FloatArray,
        sep: FloatArray,
        lsep: FloatArray,
        E: FloatArray,
        S: FloatArray,
        frozen: NDArray[np.bool_],
    ) -> DetectorOutput:
        """The output of this step (positional: the cheapest way to build a frozen dataclass)."""
        est, cal = self._estimate, self._cal
        in_force = self._decisions[-1] if self._decisions and self._first is not None else None
        return DetectorOutput(
            self._t, self._bank.X[self._ref, :3].copy(), self._probs.probabilities(),
            self._labels, self._status, in_force, est.gamma.copy(), est.offset.copy(),
            self._ref, new, updated, ll, nis, sep, lsep, E, S, frozen, est.kind,
            self._kinds.confidence if est.kind is not None else None, self._rejected_now,
            self._robust.rejected, self._robust.relocalisations, cal.scale, cal.body_scale,
            cal.std, tuple(self._events), self._probe.copy(), est.free,
        )

    def filter_state(self, slot: int) -> tuple[FloatArray, FloatArray]:
        """State ``[x, y, phi, gamma, offset]`` (5,) and covariance (5, 5) of one hypothesis."""
        if not 0 <= slot < self.H:
            raise ValueError(f"slot must be in 0..{self.H - 1}, got {slot}")
        return self._bank.filter_state(slot)

    def _set_sample_time(self, h: float) -> None:
        if abs(h - self.dt) > 1e-9 * self.dt:
            self._irregular = True
        self._bank.set_sample_time(h)
        self._cal.set_sample_time(h)
        self._qnoise.set_sample_time(h)
        self._lag.set_sample_time(h)

    def information_bound_s(
        self,
        true_mode: int,
        onset_time_s: float,
        gamma: ArrayLike | None = None,
        offset: ArrayLike | None = None,
    ) -> float | None:
        """Earliest delay [s] at which any sequential test with this detector's threshold could
        isolate the fault, given the commands of this run (Lorden-type information bound).

        From the onset, for the true hypothesis (wheel ``true_mode`` locked, or the given fault
        vectors) against every other hypothesis of the initial bank (healthy and the other locked
        wheels, known exactly), the per-sample Kullback-Leibler divergence between their predicted
        measurement distributions is accumulated (linearised Kalman filters started from the same
        state at onset, the first interval split at the onset). The bound is the first sample time
        minus onset at which the divergence from healthy reaches :attr:`decision_log_odds` and the
        divergence from every other wheel :attr:`isolation_log_odds` (their prior odds are even).

        Returns None when it is never reached in the recorded run (or no history is kept). The
        computation runs over the whole recorded history when called (see :mod:`.bound`); the
        recording itself costs a few array writes per step.
        """
        if isinstance(true_mode, bool) or not 1 <= int(true_mode) <= self.n:
            raise ValueError(f"true_mode must be a wheel in 1..{self.n}, got {true_mode}")
        if not math.isfinite(onset_time_s) or onset_time_s < 0:
            raise ValueError(f"onset_time_s must be a finite time >= 0 s, got {onset_time_s}")
        if self._history is None or self._irregular:
            return None
        return information_bound(
            self.params, self.dt, self._R, self._history.view(), int(true_mode),
            float(onset_time_s), self._h, self._h_iso, gamma=gamma, offset=offset,
            wheel_std=self.wheel_std, process_noise_floor=self.settings.process_noise_floor,
        )


def _kind_vectors(
    x: FloatArray, P: FloatArray, kind: str, vmax: float, s: DetectorSettings
) -> tuple[float, float, str]:
    """``(gamma, offset, kind)`` of a wheel of that kind from its filter's ``(g, o)`` estimate:
    the estimate conditioned on the kind's constraint (:mod:`.kind`). A partial wheel whose
    ``gamma`` cannot be told from ``[0, gamma_snap)`` within ``snap_sigmas`` is handed out as
    locked (a controller must not count on a wheel that may be dead, as :func:`.classify`)."""
    g, o = float(x[3]), float(x[4])
    pgg, pgo, poo = float(P[3, 3]), float(P[3, 4]), float(P[4, 4])
    if kind == "stuck":
        oc = o - pgo / pgg * g if pgg > 0 else o
        return 0.0, min(max(oc, -vmax), vmax), kind
    if kind == "partial":
        gc = g - pgo / poo * o if poo > 0 else g
        var = pgg - pgo**2 / poo if poo > 0 else pgg
        if gc - s.snap_sigmas * math.sqrt(max(var, 0.0)) < s.gamma_snap:
            return 0.0, 0.0, "locked"
        return min(gc, 1.0), 0.0, kind
    return 0.0, 0.0, kind
