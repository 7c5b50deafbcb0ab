"""The bank of EKFs on the buffers of one compiled step, and the changes of its filters' models.

Slots ``0..H-1`` of the bank are the hypotheses (``healthy``, then ``wheel j failed``); when the
free-spinning test is on, slot ``H`` is one more filter for it (:mod:`.free_wheel`), and when
recovery is allowed the last slot is the latched filter (:mod:`.recovery`). One call of
:func:`omnifault.estimation._functions.bank_function` predicts and updates every filter and
computes the separations; :class:`FilterBank` owns its buffers and every write to them.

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

**Restart of the dormant filters** (:meth:`FilterBank.restart`). A hypothesis resting at the
floor (with the Markov prior: within ``restart_log_odds`` of its level) is restarted every sample
from the decided filter's pose, and its fault parameters from their prior: the CUSUM restart for
the states. Without it the filters of hypotheses that are false drift away from the robot (their
model keeps predicting a stopped wheel), and when the fault does occur they need many samples to
come back: another lock-in. A restarted filter predicts, after onset, exactly what the faulty
robot does, so the evidence grows with the squared accumulated deviation of the decided filter.
(A dormant hypothesis that is not restarted also lets its fault parameters settle on
healthy-like values, from which it reacts slowly to a real fault: this is why the Markov prior
restarts within 3 nats of its level.)

**Model error.** ``speed_error_rel`` adds process noise proportional to the commanded wheel
speeds, for what neither the calibration (:mod:`.calibration`, which absorbs constant radius
errors) nor the command-change noise (:mod:`.robust`, motor lag) covers: random slip, roller
effects. Without the calibration 5 % was needed to keep 1-3 % scale errors quiet; with it 2 %
is enough (``benchmarks/fdi.py --quick``: locked-wheel delay median 0.255 s against 0.279 s at
5 %, partial 0.337 s against 0.427 s; no false alarm in the mismatch sweep even at 0).

**After the first fault** (:meth:`FilterBank.rebase`, :meth:`FilterBank.follow_first`) the
filter of every other wheel ``h`` models wheels ``j`` and ``h`` failed, wheel ``j`` at the
decided filter's current estimate, and the nominal models of the separation follow.

**More than three wheels.** A failed wheel's speed ``g omega + o`` then does not fix the twist by
itself: the other wheels disagree with it, and a locked wheel's contact cannot slip along its
drive direction while the working wheels share the mismatch (the rolling constraint). Every
filter of such a base carries the wheel mix of its own model (:func:`omnifault.model.wheel_mix`,
the input ``Mix``): its failed wheels held at their speeds, a free-spinning one left out. Three
wheels need none (one failed wheel and two working ones are a square system).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation._functions import NX, bank_function, mixes
from omnifault.estimation.settings import DetectorSettings
from omnifault.model import RobotParams, wheel_mix

FloatArray = NDArray[np.float64]

#: The pair filters' kinds (more than three wheels), each for every wheel but the first decided
#: one: the first wheel free-spinning with the pair's wheel free-spinning too, or held. (A third
#: kind, the first wheel held and the pair's wheel free-spinning, was measured worse in
#: ``benchmarks/four_wheels.py``: two locked wheels read as a locked and a free one, the robot
#: driven on; double-controllable success 90.3 / 88.9 % against 90.3 / 95.8 % without it, before
#: the four-wheel recovery gate of the detector.)
PAIR_KINDS: tuple[str, ...] = ("free", "held")


class BankStep(NamedTuple):
    """Per-filter results of one bank step: views of one fresh copy of the output buffer.

    ``ll``, ``sep`` and ``nis`` cover every filter of the bank (the hypotheses and the
    free-spinning filter), the others the ``H`` hypotheses only.
    """

    ll: FloatArray  #: (B,) innovation log-likelihoods
    sep: FloatArray  #: (B,) separation from the decided filter [nats]
    lsep: FloatArray  #: (H,) its mean part [nats]
    nis: FloatArray  #: (B,) normalised innovations squared
    E: FloatArray  #: (H, 3) innovations
    S: FloatArray  #: (H, 3, 3) innovation covariances


class FilterBank:
    """The bank's filters: states, covariances and models in the buffers of the compiled step.

    Parameters
    ----------
    params : RobotParams
        Geometry.
    dt : float
        Sample time [s].
    settings : DetectorSettings
        Noise, prior and random-walk settings.
    pose_std : (3,) array
        Pose measurement noise [m, m, rad].
    wheel_std : float
        Wheel-speed noise [rad/s].

    Attributes
    ----------
    X : (B, 5) array
        States ``[x, y, phi, g, o]`` of the filters (a view of the input buffer).
    P : (B, 5, 5) array
        Their covariances (column-major storage: each is the transpose, and symmetric).
    free_slot : int or None
        Slot of the free-spinning filter (None: not watched).
    latched_slot : int or None
        Slot of the latched filter: the decided fault with fixed vectors, against which the
        healthy model's recovery is tested (None: recovery off).
    """

    def __init__(
        self,
        params: RobotParams,
        dt: float,
        settings: DetectorSettings,
        pose_std: FloatArray,
        wheel_std: float,
    ) -> None:
        s = settings
        n = params.n_wheels
        H = n + 1
        self.n, self.H = n, H
        self.free_slot: int | None = H if (s.watch_free_wheel and s.estimate_offset) else None
        B = H + 1 if self.free_slot is not None else H
        # the filters that follow the first decided wheel's estimate (all but the latched one)
        self._followers = slice(1, B)
        self.latched_slot: int | None = B if s.allow_recovery else None
        B = B + 1 if self.latched_slot is not None else B
        # more than three wheels: after a first decision, two filters per other wheel model the
        # first one free-spinning with that wheel free-spinning too ("free") or held ("held"):
        # a free wheel of four drives nothing the others do not, and shows only with a second
        # failure
        self.pair_slots: list[int] = (
            list(range(B, B + len(PAIR_KINDS) * (n - 1)))
            if mixes(n) and self.free_slot is not None else []
        )  # fmt: skip
        #: kind of each pair filter (:data:`PAIR_KINDS`)
        self.pair_kinds: list[str] = (
            [k for k in PAIR_KINDS for _ in range(n - 1)] if self.pair_slots else []
        )
        B = self.B = B + len(self.pair_slots)
        m = n - 1  # pair filters of one wheel: the same index in each kind's block
        self._siblings: dict[int, list[int]] = {
            k: [self.pair_slots[f * m + i % m] for f in range(len(PAIR_KINDS)) if f != i // m]
            for i, k in enumerate(self.pair_slots)
        }
        self._theta_var = np.array(
            [s.gamma_prior_std**2 if s.estimate_gamma else 0.0,
             s.offset_prior_std**2 if s.estimate_offset else 0.0]
        )
        self._theta_q = np.array(
            [s.gamma_walk_std**2 * dt if s.estimate_gamma else 0.0,
             s.offset_walk_std**2 * dt if s.estimate_offset else 0.0]
        )
        self._free_q = s.free_walk_std**2 * dt
        # restart covariances: a hypothesis' parameters from their prior, the free-spinning
        # filter's gamma pinned at 0 and its offset from the offset prior
        self._P_restart = np.zeros((H, NX, NX))
        self._P_restart[1:, 3:, 3:] = np.diag(self._theta_var)
        self._P0_free = np.zeros((NX, NX))
        self._P0_free[4, 4] = s.offset_prior_std**2
        self._runs: dict[tuple[int, ...], list[slice]] = {}
        compiled = bank_function(params, B)
        b = compiled.bind()
        self.evaluate = b.evaluate
        inp = b.inp
        self.params = params
        self._Mix = inp["Mix"] if mixes(n) else None
        self._models: list[tuple[tuple[int, ...], tuple[int, ...]]] = [((), ())] * B
        self._first: int | None = None  # first decided wheel (1-based) while re-based
        self._first_free = False
        # second wheel decided through a pair filter (with the first free-spinning) and its kind
        self._second: tuple[int, str] | None = None
        self.X = inp["X"]
        self.P = inp["P"].reshape(B, NX, NX)
        self._G, self._O, self._Sel, self._qth = inp["G"], inp["O"], inp["Sel"], inp["qth"]
        self._ref, self._omega, self._z = inp["ref"][0], inp["omega"][0], inp["z"][0]
        # nominal fault vectors of each filter for the separation: its parameters at the prior
        self._Gnom, self._Onom = inp["Gnom"], inp["Onom"]
        inp["qw"][0] = wheel_std**2
        inp["rel"][0] = s.speed_error_rel
        inp["qfloor"][0] = s.process_noise_floor**2
        inp["dt"][0] = dt
        self._dt_in, self.dt = inp["dt"], float(dt)
        inp["r2"][0] = np.asarray(pose_std) ** 2
        inp["thvar"][0] = self._theta_var
        self._qw = inp["qw"][0]
        self._kcal, self._bcal, self._Pcal = inp["kcal"][0], inp["bcal"][0], inp["Pcal"][0]
        self.set_calibration(np.ones(n), 1.0, np.zeros((n + 1, n + 1)))
        # X and P lead the input; (Xp, Pp) and (Xu, Pu) are consecutive in the output
        ilay, olay = compiled.inp_layout, compiled.out_layout
        self._state = b.ibuf[ilay.span("X", "P")]
        self._predicted = b.obuf[olay.span("Xp", "Pp")]
        self._updated = b.obuf[olay.span("Xu", "Pu")]
        self._results = b.obuf[olay.span("E", "LSEP")]
        base = olay.slots["E"][0]
        at = {k: olay.slots[k][0] - base for k in ("E", "S", "NIS", "LL", "SEP", "LSEP")}
        self._cut = (
            slice(at["LL"], at["LL"] + B),
            slice(at["SEP"], at["SEP"] + B),
            slice(at["LSEP"], at["LSEP"] + H),
            slice(at["NIS"], at["NIS"] + B),
            slice(at["E"], at["E"] + 3 * H),
            slice(at["S"], at["S"] + 9 * H),
        )

    def set_sample_time(self, dt: float) -> None:
        """Predict over ``dt`` seconds from now on (the random walks' variances scale with it)."""
        if dt == self.dt:
            return
        ratio = dt / self.dt
        self._theta_q *= ratio
        self._free_q *= ratio
        self._qth *= ratio
        self._dt_in[0] = dt
        self.dt = float(dt)

    def reset(self, q: FloatArray, Pq: FloatArray) -> None:
        """Every filter at pose ``q`` (3,) with pose covariance ``Pq`` (3, 3), parameters at
        their prior, every hypothesis' own model; the healthy filter decided."""
        H = self.H
        self._initial_models()
        X, P = self.X, self.P
        X[:, :3] = q
        X[:, 3:] = 0.0
        P[:] = 0.0
        P[:, :3, :3] = Pq
        P[1:H, 3:, 3:] = np.diag(self._theta_var)

    def restore(self) -> None:
        """Back to every hypothesis' own model with the healthy filter decided (a withdrawn
        decision); the healthy filter keeps its state, the others restart from it."""
        self._initial_models()
        X, P, H = self.X, self.P, self.H
        X[1:, :3] = X[0, :3]
        X[1:, 3:] = 0.0
        P[1:H] = self._P_restart[1:H]
        P[1:, :3, :3] = P[0, :3, :3]

    def _initial_models(self) -> None:
        H = self.H
        self._G[:] = 1.0
        self._O[:] = 0.0
        self._Sel[:] = 0.0
        self._Gnom[:] = 1.0
        self._Onom[:] = 0.0
        for j in range(1, H):
            self._Sel[j, j - 1] = 1.0
            self._Gnom[j, j - 1] = 0.0
        self._qth[:] = 0.0
        self._qth[1:H] = self._theta_q
        self._first, self._first_free, self._second = None, False, None
        self._set_models()
        self.decide(0)

    def model(self, slot: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """``(held, free)`` wheels (1-based) of filter ``slot``'s failed-wheel model."""
        return self._models[slot]

    def mix(self, slot: int) -> FloatArray | None:
        """The wheel mix of filter ``slot`` (None: three wheels, or no failed wheel)."""
        if self._Mix is None:
            return None
        held, free = self._models[slot]
        return wheel_mix(self.params, held, free)

    def _set_models(self, latched: tuple[tuple[int, ...], tuple[int, ...]] | None = None) -> None:
        """Every filter's failed-wheel model from the phase (:class:`FilterBank` notes); the
        latched filter's is given (or kept)."""
        H, j = self.H, self._first
        models: list[tuple[tuple[int, ...], tuple[int, ...]]] = [((), ())]
        for h in range(1, H):
            if j is None or h == j:
                models.append(((), (h,)) if h == j and self._first_free else ((h,), ()))
            elif self._first_free:
                models.append(((h,), (j,)))
            else:
                models.append((tuple(sorted((j, h))), ()))
        if self.free_slot is not None:
            models.append(((), (j,)) if j is not None else ((), ()))
        if self.latched_slot is not None:
            models.append(latched if latched is not None else self._models[self.latched_slot])
        for h, kind in zip(self.pair_wheels(), self.pair_kinds, strict=True):
            models.append(_pair_model(j, h, kind) if j is not None else ((), ()))
        if j is not None and self._second is not None:
            models[self._second[0]] = _pair_model(j, *self._second)
        self._write_models(models)

    def pair_wheels(self) -> list[int]:
        """The second wheel (1-based) of each pair filter, in the order of :attr:`pair_slots`
        (placeholders while no decision is in force)."""
        j = self._first or 0
        others = [h for h in range(1, self.n + 1) if h != j][: self.n - 1]
        return (others * len(PAIR_KINDS))[: len(self.pair_slots)]

    def pair_siblings(self, pair_slot: int) -> list[int]:
        """The other pair filters of the same wheel (the other kinds)."""
        return self._siblings[pair_slot]

    def _write_models(self, models: list[tuple[tuple[int, ...], tuple[int, ...]]]) -> None:
        Mix = self._Mix
        for slot, key in enumerate(models):
            if Mix is not None and (key != self._models[slot] or not Mix[slot].any()):
                P = wheel_mix(self.params, *key)
                Mix[slot] = (np.eye(self.n) if P is None else P).ravel(order="F")
        self._models = models

    def set_calibration(self, scale: FloatArray, yaw_scale: float, cov: FloatArray) -> None:
        """The calibration every filter takes as known: wheel scales (n,), yaw scale, and
        their covariance (n+1, n+1) as process noise (:mod:`.calibration`)."""
        self._kcal[:] = scale
        self._bcal[0] = yaw_scale
        self._Pcal[:] = cov.ravel()

    def set_wheel_variance(self, var: FloatArray) -> None:
        """Wheel-speed noise variances [rad^2/s^2] (n,) of this step (before the relative
        model error)."""
        self._qw[:] = var

    def reject(self) -> None:
        """Undo the update of the last :meth:`step`: every filter keeps its prediction."""
        self._state[:] = self._predicted

    def relocalise(self, z: FloatArray, Pq: FloatArray) -> None:
        """Every filter's pose at ``z`` with covariance ``Pq``; fault parameters kept."""
        X, P = self.X, self.P
        X[:, :3] = z
        P[:, :3, :] = 0.0
        P[:, :, :3] = 0.0
        P[:, :3, :3] = Pq

    def restart(self, slots: list[int], ref: int) -> None:
        """Restart the hypotheses ``slots`` (ascending) from filter ``ref``'s pose and pose
        covariance, their fault parameters from the prior (the CUSUM restart of the states)."""
        X, P, P0 = self.X, self.P, self._P_restart
        key = tuple(slots)
        runs = self._runs.get(key)
        if runs is None:
            runs = self._runs[key] = _consecutive_runs(slots)
        for run in runs:
            # basic slices: a fancy index costs several times more at these sizes
            X[run, :3] = X[ref, :3]
            X[run, 3:] = 0.0
            P[run] = P0[run]
            P[run, :3, :3] = P[ref, :3, :3]

    def restart_free(self, ref: int, wheel_index: int, omega_j: float) -> None:
        """Restart the free-spinning filter at filter ``ref``'s pose and its speed of the wheel
        (0-based ``wheel_index``, commanded ``omega_j`` [rad/s])."""
        F = self.free_slot
        X, P = self.X, self.P
        X[F, :3] = X[ref, :3]
        X[F, 3] = 0.0
        X[F, 4] = X[ref, 3] * omega_j + X[ref, 4]
        P[F] = self._P0_free
        P[F, :3, :3] = P[ref, :3, :3]

    def restart_pairs(self, slots: list[int]) -> None:
        """Restart the pair filters ``slots`` at the pose and pose covariance of their wheel's
        second-fault filter (both wheels held: the pair's closest model, and a filter that has
        followed the motion since before the second failure); a held second wheel's parameters
        from their prior (a free one has none)."""
        X, P = self.X, self.P
        wheels = self.pair_wheels()
        for k in slots:
            ref = wheels[self.pair_slots.index(k)]
            X[k, :3] = X[ref, :3]
            X[k, 3:] = 0.0
            P[k] = 0.0
            if self.pair_kinds[self.pair_slots.index(k)] == "held":
                P[k, 3:, 3:] = np.diag(self._theta_var)
            P[k, :3, :3] = P[ref, :3, :3]

    def _start_pairs(self) -> None:
        """The pair filters' parameters after a first decision: a held second wheel is estimated
        like a hypothesis (nominal model: locked), a free one has none."""
        for k, h, kind in zip(self.pair_slots, self.pair_wheels(), self.pair_kinds, strict=True):
            self._Sel[k] = 0.0
            self._G[k] = 1.0
            self._O[k] = 0.0
            self._qth[k] = 0.0
            if kind == "held":
                self._Sel[k, h - 1] = 1.0
                self._Gnom[k, h - 1] = 0.0
                self._qth[k] = self._theta_q

    def pair_of(self, pair_slot: int) -> tuple[int, str]:
        """Second wheel (1-based) and its kind (``free`` / ``held``) of a pair filter."""
        i = self.pair_slots.index(pair_slot)
        return self.pair_wheels()[i], self.pair_kinds[i]

    def pair_takes_over(self, pair_slot: int) -> int:
        """A pair filter won: the first decided wheel spins freely and the pair's wheel failed
        (free-spinning too, or held). That wheel's hypothesis filter takes the pair filter's
        state and model; returns that slot (the wheel, 1-based)."""
        h, kind = self.pair_of(pair_slot)
        self.X[h] = self.X[pair_slot]
        self.P[h] = self.P[pair_slot]
        self._qth[h] = self._qth[pair_slot]
        self._first_free, self._second = True, (h, kind)
        self._set_models()
        return h

    def follow_first(self, slot: int) -> None:
        """Second-fault filters (and their nominal models) take the first decided wheel at filter
        ``slot``'s current estimate."""
        j = slot - 1
        g, o = self.X[slot, 3], self.X[slot, 4]
        f = self._followers
        self._G[f, j] = g
        self._O[f, j] = o
        self._Gnom[f, j] = g
        self._Onom[f, j] = o

    def restart_latched(self, ref: int, gamma: FloatArray, offset: FloatArray) -> None:
        """Restart the latched filter at filter ``ref``'s pose with the fixed fault vectors
        ``gamma, offset`` (n,): the decided fault as it is classified now (:mod:`.recovery`)."""
        L = self.latched_slot
        X, P = self.X, self.P
        self._G[L] = gamma
        self._O[L] = offset
        self._Gnom[L] = gamma
        self._Onom[L] = offset
        if self._Mix is not None:
            free = (self._first,) if self._first_free and self._first is not None else ()
            held = tuple(
                i + 1 for i in range(self.n)
                if (gamma[i] != 1.0 or offset[i] != 0.0) and i + 1 not in free
            )  # fmt: skip
            self._set_models((held, free))
        X[L, :3] = X[ref, :3]
        X[L, 3:] = 0.0
        P[L] = 0.0
        P[L, :3, :3] = P[ref, :3, :3]

    def step(self, omega: FloatArray, z: FloatArray | None, ref: int) -> BankStep:
        """Predict every filter with the command ``omega`` (n,) [rad/s] and update it with the pose
        ``z`` (3,); ``None`` keeps the prediction. ``ref`` is the decided filter."""
        self._omega[:] = omega
        self._z[:] = z if z is not None else self.X[ref, :3]
        self.evaluate()
        self._state[:] = self._predicted if z is None else self._updated
        r = self._results.copy()
        H = self.H
        c = self._cut
        return BankStep(
            r[c[0]], r[c[1]], r[c[2]], r[c[3]], r[c[4]].reshape(H, 3), r[c[5]].reshape(H, 3, 3)
        )

    def decide(self, slot: int) -> None:
        """Filter ``slot`` is the decided one: the separations are taken from it."""
        self._ref[:] = 0.0
        self._ref[slot] = 1.0

    def rebase(self, slot: int) -> None:
        """Nominal models after the first decision (filter ``slot``): every other wheel locked in
        addition to that wheel at its estimate."""
        j = slot - 1
        Gnom, Onom = self._Gnom, self._Onom
        Gnom[:] = 1.0
        Onom[:] = 0.0
        for h in range(1, self.H):
            if h != slot:
                Gnom[h, h - 1] = 0.0
        f = self._followers
        Gnom[f, j] = self.X[slot, 3]
        Onom[f, j] = self.X[slot, 4]
        self._first, self._first_free = slot, False
        self._start_pairs()
        self._set_models()

    def start_free_filter(self, wheel_index: int) -> None:
        """The free-spinning filter models the wheel (0-based): ``g`` pinned at 0, fast offset."""
        F, j = self.free_slot, wheel_index
        self._Sel[F] = 0.0
        self._Sel[F, j] = 1.0
        self._G[F] = 1.0
        self._G[F, j] = 0.0
        self._O[F] = 0.0
        self._qth[F] = (0.0, self._free_q)

    def free_takes_over(self, ref: int) -> None:
        """The decided filter ``ref`` takes the free-spinning filter's state and model over."""
        F = self.free_slot
        self.X[ref] = self.X[F]
        self.P[ref] = self.P[F]
        self._qth[ref] = (0.0, self._free_q)
        self._first_free = True
        self._set_models()

    def hypothesis_models(self) -> dict[str, FloatArray | None]:
        """The models of the hypotheses' filters (the first ``H``): ``G, O, Sel (H, n)``,
        ``qth (H, 2)``, ``Mix (H, n^2)`` (None on three wheels), their state ``X (H, 5)`` and
        covariance ``P (H, 5, 5)``."""
        H = self.H
        return {
            "G": self._G[:H], "O": self._O[:H], "Sel": self._Sel[:H], "qth": self._qth[:H],
            "Mix": None if self._Mix is None else self._Mix[:H], "X": self.X[:H],
            "P": self.P[:H],
        }

    def filter_state(self, slot: int) -> tuple[FloatArray, FloatArray]:
        """Copies of the state (5,) and covariance (5, 5) of filter ``slot``."""
        return self.X[slot].copy(), self.P[slot].T.copy()

    def pose(self, slot: int) -> FloatArray:
        """Pose (3,) of filter ``slot`` (a view)."""
        return self.X[slot, :3]


def _consecutive_runs(slots: list[int]) -> list[slice]:
    """Ascending ``slots`` as slices of consecutive slots: ``[0, 1, 3] -> [0:2, 3:4]``."""
    runs: list[slice] = []
    start = prev = slots[0]
    for h in slots[1:]:
        if h != prev + 1:
            runs.append(slice(start, prev + 1))
            start = h
        prev = h
    runs.append(slice(start, prev + 1))
    return runs


def _pair_model(j: int, h: int, kind: str) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(held, free)`` of a pair filter: wheel ``j`` free-spinning, ``h`` free or held."""
    return ((), tuple(sorted((j, h)))) if kind == "free" else ((h,), (j,))
