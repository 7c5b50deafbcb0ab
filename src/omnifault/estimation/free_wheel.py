"""The free-spinning-wheel test: a CUSUM of one more filter against the decided one.

Design
------
**A free-spinning wheel** (motor dead, no brake) is not in the paper's model, which knows only
wheels held at a speed. Nothing holds it: the base's momentum sets its speed - it coasts after
the onset (so it shows only when the commands change or the coasting decays) and is dragged along
when the driven wheels accelerate. The ``wheel j failed`` hypothesis does isolate it, but its
slowly walking offset cannot follow that speed afterwards, and a second-fault hypothesis (one
more wheel parameter to fit) then takes the lag for a second failure: every free-wheel mission
of the MuJoCo plant was stopped as uncontrollable. So once a fault is latched, one more filter of
the bank (not among the hypotheses: their probabilities are unchanged) models ``wheel j
free-spinning``: ``g = 0`` and an offset that walks with ``free_walk_std``, restarted at the
decided filter's speed of wheel ``j`` while dormant (:meth:`FreeWheelTest.dormant`, see
:mod:`omnifault.estimation.bank`). A CUSUM of its log-likelihood against the decided filter's, on
the same footing as the decision (freeze, ``decision_log_odds``, ``confirm_samples``), decides
that the wheel spins freely; the decided filter then takes that model over, its label becomes
``wheel j free-spinning`` and the kind ``free``. A locked wheel keeps its tight model - the free
one explains it as well but with a wider prediction, so its CUSUM stays at 0 - and a partial one
keeps its ``gamma``, which a fast offset would absorb; a stuck wheel is now and then taken for a
free one, which only widens its speed's error bar (``benchmarks/mujoco_missions.py``,
``benchmarks/fdi.py``). A second fault ends the test (the lag it causes is not a free-spinning
first wheel). While the wheel follows its command (it turns again, :mod:`.recovery`) the test
does not conclude: the free model explains a wheel that drives again too, and that is the
recovery's to decide.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class FreeWheelTest:
    """State of the test of "the decided wheel spins freely".

    Attributes
    ----------
    active : bool
        The test runs (a first fault is latched, no second one, not found yet).
    found : bool
        The decided wheel was found free-spinning.
    cusum : float
        Log-likelihood ratio [nats] of the free-spinning filter against the decided one,
        restarted at 0 from below.
    count : int
        Consecutive samples the CUSUM has been at or above the decision's log-odds.
    """

    active: bool = False
    found: bool = False
    cusum: float = 0.0
    count: int = 0

    def start(self) -> None:
        """Start testing (at the first decision)."""
        self.active, self.cusum, self.count = True, 0.0, 0

    def stop(self) -> None:
        """End the test without a finding (a second fault was decided)."""
        self.active = False

    @property
    def dormant(self) -> bool:
        """The test runs and has no evidence: its filter is restarted before each step."""
        return self.active and self.cusum <= 0.0

    def accumulate(self, ll_free: float, ll_decided: float) -> None:
        """Add one sample's log-likelihoods of the free-spinning and of the decided filter."""
        self.cusum = max(0.0, self.cusum + ll_free - ll_decided)

    def confirm(self, log_odds: float, samples: int, allowed: bool = True) -> bool:
        """Count the sample; True (once) when the CUSUM has held ``log_odds`` for ``samples``
        (counted only while ``allowed``: not while the wheel follows its command)."""
        self.count = self.count + 1 if self.cusum >= log_odds and allowed else 0
        if self.count < samples:
            return False
        self.found, self.active = True, False
        return True
