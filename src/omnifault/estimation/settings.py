"""Validated settings of the fault detector (the ``estimator:`` block of a scenario file)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator


class DetectorSettings(BaseModel):
    """Settings of :class:`omnifault.estimation.FaultDetector`; every field has a default.

    Noise model
    -----------
    pose_std : list of 3 float or None
        Standard deviation of the pose measurement ``[x, y, phi]`` [m, m, rad]. ``None`` takes the
        value handed to the detector (the scenario's noise block).
    wheel_std : float or None
        Wheel-speed noise [rad/s] (held over one sample), mapped through the kinematics into the
        process noise ``Q = G diag(wheel_std^2) G^T``. ``None``: as handed to the detector.
    speed_error_rel : float
        Relative wheel-speed error of the model [-]: an extra process noise of standard deviation
        ``speed_error_rel * |omega_i|`` on each wheel, for what the noise model leaves out
        (wheel radius and body size a few percent off, slip, motor lag).
    process_noise_floor : float
        Standard deviation [m, rad per sample] added to every pose state of ``Q`` so that the
        filters never become overconfident.

    Mode probabilities
    ------------------
    probability_model : ``"floor"`` or ``"markov"``
        ``floor``: Bayes' rule (paper eq. 25) in the log domain, then every probability is held at
        least at ``probability_floor`` (a CUSUM-like restart: a fault after a long healthy run is
        found as fast as an early one). ``markov``: a Markov switching prior with
        ``switch_probability`` of leaving each mode per sample before Bayes' rule.
        ``probability_floor = 0`` with ``floor`` is the plain product of the paper.
    probability_floor : float
        Lowest probability of any hypothesis, in [0, 0.01].
    switch_probability : float
        Probability per sample of leaving the current mode (``markov``), in (0, 0.01].
    restart_log_odds : float or None
        A hypothesis whose log-odds are within this many nats of the floor (or of the Markov
        level) is restarted from the current estimate each sample, >= 0. ``None``: 0 with the
        floor (the floor itself holds dormant hypotheses there) and 3 with ``markov`` (the
        switching prior keeps dormant hypotheses a little above its level).

    Decision
    --------
    threshold : float
        A wheel is declared failed when its probability is at least ``threshold`` ...
    confirm_samples : int
        ... at ``confirm_samples`` consecutive samples (the ``m`` of the decision rule).
    freeze_kl : float
        When the per-sample Kullback-Leibler divergence [nats] between the measurement predicted by
        the decided mode and by a freshly started hypothesis (from the same state, with the
        current command) is below this, that hypothesis' probability is frozen; when a locked
        wheel would show less than this, the status is ``undetermined`` (robot at rest: every
        probability frozen; a wheel commanded ~0).
    watch_second_fault : bool
        Keep testing for a second failed wheel after the first decision (reported as
        ``uncontrollable``).

    Fault parameter estimation
    --------------------------
    estimate_gamma, estimate_offset : bool
        Each fault hypothesis carries its wheel's effectiveness ``gamma`` and stuck offset
        [rad/s] as augmented states (prior centred at the locked wheel). Both off gives the paper's
        fixed locked-wheel models.
    gamma_prior_std, offset_prior_std : float
        Prior standard deviation of ``gamma`` [-] and of the offset [rad/s].
    gamma_walk_std, offset_walk_std : float
        Random-walk intensity of ``gamma`` [1/sqrt(s)] and of the offset [rad/s/sqrt(s)].
    gamma_snap, offset_snap, snap_sigmas : float
        An estimated ``gamma`` that cannot be told from ``[0, gamma_snap)`` within
        ``snap_sigmas`` standard deviations is handed out as 0 (the wheel may no longer drive),
        an offset that cannot be told from ``(-offset_snap, offset_snap)`` [rad/s] as 0; this
        also names the fault kind (locked, stuck or partial).

    Free-spinning wheel
    -------------------
    watch_free_wheel : bool
        After the first decision, test whether the decided wheel spins freely (motor dead, no
        brake) rather than being held at a speed (locked, stuck, partial): one more filter (not a
        hypothesis: the probabilities do not change) models it with ``g = 0`` and a fast
        random-walk offset; when its CUSUM against the decided filter reaches the decision's
        log-odds (for ``confirm_samples`` samples) the decided filter takes that model over, its
        label becomes ``wheel j free-spinning`` and the kind ``free``. Needs ``estimate_offset``.
    free_walk_std : float
        Random-walk intensity [rad/s/sqrt(s)] of a free-spinning wheel's speed. Nothing holds
        that speed: the base's momentum sets it (the wheel coasts after the onset and is dragged
        along when the driven wheels accelerate, several rad/s within a second on the MuJoCo
        plant).

    Bookkeeping
    -----------
    keep_history : bool
        Record the commands, estimates and gains needed by ``information_bound_s``.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    pose_std: list[float] | None = Field(default=None, description="pose noise [m, m, rad]")
    wheel_std: float | None = Field(default=None, ge=0, description="wheel-speed noise [rad/s]")
    speed_error_rel: float = Field(default=0.05, ge=0, le=0.5)
    process_noise_floor: float = Field(
        default=1e-4, ge=0, le=0.1, description="[m, rad per sample]"
    )
    probability_model: Literal["floor", "markov"] = "floor"
    probability_floor: float = Field(default=1e-6, ge=0, le=0.01)
    switch_probability: float = Field(default=3e-6, gt=0, le=0.01)
    restart_log_odds: float | None = Field(default=None, ge=0, le=20.0, description="[nats]")
    threshold: float = Field(default=0.99, gt=0.5, lt=1.0)
    confirm_samples: int = Field(default=1, ge=1, le=100)
    freeze_kl: float = Field(default=0.01, ge=0, le=10.0, description="[nats per sample]")
    watch_second_fault: bool = True
    estimate_gamma: bool = True
    estimate_offset: bool = True
    gamma_prior_std: float = Field(default=0.5, gt=0, le=10.0)
    offset_prior_std: float = Field(default=2.0, gt=0, le=100.0, description="[rad/s]")
    gamma_walk_std: float = Field(default=0.01, ge=0, le=1.0, description="[1/sqrt(s)]")
    offset_walk_std: float = Field(default=0.05, ge=0, le=10.0, description="[rad/s/sqrt(s)]")
    gamma_snap: float = Field(default=0.1, ge=0, lt=1.0)
    offset_snap: float = Field(default=0.3, ge=0, description="[rad/s]")
    snap_sigmas: float = Field(default=2.0, ge=0, le=10.0)
    watch_free_wheel: bool = True
    free_walk_std: float = Field(default=2.0, gt=0, le=50.0, description="[rad/s/sqrt(s)]")
    keep_history: bool = True

    @field_validator("pose_std")
    @classmethod
    def _pose_std(cls, v: list[float] | None) -> list[float] | None:
        if v is None:
            return v
        if len(v) != 3 or any(not math.isfinite(s) or s <= 0 for s in v):
            raise ValueError(f"pose_std must be 3 finite values > 0 [m, m, rad] or null, got {v}")
        return [float(s) for s in v]

    @model_validator(mode="after")
    def _consistent(self) -> DetectorSettings:
        if self.probability_model == "floor" and self.probability_floor == 0:
            if self.restart_log_odds is not None and self.restart_log_odds > 0:
                raise ValueError(
                    "restart_log_odds needs a probability floor > 0 (or probability_model "
                    f"'markov'); got probability_floor=0 and restart_log_odds="
                    f"{self.restart_log_odds}"
                )
        return self

    def restart_margin(self) -> float:
        """``restart_log_odds`` in force [nats]."""
        if self.restart_log_odds is not None:
            return self.restart_log_odds
        return 3.0 if self.probability_model == "markov" else 0.0

    def fault_level(self, n_hypotheses: int) -> float:
        """Probability a fault hypothesis rests at with no evidence (floor or Markov level)."""
        if self.probability_model == "markov":
            return self.switch_probability / max(n_hypotheses - 1, 1)
        return self.probability_floor
