"""Fault detection and isolation with a bank of EKFs and Bayesian mode probabilities.

The bank (multiple-model adaptive estimation, paper section IV-B) runs one EKF per hypothesis:
``healthy`` and, for every wheel ``j``, ``wheel j failed``. All filters share the noise model and
the exact discretisation of :mod:`omnifault.model`; the bank step (predict, Joseph update,
innovations, ``S``, NIS, log-likelihoods of all hypotheses) is one compiled CasADi function.

Design
------
**Fault hypotheses that do not need the fault kind.** The filter of ``wheel j failed`` carries
the wheel's effectiveness ``g_j`` and stuck offset ``o_j`` [rad/s] as augmented states (actual
speed ``g_j omega_j + o_j``) with a Gaussian prior centred at the locked wheel ``(0, 0)``
(``gamma_prior_std``, ``offset_prior_std``). The parameters enter the kinematics linearly through
the wheel speed, so the augmented EKF is the Kalman estimator of ``(g_j, o_j)`` up to the heading
nonlinearity, and its innovation likelihood is the Bayesian evidence of the hypothesis with the
parameters marginalised. A locked wheel is then found almost as fast as with the paper's fixed
``omega_j = 0`` model (the prior mean), while a stuck wheel or a partial loss is isolated as the
right wheel too, and the same filter hands out ``gamma_hat`` and ``offset_hat`` afterwards - no
hand-over transient. A grid of ``gamma`` values would need one filter per grid point (and a
second grid dimension for the offset); a small random walk on ``(g_j, o_j)`` keeps the estimate
adaptive. With ``estimate_gamma = estimate_offset = False`` the hypotheses are the paper's fixed
locked-wheel models.

**Probabilities in the log domain** (eq. 25 as ``log p += log-likelihood``, normalised with
log-sum-exp). With ``probability_model = "floor"`` every probability is held at least at
``probability_floor`` ``eps``: the log-odds of a fault against the decided mode then behave like a
CUSUM statistic, restarted at ``log eps`` instead of sinking for ever, so a fault after a long
healthy run is found as fast as an early one (the plain product of the paper locks in).
``"markov"`` uses a switching matrix instead (probability ``switch_probability`` of leaving a mode
per sample), which bounds the fault probabilities the same way.

**Restart of the dormant filters.** A hypothesis resting at the floor (with the Markov prior:
within ``restart_log_odds`` of its level) is restarted every sample from the decided filter's
pose, and its fault parameters from their prior: the CUSUM restart for the states. Without it
the filters of hypotheses that are false drift away from the robot (their model keeps predicting
a stopped wheel), and when the fault does occur they need many samples to come back: another
lock-in. A restarted filter predicts, after onset, exactly what the faulty robot does, so the
evidence grows with the squared accumulated deviation of the decided filter. (A dormant
hypothesis that is not restarted also lets its fault parameters settle on healthy-like values,
from which it reacts slowly to a real fault: this is why the Markov prior restarts within 3 nats
of its level.)

**Model error.** ``speed_error_rel`` adds process noise proportional to the commanded wheel
speeds. Without it a wheel radius 1 % off is enough for a fault hypothesis with a fitted
``gamma`` to beat the healthy one persistently (a false alarm within seconds); 5 % keeps 1-3 %
scale errors quiet for a few hundredths of a second of extra delay (see the benchmark's mismatch
sweep).

**Decision.** Wheel ``j`` is declared failed when its probability is at least ``threshold`` at
``confirm_samples`` consecutive samples; the decision latches and carries time, wheel, kind and
the estimated fault vectors. Starting from the floor the log-odds must climb
``h = log(threshold / (1 - threshold)) - log(eps)`` nats: by Lorden's bound the mean time
between false alarms is at least ``exp(h) / (H - 1)`` samples (about 3e7 samples = 900 hours at
10 Hz with the defaults), and ``h`` is also the threshold of :meth:`information_bound_s`. The
false-alarm protection is in ``h``, so ``confirm_samples = 1`` by default: a second sample adds a
full sample to every delay (benchmark: median 0.25 -> 0.33 s) for a protection that raising
``h`` gives more cheaply; it is there for sensors with outliers.

**Freeze.** A hypothesis whose measurement prediction, freshly started from the decided state
with the current command, differs from the decided mode's by a per-sample KL divergence below
``freeze_kl`` carries no information, only noise: its probability is frozen. The divergence
includes the spread of its parameter prior, so a wheel commanded ~0 that runs away (stuck) can
still be found while the others move. When the mean part alone is below ``freeze_kl`` for every
hypothesis the robot is at rest: every probability is frozen (a stuck wheel of a robot commanded
to stand still is found once it is commanded to move). The status is ``undetermined`` whenever
some wheel, were it locked, would not show now.

**After the first fault** the bank is re-based on the decided model (wheel ``j`` at its estimate)
and watches every other wheel; a second failed wheel leaves fewer than two driven wheels for three
degrees of freedom and is reported as ``uncontrollable`` so that the controller stops the robot.

**A free-spinning wheel** (motor dead, no brake) is not in the paper's model, which knows only
wheels held at a speed. Nothing holds it: the base's momentum sets its speed - it coasts after
the onset (so it shows only when the commands change or the coasting decays) and is dragged along
when the driven wheels accelerate. The ``wheel j failed`` hypothesis does isolate it, but its
slowly walking offset cannot follow that speed afterwards, and a second-fault hypothesis (one
more wheel parameter to fit) then takes the lag for a second failure: every free-wheel mission
of the MuJoCo plant was stopped as uncontrollable. So once a fault is latched, one more filter of
the bank (not among the hypotheses: their probabilities are unchanged) models ``wheel j
free-spinning``: ``g = 0`` and an offset that walks with ``free_walk_std``, restarted at the
decided filter's speed of wheel ``j`` while dormant. A CUSUM of its log-likelihood against the
decided filter's, on the same footing as the decision (freeze, ``decision_log_odds``,
``confirm_samples``), decides that the wheel spins freely; the decided filter then takes that
model over, its label becomes ``wheel j free-spinning`` and the kind ``free``. A locked wheel keeps
its tight model - the free one explains it as well but with a wider prediction, so its CUSUM
stays at 0 - and a partial one keeps its ``gamma``, which a fast offset would absorb; a stuck
wheel is now and then taken for a free one, which only widens its speed's error bar
(``benchmarks/mujoco_missions.py``, ``benchmarks/fdi.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.estimation._functions import NX, bank_function
from omnifault.estimation.bound import BoundHistory, information_bound
from omnifault.estimation.settings import DetectorSettings
from omnifault.model import RobotParams
from omnifault.model.validation import (
    check_dt,
    check_pose,
    check_pose_std,
    check_vector,
    check_wheel_std,
    measurement_or_none,
)

FloatArray = NDArray[np.float64]

STATUSES = ("healthy", "fault", "undetermined", "uncontrollable")


@dataclass(frozen=True)
class FaultDecision:
    """A latched fault decision.

    Attributes
    ----------
    time_s : float
        Time of the decision [s since reset].
    wheel : int
        Failed wheel, 1-based.
    kind : str
        ``locked``, ``stuck`` or ``partial`` (from the estimated parameters at decision time; a
        free-spinning wheel is recognised later, see :attr:`DetectorOutput.kind`).
    gamma, offset : (n,) arrays
        Fault vectors the controller should use from then on (estimate at decision time).
    probability : float
        Probability of the decided hypothesis at decision time.
    """

    time_s: float
    wheel: int
    kind: str
    gamma: FloatArray
    offset: FloatArray
    probability: float

    def to_dict(self) -> dict[str, object]:
        return {
            "time_s": self.time_s,
            "wheel": self.wheel,
            "kind": self.kind,
            "gamma": [float(g) for g in self.gamma],
            "offset": [float(o) for o in self.offset],
            "probability": self.probability,
        }


@dataclass(frozen=True)
class DetectorOutput:
    """What the detector knows after one step.

    Attributes
    ----------
    t : float
        Time since reset [s].
    x_hat : (3,)
        Pose estimate of the decided mode [m, m, rad].
    probabilities : (H,)
        Mode probabilities, in the order of ``hypotheses``.
    hypotheses : tuple of str
        Labels of the hypotheses.
    status : str
        ``healthy`` (no decision, healthy probable, every wheel observable now), ``undetermined``
        (no decision, and the robot is at rest or some wheel would not show a lock now, or the
        healthy mode is no longer probable), ``fault`` (one wheel decided failed),
        ``uncontrollable`` (a second wheel decided failed: stop the robot).
    decision : FaultDecision or None
        The latest decision in force (the first, then the second).
    gamma_hat, offset_hat : (n,)
        Fault vectors the controller should use now.
    decided_mode : int
        Index of the decided hypothesis (0 healthy, ``j`` wheel ``j``; after a second fault the
        slot of the double-fault hypothesis).
    new_decision : bool
        A decision was taken at this step.
    updated : bool
        The measurement was used (False: missing or non-finite, update skipped).
    log_likelihoods, nis : (H,)
        Per-filter innovation log-likelihood and NIS.
    separation : (H,)
        Per-sample KL divergence [nats] of the measurement predicted by each hypothesis (freshly
        started: nominal mean and parameter prior) from the decided mode's, same state.
    locked_separation : (H,)
        Its mean part: what a wheel locked at the prior mean would show. Below ``freeze_kl`` the
        hypothesis is blind now (status ``undetermined``); for all of them, the robot is at rest.
    innovations : (H, 3); innovation_cov : (H, 3, 3)
    frozen : (H,) bool
        Hypotheses whose probability was frozen at this step.
    kind : str or None
        Current classification of the decided fault: ``locked``, ``stuck``, ``partial``, or
        ``free`` once the wheel was found free-spinning (None while healthy).
    """

    t: float
    x_hat: FloatArray
    probabilities: FloatArray
    hypotheses: tuple[str, ...]
    status: str
    decision: FaultDecision | None
    gamma_hat: FloatArray
    offset_hat: FloatArray
    decided_mode: int
    new_decision: bool = False
    updated: bool = True
    log_likelihoods: FloatArray = field(default_factory=lambda: np.zeros(0))
    nis: FloatArray = field(default_factory=lambda: np.zeros(0))
    separation: FloatArray = field(default_factory=lambda: np.zeros(0))
    locked_separation: FloatArray = field(default_factory=lambda: np.zeros(0))
    innovations: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    innovation_cov: FloatArray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    frozen: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    kind: str | None = None


def _logsumexp(v: Sequence[float]) -> float:
    m = max(v)
    if m == -math.inf:
        return m
    return m + math.log(sum(math.exp(x - m) for x in v))


def apply_floor(logp: list[float], log_eps: float) -> list[float]:
    """Hold normalised log-probabilities at least at ``log_eps``, keeping their sum 1."""
    if log_eps == -math.inf or min(logp) >= log_eps:
        return logp
    out = list(logp)
    low = [x < log_eps for x in out]
    eps = math.exp(log_eps)
    for _ in range(len(out)):
        rest = [x for x, lo in zip(out, low, strict=True) if not lo]
        shift = math.log(1.0 - eps * sum(low)) - _logsumexp(rest)
        out = [log_eps if lo else x + shift for x, lo in zip(out, low, strict=True)]
        new = [x < log_eps and not lo for x, lo in zip(out, low, strict=True)]
        if not any(new):
            break
        low = [a or b for a, b in zip(low, new, strict=True)]
    return out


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
    >>> out.status, len(out.probabilities)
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
        n = params.n_wheels
        self.n = n
        self.H = n + 1
        ps = settings.pose_std if settings.pose_std is not None else pose_std
        self.pose_std = check_pose_std(ps)
        ws = settings.wheel_std if settings.wheel_std is not None else wheel_std
        self.wheel_std = check_wheel_std(ws)
        self._R = np.diag(self.pose_std**2)
        s = settings
        self._theta_var = np.array(
            [s.gamma_prior_std**2 if s.estimate_gamma else 0.0,
             s.offset_prior_std**2 if s.estimate_offset else 0.0]
        )
        self._theta_q = np.array(
            [s.gamma_walk_std**2 * self.dt if s.estimate_gamma else 0.0,
             s.offset_walk_std**2 * self.dt if s.estimate_offset else 0.0]
        )
        self._estimating = bool(s.estimate_gamma or s.estimate_offset)
        # one more filter (after the hypotheses) tests a free-spinning decided wheel
        self._watch_free = bool(s.watch_free_wheel and s.estimate_offset)
        self._F = self.H
        self._B = self.H + 1 if self._watch_free else self.H
        self._free_q = s.free_walk_std**2 * self.dt
        # its restart covariance: gamma pinned at 0, offset prior
        self._P0_free = np.zeros((NX, NX))
        self._P0_free[4, 4] = s.offset_prior_std**2
        lvl = s.fault_level(self.H)
        self._log_level = math.log(lvl) if lvl > 0 else -math.inf
        self._log_restart = self._log_level + s.restart_margin() + 1e-9
        self._log_floor = (
            math.log(s.probability_floor)
            if s.probability_model == "floor" and s.probability_floor > 0
            else -math.inf
        )
        self._init_level = lvl if lvl > 0 else 1e-6
        self._compiled = bank_function(params, self._B)
        self._in, self._out, self._eval = self._compiled.bind()
        self._qw0 = self.wheel_std**2
        self._rel = s.speed_error_rel
        self._in["qw"][0] = self._qw0
        self._in["qfloor"][0] = s.process_noise_floor**2
        self._in["dt"][0] = self.dt
        self._in["r2"][0] = self.pose_std**2
        self._in["thvar"][0] = self._theta_var
        self._history = BoundHistory(n) if s.keep_history else None
        self.reset(np.zeros(3))

    # ------------------------------------------------------------------ properties
    @property
    def hypotheses(self) -> tuple[str, ...]:
        """Labels of the hypotheses, in the order of the probabilities."""
        return tuple(self._labels)

    @property
    def decisions(self) -> list[FaultDecision]:
        """Decisions so far: the latched first fault, then possibly a second one."""
        return list(self._decisions)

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
        return np.exp(self._lp)

    @property
    def decision_log_odds(self) -> float:
        """``h`` [nats]: rise of the log-odds from the floor that a decision needs."""
        tau = self.settings.threshold
        lvl = math.exp(self._log_level) if math.isfinite(self._log_level) else self._init_level
        return math.log(tau / (1 - tau)) - math.log(lvl / (1 - (self.H - 1) * lvl))

    @property
    def isolation_log_odds(self) -> float:
        """Log-odds [nats] a fault needs over another fault hypothesis (equal priors)."""
        tau = self.settings.threshold
        return math.log(tau / (1 - tau))

    @property
    def status(self) -> str:
        return self._status

    # ------------------------------------------------------------------ setup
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
        n, H, B = self.n, self.H, self._B
        self._k = 0
        self._t = 0.0
        self._skipped = 0
        self._frozen_steps = 0
        self._decisions: list[FaultDecision] = []
        self._ref = 0
        self._phase = 0
        self._first_wheel = 0
        self._count = 0
        self._cand = -1
        self._free_test = False  # the extra filter tests "the decided wheel spins freely"
        self._free = False  # ... and found it
        self._free_cusum = 0.0
        self._free_count = 0
        # base fault vectors of every filter and the one-hot estimated wheel (the free-spinning
        # filter, slot B - 1 when watched, is idle - a healthy model - until a decision)
        self._G = np.ones((B, n))
        self._O = np.zeros((B, n))
        self._sel = np.zeros((B, n))
        for j in range(1, H):
            self._sel[j, j - 1] = 1.0
        self._Gnom = np.ones((B, n))
        self._Onom = np.zeros((B, n))
        for j in range(1, H):
            self._Gnom[j, j - 1] = 0.0
        word = "failed" if self._estimating else "locked"
        self._labels = ["healthy"] + [f"wheel {j} {word}" for j in range(1, H)]
        self._in["G"][:] = self._G
        self._in["O"][:] = self._O
        self._in["Sel"][:] = self._sel
        qth = np.zeros((B, 2))
        qth[1:H] = self._theta_q
        self._in["qth"][:] = qth
        self._in["ref"][0] = 0.0
        self._in["ref"][0, 0] = 1.0
        X = self._in["X"]
        # (B, 5, 5) view of the packed covariances (column-major, symmetric)
        P = self._P = self._in["P"].reshape(B, NX, NX)
        self._P0_theta = np.zeros((NX, NX))
        self._P0_theta[3:, 3:] = np.diag(self._theta_var)
        self._has_theta = [bool(self._sel[h].any()) for h in range(B)]
        X[:, :3] = q
        X[:, 3:] = 0.0
        P[:] = 0.0
        P[:, :3, :3] = Pq
        for j in range(1, H):
            P[j, 3:, 3:] = np.diag(self._theta_var)
        self._lp = [math.log(self._init_level)] * H
        self._lp[0] = math.log(1.0 - (H - 1) * self._init_level)
        self._gamma_hat = np.ones(n)
        self._offset_hat = np.zeros(n)
        self._kind: str | None = None
        self._first_hat = (1.0, 0.0)
        self._status = "healthy"
        self._last = self._make_output(
            updated=False, new=False, ll=np.zeros(H), nis=np.zeros(H), sep=np.zeros(H),
            lsep=np.zeros(H), E=np.zeros((H, 3)), S=np.repeat(self._R[None], H, 0),
            frozen=np.zeros(H, bool),
        )
        if self._history is not None:
            self._history.clear(Pq)

    # ------------------------------------------------------------------ stepping
    def output(self) -> DetectorOutput:
        """The output of the last step (or of the reset)."""
        return self._last

    def step(self, omega_cmd: ArrayLike, z: ArrayLike | None) -> DetectorOutput:
        """Predict every hypothesis with ``omega_cmd``, then update with the pose ``z``.

        Parameters
        ----------
        omega_cmd : (n,) array
            Wheel speeds [rad/s] commanded over the last ``dt``.
        z : (3,) array or None
            Pose ``[x, y, phi]`` measured at the end of that interval; ``None`` or non-finite
            skips the update (counted in :attr:`skipped_updates`).
        """
        w = check_vector("omega_cmd", omega_cmd, self.n)
        zv = measurement_or_none(z)
        H, ref, F = self.H, self._ref, self._F
        inp = self._in
        X = inp["X"]
        P = self._P
        # restart dormant hypotheses from the decided filter (CUSUM restart of the states)
        lp = self._lp
        for h in range(H):
            if h != ref and lp[h] <= self._log_restart:
                X[h, :3] = X[ref, :3]
                P[h] = self._P0_theta if self._has_theta[h] else 0.0
                P[h, :3, :3] = P[ref, :3, :3]
                X[h, 3:] = 0.0
        if self._free_test and self._free_cusum <= 0.0:
            # dormant free-spinning test: restart at the decided filter's speed of the wheel
            jf = self._first_wheel - 1
            X[F, :3] = X[ref, :3]
            X[F, 3] = 0.0
            X[F, 4] = X[ref, 3] * w[jf] + X[ref, 4]
            P[F] = self._P0_free
            P[F, :3, :3] = P[ref, :3, :3]
        if self._phase == 1:
            # second-fault hypotheses model the first wheel at its current estimate
            j = self._first_wheel - 1
            g, o = X[self._first_wheel, 3], X[self._first_wheel, 4]
            inp["G"][1:, j] = g
            inp["O"][1:, j] = o
            self._Gnom[1:, j] = g
            self._Onom[1:, j] = o
        q_prev = X[ref, :3].copy()
        inp["omega"][0] = w
        inp["qw"][0] = self._qw0 + (self._rel * w) ** 2
        inp["Anom"][:] = self._Gnom * w + self._Onom
        inp["z"][0] = zv if zv is not None else X[ref, :3]
        self._eval()
        out = self._out
        ll_all = out["LL"][:, 0].copy()
        sep_all = out["SEP"][:, 0].copy()
        ll, sep = ll_all[:H], sep_all[:H]
        lsep = out["LSEP"][:H, 0].copy()
        used = zv is not None
        kl_min = self.settings.freeze_kl
        blind = lsep < kl_min
        blind[ref] = False
        if used:
            X[:] = out["Xu"]
            inp["P"][:] = out["Pu"]
            if np.count_nonzero(blind) == H - 1:
                # at rest: nothing tells the hypotheses apart, freeze them all
                frozen = np.ones(H, dtype=bool)
            else:
                frozen = sep < kl_min
            frozen[ref] = False
            self._update_probabilities(ll.tolist(), frozen.tolist())
            at_rest = bool(np.count_nonzero(blind) == H - 1)
            if self._free_test and not at_rest and sep_all[F] >= kl_min:
                self._free_cusum = max(0.0, self._free_cusum + ll_all[F] - ll_all[ref])
        else:
            self._skipped += 1
            X[:] = out["Xp"]
            inp["P"][:] = out["Pp"]
            frozen = np.zeros(H, dtype=bool)
        self._k += 1
        self._t = self._k * self.dt
        if self._history is not None:
            self._history.append(self._t, w, q_prev, used)
        new = self._decide() if used else False
        if used and self._free_test:
            # after the decision: a second fault ends the test (the lag it causes is not a
            # free-spinning first wheel)
            self._test_free()
        self._refresh_estimates()
        self._status = self._status_now(blind)
        if used:
            self._last = self._make_output(
                updated=True, new=new, ll=ll, nis=out["NIS"][:H, 0].copy(), sep=sep, lsep=lsep,
                E=out["E"][:H].copy(), S=out["S"][:H].reshape(H, 3, 3).copy(), frozen=frozen,
            )
        else:
            self._last = self._make_output(
                updated=False, new=new, ll=np.zeros(H), nis=np.zeros(H), sep=sep, lsep=lsep,
                E=np.zeros((H, 3)), S=out["S"][:H].reshape(H, 3, 3).copy(), frozen=frozen,
            )
        return self._last

    def _update_probabilities(self, ll: list[float], frozen: list[bool]) -> None:
        """Bayes' rule (eq. 25) in the log domain, with the floor or the switching prior."""
        s = self.settings
        ref = self._ref
        H = self.H
        if all(frozen[h] for h in range(H) if h != ref):
            self._frozen_steps += 1
            return
        llr = ll[ref]
        ll = [llr if f else x for x, f in zip(ll, frozen, strict=True)]
        lp = self._lp
        if s.probability_model == "markov":
            # switching prior among the hypotheses that can be told apart now
            idx = [h for h in range(H) if not frozen[h]]
            lsw = math.log(s.switch_probability / (H - 1))
            lstay = math.log(1.0 - s.switch_probability / (H - 1) * (len(idx) - 1))
            prior = list(lp)
            for a in idx:
                prior[a] = _logsumexp([lp[b] + (lstay if b == a else lsw) for b in idx])
            lp = prior
        lp = [a + b for a, b in zip(lp, ll, strict=True)]
        c = _logsumexp(lp)
        lp = [a - c for a in lp]
        self._lp = apply_floor(lp, self._log_floor)

    def _decide(self) -> bool:
        s = self.settings
        if self._phase >= 2 or (self._phase == 1 and not s.watch_second_fault):
            return False
        best, pbest = -1, -1.0
        for h in range(1, self.H):
            if self._phase == 1 and h == self._first_wheel:
                continue
            ph = math.exp(self._lp[h])
            if ph > pbest:
                best, pbest = h, ph
        if pbest >= s.threshold:
            self._count = self._count + 1 if best == self._cand else 1
            self._cand = best
        else:
            self._count, self._cand = 0, -1
        if self._count < s.confirm_samples:
            return False
        self._latch(best, pbest)
        return True

    def _latch(self, slot: int, prob: float) -> None:
        H = self.H
        X = self._in["X"]
        g, o, kind = self._classify(slot)
        gamma = self._gamma_hat.copy()
        offset = self._offset_hat.copy()
        gamma[slot - 1], offset[slot - 1] = g, o
        self._decisions.append(FaultDecision(self._t, slot, kind, gamma, offset, prob))
        self._count, self._cand = 0, -1
        self._ref = slot
        self._in["ref"][0] = 0.0
        self._in["ref"][0, slot] = 1.0
        self._gamma_hat, self._offset_hat, self._kind = gamma, offset, kind
        if self._phase == 0:
            self._phase = 1
            self._first_wheel = slot
            j = slot - 1
            for h in range(1, H):
                if h != slot:
                    self._labels[h] = f"wheels {min(slot, h)}, {max(slot, h)} failed"
            # nominal models for the separation: wheel j at its estimate, wheel h locked
            self._Gnom[:] = 1.0
            self._Onom[:] = 0.0
            for h in range(1, H):
                if h != slot:
                    self._Gnom[h, h - 1] = 0.0
            self._Gnom[1:, j] = X[slot, 3]
            self._Onom[1:, j] = X[slot, 4]
            lvl = self._init_level
            self._lp = [math.log(lvl)] * H
            self._lp[slot] = math.log(1.0 - (H - 1) * lvl)
            if self._watch_free:
                # the extra filter: wheel j free-spinning (gamma pinned at 0, fast offset)
                F = self._F
                self._free_test = True
                self._free_cusum = 0.0
                self._free_count = 0
                self._sel[F] = 0.0
                self._sel[F, j] = 1.0
                self._in["Sel"][F] = self._sel[F]
                self._in["G"][F] = 1.0
                self._in["G"][F, j] = 0.0
                self._in["O"][F] = 0.0
                self._in["qth"][F] = (0.0, self._free_q)
                self._has_theta[F] = True
        else:
            # the first wheel's model stays at its estimate of this moment
            self._phase = 2
            j0 = self._first_wheel - 1
            self._first_hat = (float(gamma[j0]), float(offset[j0]))
            self._free_test = False

    def _test_free(self) -> None:
        """Decide whether the decided wheel spins freely (CUSUM against the decided filter)."""
        if self._free_cusum >= self.decision_log_odds:
            self._free_count += 1
        else:
            self._free_count = 0
        if self._free_count < self.settings.confirm_samples:
            return
        # the decided filter takes the free-spinning model over
        ref, F = self._ref, self._F
        X, P = self._in["X"], self._P
        X[ref] = X[F]
        P[ref] = P[F]
        self._in["qth"][ref] = (0.0, self._free_q)
        self._labels[ref] = f"wheel {ref} free-spinning"
        self._free = True
        self._free_test = False

    def _classify(self, slot: int) -> tuple[float, float, str]:
        """Estimated ``(gamma, offset)`` of a hypothesis' wheel, constrained, snapped, named.

        ``gamma`` is projected onto [0, 1], and onto 0 while it cannot be told from a wheel that
        no longer drives (below ``gamma_snap`` within ``snap_sigmas`` standard deviations: a
        controller must not count on a wheel that may be dead). The offset is moved to its
        conditional mean given that ``gamma`` (the projection of the Gaussian estimate onto the
        constraint): when the wheel speed has been nearly constant only ``gamma * omega + offset``
        is known, and this keeps that sum right. It is then snapped to 0 the same way.
        """
        s = self.settings
        if not self._estimating:
            return 0.0, 0.0, "locked"
        x = self._in["X"][slot]
        P = self._P[slot]
        g, o = float(x[3]), float(x[4])
        pgg, pog, poo = float(P[3, 3]), float(P[4, 3]), float(P[4, 4])
        k = s.snap_sigmas
        gc = min(max(g, 0.0), 1.0)
        if gc - k * math.sqrt(max(pgg, 0.0)) < s.gamma_snap:
            gc = 0.0
        if pgg > 0 and gc != g:
            o += pog / pgg * (gc - g)
            poo = max(poo - pog**2 / pgg, 0.0)
        vmax = self.params.max_wheel_speed
        oc = min(max(o, -vmax), vmax)
        if abs(oc) - k * math.sqrt(poo) < s.offset_snap:
            oc = 0.0
        if self._free and slot == self._first_wheel:
            kind = "free"
        elif gc == 0.0:
            kind = "locked" if oc == 0.0 else "stuck"
        else:
            kind = "partial"
        return gc, oc, kind

    def _refresh_estimates(self) -> None:
        if self._phase == 0:
            return
        gamma = np.ones(self.n)
        offset = np.zeros(self.n)
        j = self._first_wheel
        if self._phase == 1:
            g, o, kind = self._classify(j)
        else:
            gamma[j - 1], offset[j - 1] = self._first_hat
            j = self._ref
            g, o, kind = self._classify(j)
        gamma[j - 1], offset[j - 1] = g, o
        self._gamma_hat, self._offset_hat, self._kind = gamma, offset, kind

    def _status_now(self, blind: NDArray[np.bool_]) -> str:
        if self._phase >= 2:
            return "uncontrollable"
        if self._phase == 1:
            return "fault"
        if blind.any() or self._lp[0] < -math.log(2.0):
            return "undetermined"
        return "healthy"

    def _make_output(
        self,
        *,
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
        X = self._in["X"]
        return DetectorOutput(
            t=self._t,
            x_hat=X[self._ref, :3].copy(),
            probabilities=np.exp(self._lp),
            hypotheses=tuple(self._labels),
            status=self._status,
            decision=self._decisions[-1] if self._decisions else None,
            gamma_hat=self._gamma_hat.copy(),
            offset_hat=self._offset_hat.copy(),
            decided_mode=self._ref,
            new_decision=new,
            updated=updated,
            log_likelihoods=ll,
            nis=nis,
            separation=sep,
            locked_separation=lsep,
            innovations=E,
            innovation_cov=S,
            frozen=frozen,
            kind=self._kind,
        )

    # ------------------------------------------------------------------ analysis
    def filter_state(self, slot: int) -> tuple[FloatArray, FloatArray]:
        """State ``[x, y, phi, gamma, offset]`` (5,) and covariance (5, 5) of one hypothesis."""
        if not 0 <= slot < self.H:
            raise ValueError(f"slot must be in 0..{self.H - 1}, got {slot}")
        P = self._in["P"].reshape(self._B, NX, NX)[slot]
        return self._in["X"][slot].copy(), P.T.copy()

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

        Returns None when it is never reached in the recorded run (or no history is kept).
        """
        if isinstance(true_mode, bool) or not 1 <= int(true_mode) <= self.n:
            raise ValueError(f"true_mode must be a wheel in 1..{self.n}, got {true_mode}")
        if not math.isfinite(onset_time_s) or onset_time_s < 0:
            raise ValueError(f"onset_time_s must be a finite time >= 0 s, got {onset_time_s}")
        if self._history is None:
            return None
        return information_bound(
            self.params, self.dt, self._R, self._history.view(), int(true_mode),
            float(onset_time_s), self.decision_log_odds, self.isolation_log_odds, gamma=gamma,
            offset=offset, wheel_std=self.wheel_std,
            process_noise_floor=self.settings.process_noise_floor,
        )
