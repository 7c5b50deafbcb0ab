"""Online calibration: each wheel's effective radius and the body radius, one filter shared by
the bank.

Design
------
**What is estimated.** A real robot is never the model: wheel radii a few percent off (per
wheel: wear, tyre pressure, a swapped wheel), the contact radius of the body off, and both drift
slowly. Read through the model such errors are a small, persistent bias of the innovations,
which a fault hypothesis with a fitted ``gamma`` or offset explains a little better than the
healthy one at every sample: the CUSUM climbs and, minutes later, decides a fault that is not
there. The calibration filter estimates ``k_i`` (true over nominal radius of wheel ``i``) and
``b`` (nominal over true body radius: it scales the yaw rate,
:func:`omnifault.model.calibrated_twist`, exact for any number of wheels) with the pose,
``[x, y, phi, k_1..k_n, b]``, driven by the decided model's wheel speeds. The ``n + 1``
parameters are observable from the pose alone whenever the commands vary (the 3 x n map from
wheel speeds to the body twist has ``3n`` entries). Every filter of the bank takes the current
estimate as known, and its covariance as process noise ``C P_cal C^T``: while the estimate is
uncertain the bank is as tolerant as a model-error allowance of the prior's size, and it becomes
sharper as the estimate converges.

**One shared filter, not augmented hypotheses.** Augmenting every hypothesis with ``n + 1``
more states would let each fault hypothesis fit its own calibration: a locked wheel's missing
motion could then be half explained by the other wheels' radii and the hypotheses would separate
more slowly; it would also square the cost of the compiled step. A single filter on the decided
model learns what all hypotheses share.

**Calibration is not a fault** (how a real fault is kept out of the estimate):

* *bounded*: ``k_i`` and ``1 / b`` stay within ``1 +- calibration_range`` (a locked wheel would
  need ``k_j = 0``, a partial one ``k_j = gamma``): the estimate is projected back onto the box
  and :attr:`Calibration.at_bound` reports it;
* *slow*: the parameters walk with ``calibration_walk_std`` (a drift over minutes), the prior is
  ``calibration_prior_std``; an abrupt change is what the fault hypotheses explain in a few
  samples, long before the calibration could follow;
* *learned only while the bank is confident* (:meth:`Calibration.step`, ``learn``): no other
  hypothesis more than ``calibration_quiet_log_odds`` above its rest level - unless the speed
  it fits to its wheel is within the calibration band itself (then it is reading the very
  calibration error the filter is there to learn: freezing on it deadlocked the worst grid cell,
  whose estimate stopped after 8 s at 5.7 % off and ended in a false alarm after 15 s) - the
  sample not rejected as an outlier, the robot moving, and not within ``calibration_hold_s`` of
  a decision or recovery; otherwise the gain rows of the parameters are zeroed (the pose is
  still tracked);
* *the decided wheel is frozen* after a decision (its radius and its ``gamma`` cannot be told
  apart).

The body radius is observable only while the base turns (it scales the yaw rate): on missions
that keep the heading it stays near its prior, within its reported uncertainty, and costs
nothing there either.

Measured
--------
``python benchmarks/robustness_quick.py --hours 10 --faults 16 --jams 6`` (fault-aware closed
loop, 9.3 fault-free hours over 10 cells: nominal; the issue's robot, radius +4 %, body +3 %,
80 ms lag; the worst corner, radii +5/-5/+5 %, body -5 %, 150 ms lag, 2 % slip, one step of
latency, 1 % of poses 10 cm off; six cells drawn over those ranges; MuJoCo, radius +3 %, body
-3 %): 0 false alarms and 0 missions stopped, against 100 false alarms (15 per hour over the
6.8 hours the robots lasted) and 37 of 120 fault-free missions stopped as uncontrollable with
the detector this replaces. ``benchmarks/fdi.py --quick`` mismatch sweep without any model-error
allowance (``speed_error_rel`` 0), radius +3 %, body -3 %: false alarms in 0 of 5 runs, against
5 of 5 before. The calibration converges to within 1 % of each wheel's radius in two minutes of
varied driving (``tests/test_robust_detector.py``). Alternatives on five off-model cells, 2
fault-free hours each (same command with ``--cells issue,worst,grid-0,grid-3,grid-4
--estimator ...``): see the table in :mod:`omnifault.estimation.robust`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from omnifault.estimation._functions import calibration_function
from omnifault.estimation.settings import DetectorSettings
from omnifault.model import RobotParams

FloatArray = NDArray[np.float64]


class Calibration:
    """The calibration filter and its estimate.

    Parameters
    ----------
    params : RobotParams
        Nominal geometry.
    dt : float
        Sample time [s].
    settings : DetectorSettings
        ``calibrate``, ``calibration_range``, ``calibration_prior_std``,
        ``calibration_walk_std``, ``process_noise_floor``.
    pose_std : (3,) array
        Pose noise [m, m, rad].

    Attributes
    ----------
    scale : (n,) array
        Estimated true over nominal radius of each wheel (1 when off).
    yaw_scale : float
        Estimated nominal over true body radius.
    cov : (n+1, n+1) array
        Covariance of ``[scale, yaw_scale]`` (zeros when off).
    at_bound : bool
        A parameter was projected back onto its range at the last step.
    learned_steps : int
        Steps at which the parameters learned.
    """

    def __init__(
        self, params: RobotParams, dt: float, settings: DetectorSettings, pose_std: FloatArray
    ) -> None:
        s = settings
        n = self.n = params.n_wheels
        self.m = 3 + n + 1
        self.enabled = s.calibrate
        rho = s.calibration_range
        self._lo = np.r_[np.full(n, 1.0 - rho), 1.0 / (1.0 + rho)]
        self._hi = np.r_[np.full(n, 1.0 + rho), 1.0 / (1.0 - rho)]
        self._prior_var = s.calibration_prior_std**2
        b = calibration_function(params).bind()
        self._evaluate = b.evaluate
        inp, out = b.inp, b.out
        self._X = inp["X"][0]
        self._P = inp["P"][0].reshape(self.m, self.m)
        self._omega, self._G, self._O = inp["omega"][0], inp["G"][0], inp["O"][0]
        self._qw, self._z, self._learn = inp["qw"][0], inp["z"][0], inp["learn"][0]
        self._mix = inp["Mix"][0] if "Mix" in inp else None
        if self._mix is not None:
            self._mix[:] = np.eye(n).ravel(order="F")
        inp["qfloor"][0] = s.process_noise_floor**2
        inp["qcal"][0] = s.calibration_walk_std**2 * dt
        inp["dt"][0] = dt
        self._qcal, self._dt_in, self.dt = inp["qcal"], inp["dt"], float(dt)
        inp["r2"][0] = np.asarray(pose_std) ** 2
        self._Xp, self._Pp = out["Xp"][0], out["Pp"][0].reshape(self.m, self.m)
        self._Xu, self._Pu = out["Xu"][0], out["Pu"][0].reshape(self.m, self.m)
        self._ones = np.ones(n)
        self.scale = np.ones(n)
        self.yaw_scale = 1.0
        self.cov = np.zeros((n + 1, n + 1))
        self.at_bound = False
        self.learned_steps = 0

    def set_sample_time(self, dt: float) -> None:
        """Predict over ``dt`` seconds from now on (the parameters' walk scales with it)."""
        if dt != self.dt:
            self._qcal[0] *= dt / self.dt
            self._dt_in[0] = dt
            self.dt = float(dt)

    def reset(self, q: FloatArray, Pq: FloatArray) -> None:
        """Pose ``q`` with covariance ``Pq``; parameters at 1 with the prior covariance."""
        self._X[:3] = q
        self._X[3:] = 1.0
        self._P[:] = 0.0
        self._P[:3, :3] = Pq
        if self.enabled:
            self._P[3:, 3:] = np.eye(self.n + 1) * self._prior_var
        self.at_bound = False
        self.learned_steps = 0
        self._publish()

    def relocalise(self, z: FloatArray, Pq: FloatArray) -> None:
        """Move the pose to ``z`` with covariance ``Pq``; the parameters are kept."""
        self._X[:3] = z
        self._P[:3, :] = 0.0
        self._P[:, :3] = 0.0
        self._P[:3, :3] = Pq

    def step(
        self,
        omega: FloatArray,
        z: FloatArray | None,
        gamma: FloatArray,
        offset: FloatArray,
        wheel_var: FloatArray,
        learn: FloatArray | None,
        mix: FloatArray | None = None,
    ) -> None:
        """Predict with the command ``omega`` (n,) through the decided model ``gamma, offset``
        and update with ``z`` (None: predict only). ``learn`` (n+1,) masks which parameters
        learn from this sample (None: none). ``mix`` (n, n): the decided model's wheel mix
        (more than three wheels; None: the identity)."""
        if self._mix is not None:
            self._mix[:] = (np.eye(self.n) if mix is None else mix).ravel(order="F")
        self._omega[:] = omega
        self._G[:] = gamma
        self._O[:] = offset
        self._qw[:] = wheel_var
        if not self.enabled:
            # parameters stay at 1 with no covariance: only the pose is tracked
            self._learn[:] = 0.0
        elif learn is None:
            self._learn[:] = 0.0
        else:
            self._learn[:] = learn
        self._z[:] = z if z is not None else self._X[:3]
        self._evaluate()
        if z is None:
            self._X[:] = self._Xp
            self._P[:] = self._Pp
        else:
            self._X[:] = self._Xu
            self._P[:] = self._Pu
            if learn is not None and self.enabled and learn.any():
                self.learned_steps += 1
        if not self.enabled:
            self._P[3:, :] = 0.0
            self._P[:, 3:] = 0.0
        th = self._X[3:]
        clipped = np.clip(th, self._lo, self._hi)
        self.at_bound = bool(np.any(clipped != th))
        self._X[3:] = clipped
        self._publish()

    def _publish(self) -> None:
        n = self.n
        self.scale = self._X[3 : 3 + n].copy()
        self.yaw_scale = float(self._X[3 + n])
        self.cov = self._P[3:, 3:].copy()

    @property
    def std(self) -> FloatArray:
        """Standard deviations of ``[scale, yaw_scale]`` (n+1,)."""
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    @property
    def body_scale(self) -> float:
        """Estimated true over nominal body radius (``1 / yaw_scale``)."""
        return 1.0 / self.yaw_scale
