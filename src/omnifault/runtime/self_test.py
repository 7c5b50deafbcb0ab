"""Self-test in place: a short probing manoeuvre that makes every failed wheel show.

Before departure a robot at rest is blind to every wheel (nothing turns, nothing can be told
apart). The self-test drives each wheel for a few seconds with small pulses whose net motion
cancels, feeds the detector, and reports healthy, or which wheel failed and how.

Design (:func:`design_probe`)
-----------------------------
The evidence for "wheel ``j`` failed" against healthy is the divergence of their predicted
pose measurements (:mod:`omnifault.estimation.blindness`). To first order the difference of
the predictions is the part of the motion that wheel ``j`` alone would have made: the twist
column ``r S_b^+ e_j`` times the angle the wheel turned since the start, ``U_j``. The motion
itself is ``r S_b^+ U`` and is bounded (``max_displacement_m``, ``max_heading_deg``). A pure
rotation turns every wheel alike and is the best *single* excursion (any translation added
makes one wheel turn more only by making another turn less), but the two bounds are separate:
excursions that combine the full heading with the full translation along one wheel's drive
direction show that wheel about 2.5 times better, and visiting such corners for each wheel in
turn raises the smallest divergence accordingly. The manoeuvre is therefore a path through the
corners of the allowed box (six directions of translation times three headings), chosen by a
beam search that maximises the divergences of the locked-wheel hypotheses (the sum of their
logarithms, then the smallest) computed with the same forecast the closed loop uses, and that
returns to the start. Each leg is driven at constant velocity for ``hold_steps`` periods.

How fast the evidence comes is set by what the bank allows for besides the wheel noise: its
command-change noise (:mod:`omnifault.estimation.robust`: after a command change of ``d``
rad/s the wheel's speed is uncertain by ``0.75 d``, decaying with 150 ms of motor lag), the
relative model error and the calibration prior. With them, pulses that change the command
every period show almost nothing (2-4 nats in 1 s); legs of five periods let the lag allowance
decay and give 36-56 nats per locked wheel in 4 s (the default: every wheel past the 18.4 nats
a decision needs by 2.7 s, 2.3 cm and 3.75 deg at most on the nominal robot). Without the lag
allowance (``estimator.command_change_noise: 0``, motors without lag), one period per leg
gives 57-59 nats in 1 s (every wheel past 18.4 by 0.4 s; with the wheel noise alone 64-66,
against 28 for the best pure rotation back and forth within the same bounds); on a plant
with 80-150 ms of lag that setting takes the lag for a failed wheel
(``benchmarks/active_diagnosis.py``).

A wheel that turns at half its command (``partial``, ``gamma = 0.5``) gives a quarter of a
locked wheel's divergence; a stuck wheel turns at its own speed whatever the command, so the
changing commands separate it from a partial one (a constant command could not).

Verdict (:func:`run_self_test`): a decided fault (wheel, kind and its confidence, the time of
the decision); else ``healthy`` once the divergence realised over the commands sent has reached
what a decision needs for every wheel (had any wheel been locked, it would have been decided)
and the healthy hypothesis is the probable one; else ``undetermined``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.config.runtime import ProbeSettings
from omnifault.estimation import DetectorSettings, FaultDetector
from omnifault.estimation.blindness import (
    bank_wheel_variances,
    fault_alternatives,
    forecast_divergence,
    rollout,
)
from omnifault.model import RobotParams, inverse_kinematics
from omnifault.model.validation import check_pose, measurement_or_none

FloatArray = NDArray[np.float64]

#: Sends a wheel command (n,) [rad/s] for one control period and returns the pose measured at
#: its end (None when none arrived).
RobotIO = Callable[[FloatArray], ArrayLike | None]

#: Directions of translation of the corners of the manoeuvre (every 60 degrees: the drive
#: directions of three wheels 120 degrees apart and their opposites).
DIRECTIONS = 6

#: Candidate paths kept at each leg of the beam search.
BEAM_WIDTH = 6

#: Periods the manoeuvre goes on after a decision (for the kind) before the wheels rest.
KIND_STEPS = 3


@dataclass(frozen=True)
class ProbeDesign:
    """A probing manoeuvre: ``commands`` (M, n) [rad/s], the healthy ``poses`` (M+1, 3) from the
    origin, ``divergence`` (M, A) [nats] cumulative against each alternative (``labels``: each
    wheel locked, then each wheel partial at ``gamma = 0.5``), ``needed`` [nats]."""

    commands: FloatArray
    poses: FloatArray
    divergence: FloatArray
    labels: tuple[str, ...]
    needed: float
    dt: float

    @property
    def max_displacement_m(self) -> float:
        return float(np.max(np.hypot(self.poses[:, 0], self.poses[:, 1])))

    @property
    def max_heading_deg(self) -> float:
        return float(np.rad2deg(np.max(np.abs(self.poses[:, 2]))))

    def reach_s(self) -> dict[str, float | None]:
        """First time [s] each alternative's divergence reaches ``needed`` (None: never)."""
        out: dict[str, float | None] = {}
        for i, lab in enumerate(self.labels):
            ok = np.flatnonzero(self.divergence[:, i] >= self.needed)
            out[lab] = float((ok[0] + 1) * self.dt) if ok.size else None
        return out


def _corners(d: float, a: float) -> list[FloatArray]:
    """The corners of the allowed box: the origin, full translation in every direction at each
    of the three headings ``-a, 0, a``, and pure rotations."""
    pts = [np.zeros(3), np.array([0.0, 0.0, a]), np.array([0.0, 0.0, -a])]
    for i in range(DIRECTIONS):
        c, s = math.cos(2 * math.pi * i / DIRECTIONS), math.sin(2 * math.pi * i / DIRECTIONS)
        pts += [np.array([d * c, d * s, h]) for h in (-a, 0.0, a)]
    return pts


def leg_commands(
    params: RobotParams, dt: float, targets: list[FloatArray], hold_steps: int
) -> FloatArray:
    """Wheel commands (M, n) that visit ``targets`` (poses from the start) in turn, each leg at
    constant world velocity over ``hold_steps`` periods (re-aimed every period)."""
    q = np.zeros(3)
    out = []
    for b in targets:
        for h in range(hold_steps):
            v = (b - q) / ((hold_steps - h) * dt)
            u = np.asarray(inverse_kinematics(params, q[2], v), dtype=float)
            out.append(u)
            q = rollout(params, q, u[None], dt)[-1]
    return np.array(out).reshape(-1, params.n_wheels)


@lru_cache(maxsize=8)
def _design(
    params: RobotParams, dt: float, pose_var: tuple[float, float, float], settings_json: str,
    needed: float, wheel_std: float, floor: float, detector_json: str | None,
) -> ProbeDesign:
    s = ProbeSettings.model_validate_json(settings_json)
    ds = None if detector_json is None else DetectorSettings.model_validate_json(detector_json)
    n = params.n_wheels
    R = np.diag(pose_var)
    G, O, labels = fault_alternatives(n, (("locked", 0.0), ("partial", 0.5)))
    d = s.margin * s.max_displacement_m
    a = s.margin * math.radians(s.max_heading_deg)
    pts = _corners(d, a)
    steps = max(1, round(s.duration_s / dt))
    legs = max(1, steps // s.hold_steps)
    home = [pts[0]]

    def evaluate(path: list[FloatArray]) -> tuple[FloatArray, FloatArray, FloatArray]:
        W = leg_commands(params, dt, path + home, s.hold_steps)
        W = np.vstack([W, np.zeros((steps - W.shape[0], n))]) if W.shape[0] < steps else W
        q = rollout(params, np.zeros(3), W, dt)
        var = None if ds is None else bank_wheel_variances(ds, dt, wheel_std, W)
        return W, q, forecast_divergence(params, dt, R, R, W, q, G, O, None, None, wheel_std,
                                         floor, var)  # fmt: skip

    beams: list[list[FloatArray]] = [[]]
    for _ in range(legs - 1):
        scored = []
        for path in beams:
            for c in pts:
                cum = evaluate(path + [c])[2][-1, :n]
                scored.append((float(np.log1p(np.maximum(cum, 0.0)).sum()), path + [c]))
        scored.sort(key=lambda x: -x[0])
        beams = [p for _, p in scored[:BEAM_WIDTH]]
    best = max(beams, key=lambda p: float(evaluate(p)[2][-1, :n].min()))
    W, q, cum = evaluate(best)
    return ProbeDesign(W, q, cum, labels, needed, dt)


def design_probe(
    params: RobotParams,
    dt: float,
    pose_std: ArrayLike,
    needed: float,
    settings: ProbeSettings | None = None,
    wheel_std: float = 0.05,
    process_noise_floor: float = 1e-4,
    detector: DetectorSettings | None = None,
) -> ProbeDesign:
    """The probing manoeuvre for this robot and noise model (see the module notes); with
    ``detector`` the divergences use that bank's own wheel-speed variances (its allowances for
    motor lag and model error), else the wheel noise alone. Built once per set of arguments (a
    few hundred forecasts, about a second) and cached."""
    s = settings if settings is not None else ProbeSettings()
    var = tuple(float(v) ** 2 for v in np.asarray(pose_std, dtype=float).reshape(3))
    dj = None if detector is None else detector.model_dump_json()
    return _design(params, float(dt), var, s.model_dump_json(), float(needed),  # type: ignore[arg-type]
                   float(wheel_std), float(process_noise_floor), dj)  # fmt: skip


def detector_probe(det: FaultDetector, settings: ProbeSettings | None = None) -> ProbeDesign:
    """:func:`design_probe` for a detector's robot, sample time, noise model and threshold."""
    return design_probe(
        det.params, det.dt, det.pose_std, det.decision_log_odds, settings, det.wheel_std,
        det.settings.process_noise_floor, det.settings,
    )


@dataclass(frozen=True)
class SelfTestReport:
    """What the self-test found.

    Attributes
    ----------
    verdict : str
        ``healthy``, ``fault`` (one wheel decided failed), ``uncontrollable`` (two) or
        ``undetermined`` (not enough evidence, or the healthy hypothesis not the probable one).
    wheel, kind, kind_confidence
        The decided wheel (1-based), its kind and the kind's posterior probability.
    decided_s : float or None
        Time from the start of the manoeuvre to the verdict [s]: the decision, or when the
        evidence had ruled out every locked wheel.
    duration_s : float
        Time the self-test took (manoeuvre and settling) [s].
    max_displacement_m, max_heading_deg : float
        Largest distance [m] and heading change [deg] from the start, as the robot estimated
        them; ``true_*`` the same from the true poses when a simulator knows them.
    divergence : dict
        Divergence [nats] realised over the commands sent, per locked wheel, with the bank's
        own wheel-speed variances (what a decision needs: ``needed``).
    resolution_gamma : float or None
        A wheel turning at no more than this share of its command would have shown as
        clearly as a decision needs (the divergence of a partial wheel scales with
        ``(1 - gamma)^2``); None when not even a locked wheel would have. ``healthy`` thus
        means: no wheel locked, stuck, or below this effectiveness.
    probabilities : dict
        The detector's hypothesis probabilities at the end.
    """

    verdict: str
    wheel: int | None
    kind: str | None
    kind_confidence: float | None
    decided_s: float | None
    duration_s: float
    max_displacement_m: float
    max_heading_deg: float
    divergence: dict[str, float]
    needed: float
    resolution_gamma: float | None
    probabilities: dict[str, float]
    true_max_displacement_m: float | None = None
    true_max_heading_deg: float | None = None

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def run_self_test(
    det: FaultDetector,
    robot: RobotIO,
    pose: ArrayLike,
    settings: ProbeSettings | None = None,
) -> SelfTestReport:
    """Run the probing manoeuvre through ``robot`` from the measured ``pose`` (3,), feeding the
    detector ``det`` (reset here), and report (see the module notes). The manoeuvre stops
    ``KIND_STEPS`` periods after a decision (the kind needs a few changing commands; a stuck
    wheel drives the robot by itself, so the test must not go on), then the wheels rest for
    ``settle_s``."""
    s = settings if settings is not None else ProbeSettings()
    design = detector_probe(det, s)
    z0 = check_pose("pose", pose)
    det.reset(z0)
    n, dt = det.n, det.dt
    rest = np.zeros((round(s.settle_s / dt), n))
    plan = design.commands
    sent: list[FloatArray] = []
    est = [det.output().x_hat]
    for k in range(plan.shape[0]):
        decisions = det.decisions
        if decisions and k * dt >= decisions[0].time_s + KIND_STEPS * dt - 1e-9:
            break
        sent.append(plan[k])
        est.append(det.step(plan[k], measurement_or_none(robot(plan[k].copy())),
                            probing=True).x_hat)  # fmt: skip
    for u in rest:
        sent.append(u)
        est.append(det.step(u, measurement_or_none(robot(u.copy())), probing=True).x_hat)
    return _report(det, np.array(sent).reshape(-1, n), np.array(est), z0)


def _report(
    det: FaultDetector, sent: FloatArray, est: FloatArray, z0: FloatArray
) -> SelfTestReport:
    """The verdict from the detector after the manoeuvre, the commands ``sent`` (K, n) and the
    estimates ``est`` (K+1, 3) from the start pose ``z0``."""
    n, dt = det.n, det.dt
    G, O, labels = fault_alternatives(n)
    R = np.diag(det.pose_std**2)
    var = bank_wheel_variances(det.settings, dt, det.wheel_std, sent)
    cum = forecast_divergence(
        det.params, dt, R, R, sent, est, G, O, None, None, det.wheel_std,
        det.settings.process_noise_floor, var,
    )
    h = det.decision_log_odds
    out = det.output()
    decisions = det.decisions
    verdict, decided = "undetermined", None
    if len(decisions) >= 2:
        verdict, decided = "uncontrollable", decisions[1].time_s
    elif decisions:
        verdict, decided = "fault", decisions[0].time_s
    else:
        ok = np.flatnonzero(np.all(cum >= h, axis=1))
        if ok.size and out.probabilities[0] >= 0.5:
            verdict, decided = "healthy", float((ok[0] + 1) * dt)
    rel = est - z0
    rel[:, 2] = np.angle(np.exp(1j * rel[:, 2]))
    first = decisions[0] if decisions else None
    smallest = float(cum[-1].min()) if cum.size else 0.0
    return SelfTestReport(
        verdict=verdict, wheel=None if first is None else first.wheel,
        kind=out.kind if first is not None else None,
        kind_confidence=out.kind_confidence if first is not None else None,
        decided_s=decided, duration_s=float(sent.shape[0] * dt),
        max_displacement_m=float(np.max(np.hypot(rel[:, 0], rel[:, 1]))),
        max_heading_deg=float(np.rad2deg(np.max(np.abs(rel[:, 2])))),
        divergence={lab: float(cum[-1, i]) for i, lab in enumerate(labels)}, needed=float(h),
        resolution_gamma=max(0.0, 1.0 - math.sqrt(h / smallest)) if smallest > h else None,
        probabilities={lab: float(p) for lab, p in zip(out.hypotheses, out.probabilities,
                                                       strict=True)},
    )  # fmt: skip
