"""Motor-lag identification: which first-order lag the motors have, learned from the pose.

Design
------
**Why.** Every real motor lags its command. Not knowing the lag, the bank allows for the
slowest one expected (:class:`omnifault.estimation.robust.CommandChangeNoise`: up to 150 ms,
``command_change_noise`` 0.75), and that allowance swamps the few steps after every command
change: 0.73 of a change's size on the first step at 150 ms and 10 Hz. Probing (and any
steering) changes commands, so the evidence of a fault comes from the steady stretches between
them only, and a wheel at half its command (partial) gives a quarter of a locked wheel's
evidence there: it took 8 s of probing to name one (issue 16's blind starts). A lag known to
within a few hundredths of a second leaves an error a seventh of that size.

**How.** A second, small bank (:func:`omnifault.estimation._functions.lag_bank_function`, one
compiled step): for every hypothesis of the bank (healthy or decided, each wheel failed with
its own estimated ``gamma`` and offset) one filter per lag ``tau`` of ``motor_lag_grid_s``,
whose wheel speeds are the command through a first-order lag (the step's mean speed
``omega + (s - omega) (tau / dt) (1 - exp(-dt / tau))``, ``s`` the modelled speed; the
kinematic plant's motor model, :mod:`omnifault.sim.motors`) with the small residual allowance
``lag_residual_noise``, and one *unknown* model: the command as it is with the full allowance
(the bank without identification). Their log-likelihoods add up at every used sample, each
sample's moving a model by at most ``max_sample_evidence`` times ``lag_select_log_odds`` below
the best of its row (no glitch decides); within a row no model falls more than
``lag_memory_log_odds`` below the best (a changed motor is learned again), nor a row below the
best row. The best row's best lag is *in force* once that row's lag models together lead its
unknown model by ``lag_select_log_odds`` (a lag between two grid points is explained nearly as
well by both; the residual allowance covers half a grid step).

**A failed wheel does not hide the lag.** Identified on the healthy model alone, a wheel at
half its command from the first step (a blind start) is best explained by the full allowance,
and the lag is never learned; the row of that wheel's hypothesis, which fits its ``gamma``,
explains the motion with the right lag.

**Where it is used** (``lag_allowance``). For the steps of a probe (``probing=True`` in
:meth:`omnifault.estimation.detector.FaultDetector.step`: a mission's probing spell, the
self-test), or at every step with ``always``, every hypothesis is stepped with the command
through the lag in force and its residual allowance, as long as the lag explains the sample
(the best row's likelihood within a nat of the unknown model's): a transient no first-order lag
follows (an acceleration limit, a bump) is judged with the full allowance. Outside probes the
full allowance stays (``probing``, the default): the passive decisions stay those measured over
the full robustness grid (``benchmarks/robustness.py``); ``always`` is measured on the quick
grid only (below). Before the "explains" test an earlier cut with ``always`` decided one of the
nine one-period skids of ``tests/test_robust_detector.py`` (the final one none).

Measured
--------
``python benchmarks/active_diagnosis.py --profiles default --probe-plants
nominal,calibration,lag --probe-variants default --seeds 0 --blind-seeds 0 --healthy-seeds 0
--other-seeds 0 --skip-cost`` (and ``--probe-plants mujoco --probe-runs 207``): 207 blind
starts per plant (each wheel locked, stuck or partial at t = 0 on the leg that does not turn
it), the corner wave probing. A partial wheel (half its command) is named in 1.9-2.1 s
(median; p95 2.7-5.5 s) on the kinematic plant, with radius errors, with 80-150 ms of motor
lag and on MuJoCo, against 6.2-8.0 s with the allowance alone; locked and stuck wheels in
1.0-1.1 s (1.1-1.3 s before), 138/138 within 1.5 s on every plant; no false alarm. The lag
found on the lag plant is within a grid step of the plant's (``tests/test_motor_lag.py``).
``python benchmarks/robustness_quick.py --hours 3 --faults 8 --jams 4 --workers 1`` (probing
on, the off-model cells): 0 false alarms in 3.1 fault-free hours, isolation 1.00, kind 0.99,
delay median 0.44 s, p95 1.51 s (0.45 / 1.55 s before: only probing steps changed). With
``lag_allowance: always`` (``--estimator '{"lag_allowance": "always"}'``): 0 false alarms,
kind 0.99, 0.44 / 1.45 s, jams given back 29/38.
On four wheels the identification is off by default: with it, partial wheels named during a
spell were later taken for free-spinning ones (right kind 163/204 on ``omni4-x``,
``benchmarks/active_diagnosis.py --preset omni4-x --profiles lag-on``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation._functions import NX, lag_bank_function, mixes
from omnifault.estimation.settings import DetectorSettings
from omnifault.model import RobotParams

FloatArray = NDArray[np.float64]

#: a lag in force judges a sample only if it explains it within this of the allowance [nats]
_EXPLAIN_NATS = 1.0


def lag_factors(tau: float, dt: float) -> tuple[float, float]:
    """``(a, f)`` of a first-order lag ``tau`` [s] over a step ``dt`` [s]: the speed ``s``
    moves to ``omega + (s - omega) a`` and the step's mean speed is ``omega + (s - omega) f``.

    >>> a, f = lag_factors(0.15, 0.1)
    >>> round(a, 3), round(f, 3)
    (0.513, 0.73)
    >>> lag_factors(0.0, 0.1)
    (0.0, 0.0)
    """
    if tau <= 0:
        return 0.0, 0.0
    a = math.exp(-dt / tau)
    return a, tau / dt * (1.0 - a)


class MotorLag:
    """The lag models under every hypothesis, their scores and the lag in force.

    Parameters
    ----------
    params : RobotParams
        Geometry.
    dt : float
        Sample time [s].
    settings : DetectorSettings
        ``identify_motor_lag``, ``motor_lag_grid_s``, ``lag_residual_noise``,
        ``lag_select_log_odds``, ``lag_memory_log_odds``, ``command_change_noise``,
        ``speed_error_rel``, ``process_noise_floor``, ``max_sample_evidence``.
    pose_std : (3,) array
        Pose noise [m, m, rad].
    wheel_std : float
        Wheel-speed noise [rad/s].
    hypotheses : int
        Rows: the bank's hypotheses (healthy or decided, one failed wheel each).

    Attributes
    ----------
    taus : (L,) array
        Lag of each model [s]; the last model (the unknown one) has none.
    scores : (hypotheses, L) array
        Log-likelihood of each (hypothesis, lag model) against the best [nats] (<= 0).
    row : int
        The hypothesis whose lag models fit best.
    selected : int
        Index of the model in force.
    learned_steps : int
        Samples the scores learned from.
    """

    def __init__(
        self,
        params: RobotParams,
        dt: float,
        settings: DetectorSettings,
        pose_std: FloatArray,
        wheel_std: float,
        hypotheses: int,
    ) -> None:
        s = settings
        n = params.n_wheels
        on = s.identify_motor_lag if s.identify_motor_lag is not None else not mixes(n)
        self.enabled = on and s.command_change_noise > 0
        grid = list(s.motor_lag_grid_s) if self.enabled else []
        self.taus = np.array(grid + [0.0])
        self.unknown = len(grid)
        L = len(self.taus)
        self.rows = hypotheses
        self.n = n
        self._c = np.array([s.lag_residual_noise] * len(grid) + [s.command_change_noise])
        self._select = s.lag_select_log_odds
        self._measured = False
        self._w = np.zeros(n)
        b = lag_bank_function(params, hypotheses, L).bind() if self.enabled else None
        self._evaluate = None if b is None else b.evaluate
        if b is None:
            self.scores = np.zeros((hypotheses, L))
        else:
            inp, out = b.inp, b.out
            # (hypotheses, L, ...) views of the per-filter blocks: filter h * L + l
            self._X = inp["X"].reshape(hypotheses, L, NX)
            self._P = inp["P"].reshape(hypotheses, L, NX * NX)
            self._model = {k: inp[k] for k in ("G", "O", "Sel", "qth", "Mix") if k in inp}
            self._s, self._win, self._d = inp["s"], inp["w"][0], inp["d"][0]
            self._a_in, self._f_in = inp["a"][0], inp["f"][0]
            inp["c2"][0] = self._c**2
            inp["base"][0] = wheel_std**2
            inp["rel2"][0] = s.speed_error_rel**2
            inp["cap"][0] = s.max_sample_evidence * s.lag_select_log_odds
            inp["mem"][0] = s.lag_memory_log_odds
            inp["qfloor"][0] = s.process_noise_floor**2
            inp["r2"][0] = np.asarray(pose_std) ** 2
            self._z = inp["z"][0]
            self._kcal, self._bcal, self._Pcal = inp["kcal"][0], inp["bcal"][0], inp["Pcal"][0]
            self._dt_in = inp["dt"]
            #: (hypotheses, L) scores, a view of the compiled step's input
            self.scores = inp["S"]
            self._Xp = out["Xp"].reshape(hypotheses, L, NX)
            self._Pp = out["Pp"].reshape(hypotheses, L, NX * NX)
            self._Xu = out["Xu"].reshape(hypotheses, L, NX)
            self._Pu = out["Pu"].reshape(hypotheses, L, NX * NX)
            self._LL = out["LL"][:, 0].reshape(hypotheses, L)
            self._mean, self._snext, self._Snew = out["mean"], out["snext"], out["Snew"]
            self._top = out["top"][0]
        self.set_sample_time(dt)
        self.reset()

    def set_sample_time(self, dt: float) -> None:
        """The lag factors of every model over ``dt`` seconds."""
        if self._evaluate is None:
            return
        for i, t in enumerate(self.taus):
            self._a_in[i], self._f_in[i] = lag_factors(float(t), dt)
        self._dt_in[0] = dt

    def reset(self) -> None:
        """Motors at rest, no model learned (the filters start with :meth:`sync`)."""
        self.scores[:] = 0.0
        self.row = 0
        self.selected = self.unknown
        self.learned_steps = 0
        self._measured = False
        if self._evaluate is not None:
            self._s[:] = 0.0

    def sync(self, bank: dict[str, FloatArray | None]) -> None:
        """Every lag model of a hypothesis starts from that hypothesis' filter (state and
        covariance of :meth:`omnifault.estimation.bank.FilterBank.hypothesis_models`): after a
        reset, a re-localisation, a decision or a recovery."""
        if self._evaluate is None:
            return
        X, P = bank["X"], bank["P"]
        assert X is not None and P is not None
        self._X[:] = X[:, None, :]
        self._P[:] = P.reshape(self.rows, 1, NX * NX)

    def rebase(self) -> None:
        """The bank's hypotheses changed (a decision, a recovery): every row takes the lag
        scores of the row that fitted best, and the rows start level."""
        best = self.scores[self.row] - self.scores[self.row].max()
        self.scores[:] = best

    @property
    def tau(self) -> float | None:
        """Lag [s] of the model in force; None while the unknown model is."""
        return None if self.selected == self.unknown else float(self.taus[self.selected])

    @property
    def noise(self) -> float:
        """``command_change_noise`` of the model in force."""
        return float(self._c[self.selected])

    def evaluate(
        self,
        w: FloatArray,
        z: FloatArray | None,
        change: FloatArray,
        bank: dict[str, FloatArray | None],
        calibration: tuple[FloatArray, float, FloatArray],
    ) -> None:
        """Step every model for the command ``w`` (n,) and the pose ``z`` (None: prediction
        only), kept until :meth:`commit`: ``change`` (n,) the decayed sum of past command
        changes (the allowance's ``d``), ``bank`` the hypotheses' models
        (:meth:`omnifault.estimation.bank.FilterBank.hypothesis_models`), the ``calibration``
        in force ``(scale, yaw_scale, cov)``."""
        self._measured = z is not None
        self._w = w
        if self._evaluate is None:
            return
        self._win[:] = w
        self._d[:] = change
        for key, view in self._model.items():
            view[:] = bank[key]  # type: ignore[index]
        k, b, cov = calibration
        self._kcal[:] = k
        self._bcal[0] = b
        self._Pcal[:] = cov.ravel(order="F")
        self._z[:] = 0.0 if z is None else z
        self._evaluate()

    @property
    def lagged(self) -> FloatArray:
        """Wheel speeds (n,) the model in force expects over the step of :meth:`evaluate`:
        the step's mean through its lag (the command itself while none is in force)."""
        if self._evaluate is None or self.selected == self.unknown:
            return self._w
        return self._mean[self.selected].copy()

    def explains(self) -> bool:
        """A lag is in force and explains the sample of :meth:`evaluate` about as well as the
        allowance does (the best row's likelihood within ``_EXPLAIN_NATS``): a transient that
        no first-order lag follows (an acceleration limit, a bump) is judged with the
        allowance."""
        if self.selected == self.unknown:
            return False
        if not self._measured:
            return True
        ll = self._LL
        return bool(ll[:, self.selected].max() >= ll[:, self.unknown].max() - _EXPLAIN_NATS)

    def commit(self, used: bool) -> None:
        """End the step of :meth:`evaluate`: the motors' modelled speeds move on, the filters
        take their update (their prediction when the sample was missing or rejected as an
        outlier), and the scores learn from a used sample."""
        if self._evaluate is None:
            return
        self._s[:] = self._snext
        if not (used and self._measured):
            self._X[:], self._P[:] = self._Xp, self._Pp
            return
        self._X[:], self._P[:] = self._Xu, self._Pu
        sc = self.scores
        sc[:] = self._Snew
        self.learned_steps += 1
        # the best row's lag models together against its unknown one (its best is at 0); in
        # force, the best of them (its neighbours on the grid explain nearly as well, and the
        # residual allowance covers half a grid step)
        best = self.row = int(self._top.argmax())
        lags = sc[best, : self.unknown]
        if lags.size == 0:
            return
        lead = math.log(float(np.exp(lags).sum())) - float(sc[best, self.unknown])
        self.selected = int(lags.argmax()) if lead >= self._select else self.unknown
