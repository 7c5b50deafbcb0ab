"""Validated NMPC settings (the ``controller:`` block of a scenario file)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from omnifault.control.codes import MAX_HORIZON, MAX_OBSTACLE_SLOTS


def _check_weights(name: str, values: list[float], positive: bool) -> list[float]:
    if len(values) != 3:
        raise ValueError(f"{name} must list 3 weights [x, y, phi], got {len(values)}: {values}")
    for i, v in enumerate(values):
        if not math.isfinite(v):
            raise ValueError(f"{name}[{i}] must be finite, got {v}")
        if positive and v <= 0:
            raise ValueError(
                f"{name}[{i}] must be > 0 (the weight matrix must be positive definite), got {v}"
            )
        if v < 0:
            raise ValueError(f"{name}[{i}] must be >= 0, got {v}")
    return [float(v) for v in values]


class SolverSettings(BaseModel):
    """Numerical options of the NMPC solver.

    ``method='sqp'`` (default) is the structured Gauss-Newton SQP compiled to C (needs a C
    compiler the first time a robot geometry is used; the library is cached).
    ``method='ipopt'`` solves the same problem with CasADi + Ipopt (reference solutions).
    Strict: no coercion (``true`` is not a number, ``1.5`` or ``"20"`` not a count).
    """

    model_config = ConfigDict(
        extra="forbid", allow_inf_nan=False, validate_assignment=True, strict=True
    )

    method: Literal["sqp", "ipopt"] = Field(
        default="sqp",
        description="'sqp': the structured SQP compiled to C; 'ipopt': CasADi + Ipopt",
    )
    max_iter: int = Field(
        default=20, ge=1, le=1000, description="SQP (or Ipopt) iterations per step"
    )
    max_qp_iter: int = Field(
        default=60, ge=1, le=1000, description="interior-point iterations per QP"
    )
    max_line_search: int = Field(
        default=10, ge=0, le=60, description="backtracking steps per iteration"
    )
    tol_step_u: float = Field(default=1e-3, gt=0, description="converged when |du| <= this [rad/s]")
    tol_step_x: float = Field(default=1e-4, gt=0, description="... and |dx| <= this [m, rad]")
    tol_gap: float = Field(default=1e-6, gt=0, description="... and dynamics gaps <= this")
    tol_mu: float = Field(
        default=1e-7, gt=0, description="interior-point complementarity tolerance"
    )
    dual_floor: float = Field(
        default=1e-3, gt=0, description="floor of warm-started QP slacks/duals"
    )
    qp_tol_primal: float = Field(
        default=1e-8,
        gt=0,
        le=1e-2,
        description="interior-point primal residual tolerance [m, rad, rad/s] (QP solved when "
        "this, qp_tol_dual and tol_mu hold)",
    )
    qp_tol_dual: float = Field(
        default=1e-6,
        gt=0,
        le=1e-1,
        description="interior-point dual (stationarity) residual tolerance [cost per unit step]",
    )
    fraction_to_boundary: float = Field(
        default=0.995,
        ge=0.5,
        lt=1.0,
        description="interior-point steps go this fraction of the way to the boundary of the "
        "positive slacks and duals [-]",
    )
    line_search_armijo: float = Field(
        default=1e-4,
        gt=0,
        lt=0.5,
        description="sufficient-decrease constant c1 of the merit line search: a step alpha is "
        "accepted when the merit drops by c1 * alpha * the predicted decrease [-]",
    )
    line_search_backtrack: float = Field(
        default=0.5,
        gt=0,
        lt=1,
        description="the line search multiplies the step by this after each rejection [-]",
    )
    constraint_curvature: bool = Field(
        default=True, description="add the (convexified) curvature of active obstacle constraints"
    )
    restart_on_model_change: bool = Field(
        default=True,
        description="when gamma or the offset change (a fault), also solve from the rolled-out "
        "and a cold initial guess and keep the best (structured SQP only)",
    )
    accept_gap: float = Field(
        default=2e-2,
        gt=0,
        description="an unconverged solve is still applied if its dynamics gaps are below this "
        "[m, rad, rad/s]; otherwise the shifted previous plan is",
    )
    cache_dir: str | None = Field(
        default=None, description="where the compiled solver is cached (default: user cache dir)"
    )
    ipopt_options: dict[str, float | int | str] = Field(
        default_factory=dict, description="extra Ipopt options for method='ipopt'"
    )


class NMPCSettings(BaseModel):
    """Settings of :class:`omnifault.control.NMPC` (paper eq. 16-22).

    Units: metres, radians, seconds, rad/s. Weights are the diagonals of ``Q``, ``Q_t``
    (``[x, y, phi]``) and scalar multiples of the identity for ``R`` and the input-rate
    weight ``R_delta``; the stage cost is
    ``(q - r)^T Q (q - r) + u^T R u + (u - u_prev)^T R_delta (u - u_prev)`` with the heading
    error measured on the circle (``4 sin^2(e/2)``, equal to ``e^2`` for small errors).
    Strict, like the scenario models: no coercion (``true`` is not a number, ``1.5`` not a
    count, a tuple not a list); ``solver`` may be given as a mapping. The wheel-rate limit is
    a property of the robot (``RobotParams.max_wheel_accel``), not a setting.
    """

    model_config = ConfigDict(
        extra="forbid", allow_inf_nan=False, validate_assignment=True, strict=True
    )

    horizon: int = Field(
        default=30, ge=1, le=MAX_HORIZON, description="prediction horizon N [steps]"
    )
    dt: float = Field(default=0.1, gt=0, le=10.0, description="sampling time [s]")
    state_weight: list[float] = Field(
        default_factory=lambda: [10.0, 10.0, 0.5], description="Q diagonal [x, y, phi]"
    )
    terminal_weight: list[float] = Field(
        default_factory=lambda: [30.0, 30.0, 1.0], description="Q_t diagonal [x, y, phi]"
    )
    input_weight: float = Field(default=1e-3, gt=0, description="R = input_weight * I [(rad/s)^-2]")
    input_rate_weight: float = Field(
        default=1e-2, ge=0, description="R_delta = input_rate_weight * I on u_k - u_{k-1}"
    )
    fault_heading_scale: float = Field(
        default=0.02,
        ge=0,
        le=1,
        description="heading weights are multiplied by this while a wheel is degraded: "
        "the non-holonomic robot must turn to move, so its heading is released",
    )
    obstacle_margin: float = Field(default=0.05, ge=0, description="extra clearance [m]")
    slack_weight: float = Field(
        default=1000.0, gt=0, description="exact L1 penalty on obstacle violation [cost per m]"
    )
    max_obstacles: int = Field(
        default=8,
        ge=0,
        le=MAX_OBSTACLE_SLOTS,
        description="obstacle slots of the compiled problem; with more obstacles the nearest "
        "ones within reach of the horizon fill the slots at each step",
    )
    obstacle_reach_margin: float = Field(
        default=0.5,
        ge=0,
        description="an obstacle is within reach when its inflated disc is closer to the robot "
        "than horizon * dt * top body speed plus this [m]",
    )
    obstacle_prediction: Literal["constant-velocity", "none"] = Field(
        default="constant-velocity",
        description="where the moving obstacles are at each stage of the horizon: "
        "'constant-velocity' (the tracker's prediction) or 'none' (the current estimate at "
        "every stage: a reactive baseline)",
    )
    obstacle_accel_noise: float = Field(
        default=0.3,
        gt=0,
        le=100.0,
        description="white-noise acceleration of the obstacle tracker's constant-velocity "
        "model: a moving obstacle's velocity drifts by this much in one second (one standard "
        "deviation) [m/s^1.5]",
    )
    obstacle_uncertainty_scale: float = Field(
        default=1.0,
        ge=0,
        le=10.0,
        description="a moving obstacle's radius at a stage grows by this many standard "
        "deviations of its predicted position [-]",
    )
    obstacle_growth_max: float = Field(
        default=0.3,
        ge=0,
        le=100.0,
        description="most a moving obstacle's radius grows with the prediction's uncertainty [m]",
    )
    reference: Literal["path", "setpoint"] = Field(
        default="path", description="'path': along the polyline at path_speed; 'setpoint': waypoint"
    )
    path_speed: float = Field(default=0.3, gt=0, description="nominal speed along the path [m/s]")
    shape_reference: bool = Field(
        default=True,
        description="bend reference poses that fall inside an (inflated) obstacle around it, "
        "on a side kept while the obstacle is in the way",
    )
    reference_clearance: float = Field(
        default=0.15, ge=0, description="shaped references run this far outside the constraint [m]"
    )
    terminal_set_radius: float | None = Field(
        default=None, gt=0, description="optional soft terminal set |p_N - r_N| <= radius [m]"
    )
    solver: SolverSettings = Field(default_factory=SolverSettings)

    @field_validator("state_weight")
    @classmethod
    def _state_weight(cls, v: list[float]) -> list[float]:
        return _check_weights("state_weight", v, positive=True)

    @field_validator("terminal_weight")
    @classmethod
    def _terminal_weight(cls, v: list[float]) -> list[float]:
        return _check_weights("terminal_weight", v, positive=False)
