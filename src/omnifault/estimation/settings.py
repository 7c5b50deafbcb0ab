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
        ``speed_error_rel * |omega_i|`` on each wheel, for what the noise model, the calibration
        and the command-change noise leave out (random slip, roller effects).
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

    Calibration (:mod:`.calibration`)
    ---------------------------------
    calibrate : bool
        Estimate each wheel's effective radius and the body radius online (one filter shared by
        the bank); off: the nominal geometry is taken as exact.
    calibration_range : float
        Largest calibration error [-] the estimate may take: ``k_i`` and the body scale stay in
        ``1 +- calibration_range``, in (0, 0.3]. A fault is never "a smaller radius" beyond it.
    calibration_prior_std : float
        Prior standard deviation [-] of each scale, in (0, 0.2].
    calibration_walk_std : float
        Random walk of the scales [1/sqrt(s)] (slow drift), in [0, 0.05].
    calibration_quiet_log_odds : float
        The calibration learns only while no other hypothesis is more than this many nats above
        its rest level [nats], in (0, 50].
    calibration_hold_s : float
        Nor within this long after a decision or a recovery [s], in [0, 60].

    Unmodelled actuator dynamics
    ----------------------------
    command_change_noise : float
        Wheel-speed error [-] per rad/s of command change (motor lag, acceleration limit): the
        process noise of wheel ``i`` gets ``(command_change_noise * d_i)^2`` where ``d_i`` is
        the sum of the past command changes, each decaying with ``motor_lag_s``; in [0, 5].
    motor_lag_s : float
        Decay time [s] of that error (the slowest motor lag allowed for), in [0, 2].
    identify_motor_lag : bool or None
        Learn the motors' first-order lag from the pose (:mod:`.lag`): once one lag of
        ``motor_lag_grid_s`` explains the motion better than the allowance, every hypothesis
        is stepped with the command through that lag and the allowance
        ``lag_residual_noise`` instead of ``command_change_noise`` (see ``lag_allowance``).
        ``None`` (default): on three wheels, off on more (a partial wheel of four named during
        a probing spell is later taken for a free-spinning one).
    motor_lag_grid_s : list of float
        The lags [s] tried, 1 to 16 values in [0, 2], increasing.
    lag_residual_noise : float
        ``command_change_noise`` while a lag is in force (the error of a lag half a grid
        step off), in [0, 5].
    lag_select_log_odds : float
        Log-odds [nats] the lag models together need over the allowance for one of them to be
        in force, in (0, 50].
    lag_memory_log_odds : float
        No model's score falls more than this below the best [nats]: a changed lag is learned
        again within as much evidence, in (0, 1000].
    lag_allowance : {"probing", "always"}
        When an identified lag replaces the allowance: ``probing`` only for the commands of a
        probe (a mission's probing spell, the self-test; elsewhere the decisions are those
        of the detector without identification), ``always`` at every step.

    Robust evidence (:mod:`.robust`)
    --------------------------------
    outlier_gate : float or None
        A sample whose smallest NIS over all filters exceeds this is explained by no
        hypothesis: it is rejected (no update, no evidence; counted). ``None``: no gate. > 3.
    relocalise_after : int
        After this many consecutive rejected samples the pose really moved (a skid, a kick, a
        re-localisation of the sensor): every filter restarts at the measured pose, in 1..100.
    huber_nis : float or None
        Beyond this NIS a hypothesis' log-likelihood grows with ``sqrt(NIS)`` instead of
        ``NIS`` (Huber), so a sample far from every prediction weighs little, > 0.
        ``None``: Gaussian.
    max_sample_evidence : float
        Most evidence one sample may add to a hypothesis against the decided one, as a fraction
        of the decision's log-odds ``h`` [-], in (0, 1): no single sample decides (nor
        recovers).

    Second fault, recovery, fault kind
    ----------------------------------
    second_fault_confirm_samples : int
        Consecutive samples a second wheel must hold the threshold (longer than
        ``confirm_samples``: its evidence is against an estimated first fault), in 1..200;
        a sample counts only while its wheel's estimated speed ``g omega + o`` can be told from
        the command beyond ``calibration_range`` (and ``offset_snap``, ``snap_sigmas``).
    allow_recovery : bool
        Withdraw a decision when the healthy model regains the threshold (a transient jam):
        status ``recovered``, healthy model restored, the decision kept in the history.
    recovery_confirm_samples : int
        Consecutive samples the healthy hypothesis must hold the threshold, in 1..200.
    recovery_probe : float
        Amplitude [rad/s] of the probe command sent on a decided wheel that no longer drives
        (``gamma = 0``), so that it shows when it turns again; a locked, stuck or free wheel
        ignores it. In [0, 20]; 0: no probe.
    recovery_probe_period_s : float
        Period [s] of the probe (a clipped sine from the decision), in [0.2, 20].
    recovery_window_s : float
        How long after a decision the probe runs [s], in [0, 3600].
    recovery_min_command_change : float
        A recovery is counted only while the decided wheel's command moved by at least this
        within the last two seconds [rad/s], in [0, 40] (:mod:`.recovery`).
    kind_simplicity_log_odds : float
        Prior log-odds [nats] per fault parameter fewer: locked (no parameter) over stuck or
        partial (one) in the model comparison of the fault kind, in [0, 20].
    kind_switch_probability : float
        A decided fault's kind changes when another kind reaches this posterior probability,
        in [0.5, 1).

    Bookkeeping
    -----------
    keep_history : bool
        Record the commands, estimates and gains needed by ``information_bound_s``.
    """

    model_config = ConfigDict(
        extra="forbid", allow_inf_nan=False, validate_assignment=True, strict=True
    )

    pose_std: list[float] | None = Field(default=None, description="pose noise [m, m, rad]")
    wheel_std: float | None = Field(default=None, ge=0, description="wheel-speed noise [rad/s]")
    speed_error_rel: float = Field(default=0.02, ge=0, le=0.5)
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
    calibrate: bool = True
    calibration_range: float = Field(default=0.10, gt=0, le=0.3)
    calibration_prior_std: float = Field(default=0.03, gt=0, le=0.2)
    calibration_walk_std: float = Field(default=1e-3, ge=0, le=0.05, description="[1/sqrt(s)]")
    calibration_quiet_log_odds: float = Field(default=5.0, gt=0, le=50.0, description="[nats]")
    calibration_hold_s: float = Field(default=3.0, ge=0, le=60.0, description="[s]")
    command_change_noise: float = Field(default=0.75, ge=0, le=5.0)
    motor_lag_s: float = Field(default=0.15, ge=0, le=2.0, description="[s]")
    identify_motor_lag: bool | None = None
    motor_lag_grid_s: list[float] = Field(
        default_factory=lambda: [0.0, 0.03, 0.06, 0.09, 0.12, 0.15, 0.18, 0.21],
        min_length=1, max_length=16, description="[s]",
    )
    lag_residual_noise: float = Field(default=0.1, ge=0, le=5.0)
    lag_select_log_odds: float = Field(default=5.0, gt=0, le=50.0, description="[nats]")
    lag_memory_log_odds: float = Field(default=30.0, gt=0, le=1000.0, description="[nats]")
    lag_allowance: Literal["probing", "always"] = "probing"
    outlier_gate: float | None = Field(default=25.0, gt=3.0, le=1e6, description="[NIS]")
    relocalise_after: int = Field(default=3, ge=1, le=100, description="[samples]")
    huber_nis: float | None = Field(default=9.0, gt=0, le=1e6, description="[NIS]")
    max_sample_evidence: float = Field(default=0.75, gt=0, lt=1.0, description="[-] of h")
    second_fault_confirm_samples: int = Field(default=10, ge=1, le=200)
    allow_recovery: bool = True
    recovery_confirm_samples: int = Field(default=2, ge=1, le=200)
    recovery_probe: float = Field(default=4.0, ge=0, le=20.0, description="[rad/s]")
    recovery_probe_period_s: float = Field(default=4.0, ge=0.2, le=20.0, description="[s]")
    recovery_window_s: float = Field(default=10.0, ge=0, le=3600.0, description="[s]")
    recovery_min_command_change: float = Field(
        default=2.0, ge=0, le=40.0, description="[rad/s]"
    )
    kind_simplicity_log_odds: float = Field(default=2.0, ge=0, le=20.0, description="[nats]")
    kind_switch_probability: float = Field(default=0.9, ge=0.5, lt=1.0)
    keep_history: bool = True

    @field_validator("motor_lag_grid_s")
    @classmethod
    def _lag_grid(cls, v: list[float]) -> list[float]:
        if any(not math.isfinite(t) or not 0 <= t <= 2.0 for t in v) or any(
            b <= a for a, b in zip(v, v[1:], strict=False)
        ):
            raise ValueError(f"motor_lag_grid_s must be increasing values in [0, 2] s, got {v}")
        return [float(t) for t in v]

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
