"""Mode probabilities in the log domain: which hypotheses are updated, and Bayes' rule with a floor
or a Markov switching prior.

Design
------
**Probabilities in the log domain** (eq. 25 as ``log p += log-likelihood``, normalised with
log-sum-exp). With ``probability_model = "floor"`` every probability is held at least at
``probability_floor`` ``eps`` (:func:`apply_floor`): the log-odds of a fault against the decided
mode then behave like a CUSUM statistic, restarted at ``log eps`` instead of sinking for ever, so
a fault after a long healthy run is found as fast as an early one (the plain product of the paper
locks in). ``"markov"`` uses a switching matrix instead (probability ``switch_probability`` of
leaving a mode per sample), which bounds the fault probabilities the same way. A hypothesis
resting at that level is *dormant* (:meth:`ModeProbabilities.dormant`): the bank restarts its
filter (:mod:`omnifault.estimation.bank`).

**Freeze** (:func:`freeze`). A hypothesis whose measurement prediction, freshly started from the
decided state with the current command, differs from the decided mode's by a per-sample KL
divergence below ``freeze_kl`` carries no information, only noise: its probability is frozen.
The divergence includes the spread of its parameter prior, so a wheel commanded ~0 that runs
away (stuck) can still be found while the others move. When the mean part alone is below
``freeze_kl`` for every hypothesis the robot is at rest: every probability is frozen (a stuck
wheel of a robot commanded to stand still is found once it is commanded to move). The status is
``undetermined`` whenever some wheel, were it locked, would not show now.

The hypotheses are few (one per wheel and healthy), so this module computes with Python floats
and lists: cheaper than NumPy calls on arrays of four.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation.settings import DetectorSettings

FloatArray = NDArray[np.float64]


def logsumexp(v: Sequence[float]) -> float:
    """``log(sum(exp(v)))`` without overflow; ``-inf`` when every entry is ``-inf``."""
    m = max(v)
    if m == -math.inf:
        return m
    return m + math.log(sum([math.exp(x - m) for x in v]))


def apply_floor(logp: list[float], log_eps: float) -> list[float]:
    """Hold normalised log-probabilities at least at ``log_eps``, keeping their sum 1.

    The entries above the floor keep their ratios; ``logp`` is returned itself when no entry
    is below the floor.
    """
    if log_eps == -math.inf or min(logp) >= log_eps:
        return logp
    out = logp
    low = [x < log_eps for x in out]
    eps = math.exp(log_eps)
    for _ in range(len(out)):
        rest = [x for x, lo in zip(out, low, strict=True) if not lo]
        shift = math.log(1.0 - eps * low.count(True)) - logsumexp(rest)
        out = [log_eps if lo else x + shift for x, lo in zip(out, low, strict=True)]
        # the entries on the floor are log_eps itself: below it are only newly low ones
        if min(out) >= log_eps:
            break
        low = [lo or x < log_eps for x, lo in zip(out, low, strict=True)]
    return out


def freeze(
    separation: Sequence[float], locked_separation: Sequence[float], ref: int, freeze_kl: float
) -> tuple[list[bool], list[bool]]:
    """``(blind, frozen)`` per hypothesis from the separations [nats] of one step.

    ``blind``: a wheel locked at the prior mean would not show now (locked separation below
    ``freeze_kl``). ``frozen``: the probability is not updated - every hypothesis when all are
    blind (the robot is at rest), else those whose separation is below ``freeze_kl``. The
    decided hypothesis ``ref`` is neither.
    """
    blind = [x < freeze_kl for x in locked_separation]
    blind[ref] = False
    if blind.count(True) == len(blind) - 1:
        frozen = [True] * len(blind)
    else:
        frozen = [x < freeze_kl for x in separation]
    frozen[ref] = False
    return blind, frozen


class ModeProbabilities:
    """Log-probabilities of the ``H`` hypotheses, updated by Bayes' rule (paper eq. 25).

    Parameters
    ----------
    settings : DetectorSettings
        ``probability_model``, ``probability_floor``, ``switch_probability``,
        ``restart_log_odds``.
    n_hypotheses : int
        ``H``.

    Attributes
    ----------
    log_p : list of float
        Normalised log-probabilities, in the order of the hypotheses.
    rest_level : float
        Probability a fault hypothesis rests at with no evidence (floor or Markov level; 1e-6
        for the plain product, which has none).
    """

    def __init__(self, settings: DetectorSettings, n_hypotheses: int) -> None:
        s = settings
        H = n_hypotheses
        self.H = H
        self.markov = s.probability_model == "markov"
        lvl = s.fault_level(H)
        log_level = math.log(lvl) if lvl > 0 else -math.inf
        self._init_level = lvl if lvl > 0 else 1e-6
        self.rest_level = math.exp(log_level) if math.isfinite(log_level) else self._init_level
        self._log_restart = log_level + s.restart_margin() + 1e-9
        self._log_floor = (
            math.log(s.probability_floor)
            if s.probability_model == "floor" and s.probability_floor > 0
            else -math.inf
        )
        # switching prior among the m hypotheses that can be told apart now
        self._lsw = math.log(s.switch_probability / (H - 1))
        self._lstay = [
            math.log(1.0 - s.switch_probability / (H - 1) * (m - 1)) for m in range(H + 1)
        ]
        self.log_p: list[float] = []
        self.reset(0)

    def reset(self, decided: int) -> None:
        """Every fault hypothesis at the rest level, ``decided`` holding the rest."""
        lvl = self._init_level
        self.log_p = [math.log(lvl)] * self.H
        self.log_p[decided] = math.log(1.0 - (self.H - 1) * lvl)

    def probabilities(self) -> FloatArray:
        """The probabilities, (H,)."""
        return np.exp(self.log_p)

    def dormant(self, ref: int) -> list[int]:
        """Hypotheses other than ``ref`` resting at the floor (Markov: within the margin)."""
        lim = self._log_restart
        return [h for h, x in enumerate(self.log_p) if x <= lim and h != ref]

    def update(self, ll: Sequence[float], frozen: Sequence[bool], ref: int) -> bool:
        """Bayes' rule with the log-likelihoods ``ll`` (H,) of one step.

        A frozen hypothesis takes the decided hypothesis' (``ref``) likelihood. Returns False
        (and changes nothing) when every hypothesis but ``ref`` is frozen.
        """
        if all([f for h, f in enumerate(frozen) if h != ref]):
            return False
        llr = ll[ref]
        prior = self._markov_prior(frozen) if self.markov else self.log_p
        lp = [a + (llr if f else b) for a, b, f in zip(prior, ll, frozen, strict=True)]
        c = logsumexp(lp)
        self.log_p = apply_floor([a - c for a in lp], self._log_floor)
        return True

    def _markov_prior(self, frozen: Sequence[bool]) -> list[float]:
        """One step of the switching chain among the hypotheses that are not frozen."""
        lp = self.log_p
        idx = [h for h, f in enumerate(frozen) if not f]
        lsw, lstay = self._lsw, self._lstay[len(idx)]
        prior = list(lp)
        for a in idx:
            prior[a] = logsumexp([lp[b] + (lstay if b == a else lsw) for b in idx])
        return prior
