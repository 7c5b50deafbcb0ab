"""The kind of a decided fault by model comparison: locked, stuck, partial or free-spinning, with a
posterior confidence.

Design
------
The decided hypothesis' filter estimates its wheel's ``(g, o)`` (actual speed ``g omega + o``)
from a Gaussian prior centred at the locked wheel, ``N(0, diag(sg^2, so^2))``. The kinds are the
nested models of that filter:

* ``locked``: ``g = 0, o = 0`` (no free parameter);
* ``stuck``: ``g = 0``, ``o`` free;
* ``partial``: ``g`` free, ``o = 0``;
* ``free`` (motor dead): ``g = 0`` and a fast-walking offset, tested by its own filter
  (:mod:`omnifault.estimation.free_wheel`).

For nested models with the same prior the Bayes factor of a restriction against the full model
is the Savage-Dickey ratio: posterior over prior density at the restricted value
(:func:`kind_log_evidence`). The posterior of the filter after the decision is close to Gaussian
(the parameters enter the kinematics linearly through the wheel speed), so each is one 1-D or
2-D Gaussian density: no more filters, a few floats per step. A prior of
``kind_simplicity_log_odds`` per parameter fewer makes the simplest model the answer until the
evidence is clear: right after a decision (two or three samples) the kind is ``locked`` unless
another kind's posterior already reaches ``kind_switch_probability`` or locked's falls below
``1 - kind_switch_probability``, and it changes only when another kind reaches that posterior
or the current one falls below that level (hysteresis: no flicker). On steady commands only
``g omega + o`` is known, so stuck and partial explain the wheel equally well and neither
reaches the switch level; locked is then clearly wrong and the more probable of the two is
taken - its fault vectors give the wheel the right speed either way (the probe or varying
commands tell the two apart later), and not
while a recovery is being tested (a wheel that turns again first looks partial: the kind, and
the probe that goes with ``gamma = 0``, are held until the test decides, :mod:`.recovery`). A
wheel
found free-spinning is ``free`` with the probability given by its CUSUM against the decided
filter. The fault vectors handed to the controller follow the kind: ``(0, 0)`` locked,
``(0, E[o | g = 0])`` stuck, ``(E[g | o = 0], 0)`` partial; a partial wheel whose ``gamma``
cannot be told from a dead one is handed out as locked.

Measured (``python benchmarks/robustness_quick.py --hours 10 --faults 16 --jams 6``, 152 single
faults over 10 cells, the kinematic plant's "free" wheel being a locked one): the final kind is
right in 151 of 152 (median confidence 0.98-1.00 per kind), against 100 of the 130 isolated
(and 22 faults not isolated) with the snapped estimate of the detector this replaces.
``benchmarks/fdi.py --quick`` (steady scripted commands): wheel-speed error at the end of the
stuck runs 0.028 rad/s and of the partial runs 0.021 rad/s, against 0.032 and 0.071 before;
holding the kind at ``locked`` until stuck or partial reached the switch level (a first version)
left it at 0.72 rad/s for partial wheels: on steady commands the two never separate.
"""

from __future__ import annotations

import math

from numpy.typing import NDArray

_LOG_2PI = math.log(2.0 * math.pi)
KINDS = ("locked", "stuck", "partial")


def _log_normal_1d(x: float, mean: float, var: float) -> float:
    return -0.5 * ((x - mean) ** 2 / var + math.log(var) + _LOG_2PI)


def _log_normal_2d(
    g: float, o: float, pgg: float, pgo: float, poo: float
) -> float:
    """``log N((0, 0); (g, o), [[pgg, pgo], [pgo, poo]])``."""
    det = max(pgg * poo - pgo**2, 1e-24)
    quad = (poo * g * g - 2 * pgo * g * o + pgg * o * o) / det
    return -0.5 * (quad + math.log(det)) - _LOG_2PI


def kind_log_evidence(
    g: float, o: float, pgg: float, pgo: float, poo: float, sg2: float, so2: float
) -> tuple[float, float, float]:
    """Log Bayes factors of ``locked, stuck, partial`` against the full ``(g, o)`` model.

    ``(g, o)`` and ``[[pgg, pgo], [pgo, poo]]`` are the filter's posterior mean and covariance,
    ``sg2, so2`` the prior variances (prior mean 0).
    """
    pgg, poo = max(pgg, 1e-12), max(poo, 1e-12)
    locked = _log_normal_2d(g, o, pgg, pgo, poo) - _log_normal_2d(0.0, 0.0, sg2, 0.0, so2)
    stuck = _log_normal_1d(0.0, g, pgg) - _log_normal_1d(0.0, 0.0, sg2)
    partial = _log_normal_1d(0.0, o, poo) - _log_normal_1d(0.0, 0.0, so2)
    return locked, stuck, partial


def kind_posterior(
    x: NDArray, P: NDArray, sg2: float, so2: float, simplicity: float
) -> tuple[float, float, float]:
    """Posterior probabilities of ``locked, stuck, partial`` from a filter state ``x`` (5,) and
    covariance ``P`` (5, 5), with ``simplicity`` nats of prior per parameter fewer."""
    ev = kind_log_evidence(
        float(x[3]), float(x[4]), float(P[3, 3]), float(P[3, 4]), float(P[4, 4]), sg2, so2
    )
    lp = [ev[0] + 2 * simplicity, ev[1] + simplicity, ev[2] + simplicity]
    m = max(lp)
    w = [math.exp(v - m) for v in lp]
    s = sum(w)
    return w[0] / s, w[1] / s, w[2] / s


class KindTracker:
    """The kind held for the decided fault, switched with hysteresis.

    Attributes
    ----------
    kind : str or None
        ``locked``, ``stuck``, ``partial`` or ``free`` (None: no decision).
    confidence : float or None
        Posterior probability of that kind.
    """

    def __init__(self, switch_probability: float) -> None:
        self.switch = switch_probability
        self.clear()

    def clear(self) -> None:
        self.kind: str | None = None
        self.confidence: float | None = None

    def observe(self, probs: tuple[float, float, float], hold: bool = False) -> bool:
        """Take this step's posterior; True when the kind changed (not at the first call).
        ``hold`` keeps the kind whatever the posterior (a recovery is being tested)."""
        best = max(range(3), key=lambda i: probs[i])
        out = 1.0 - self.switch  # a kind this improbable is clearly wrong
        if self.kind is None:
            # the simplest model unless another one is clearly better or it is clearly wrong
            if probs[best] < self.switch and probs[0] > out:
                best = 0
            self.kind, self.confidence = KINDS[best], probs[best]
            return False
        if self.kind == "free":
            return False
        cur = KINDS.index(self.kind)
        if best != cur and (probs[best] >= self.switch or probs[cur] < out) and not hold:
            self.kind, self.confidence = KINDS[best], probs[best]
            return True
        self.confidence = probs[cur]
        return False

    def set_free(self, log_odds: float) -> None:
        """The wheel was found free-spinning with a CUSUM of ``log_odds`` nats."""
        self.kind = "free"
        self.confidence = 1.0 / (1.0 + math.exp(-min(log_odds, 700.0)))
