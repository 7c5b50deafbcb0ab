"""Outcome of one NMPC step: :class:`StepInfo` and how a solver status becomes a step status."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from omnifault.control.codes import SolverStatus

FloatArray = NDArray[np.float64]

#: Statuses of :class:`StepInfo`.
STATUSES = ("converged", "iteration_limit", "fallback", "failed", "uncontrollable")

#: Why a solve was not applied, per solver status.
_FALLBACK_REASONS = {
    SolverStatus.MAXITER: "iteration limit with large dynamics gaps",
    SolverStatus.LINESEARCH: "no descent from the warm start",
    SolverStatus.QPFAIL: "QP solver failed",
    SolverStatus.NONFINITE: "non-finite values in the model",
    SolverStatus.BADDIMS: "dimensions do not match the compiled solver",
}


@dataclass
class StepInfo:
    """Outcome of one :meth:`NMPC.make_step`.

    Attributes
    ----------
    status : str
        ``converged``, ``iteration_limit`` (applied, not fully converged), ``fallback`` (the
        shifted previous plan was applied), ``failed`` (safe stop: zero command) or
        ``uncontrollable`` (two or more failed wheels: zero command, no solve).
    iterations : int
        SQP (or Ipopt) iterations.
    solve_time_s : float
        Wall time of the step [s].
    cost : float
        Cost of the predicted plan (eq. 18 + rate term + L1 penalty).
    max_violation_m : float
        Largest obstacle-constraint violation along the predicted horizon [m] (the soft
        constraint's slack; 0 when the plan keeps every clearance).
    predicted : ndarray, shape (N+1, 3)
        Predicted poses.
    message : str
        Details (solver status, why a fallback happened, obstacles dropped).
    planned : ndarray, shape (N, n)
        Planned wheel-speed commands.
    qp_iterations : int
        Interior-point iterations summed over the SQP iterations.
    max_gap : float
        Largest dynamics defect of the plan.
    terminal_violation_m : float
        Violation of the optional terminal set [m].
    reference : ndarray, shape (N+1, 3)
        The reference the controller tracked (after shaping around obstacles).
    obstacles_considered : int
        Obstacles in the compiled slots at this step (constraints of the solve; 0 without
        a solve).
    obstacles_dropped : int
        Obstacles within reach of the horizon that did not fit into the slots.
    max_rate : float
        Largest change of a command along ``planned`` [rad/s per step], from the previous
        command (the one the rate penalty and limit start from) to ``planned[0]`` and on,
        over the wheels not failed in this step's model. With ``max_wheel_accel`` set it is
        at most ``max_wheel_accel * dt``.
    """

    status: str
    iterations: int
    solve_time_s: float
    cost: float
    max_violation_m: float
    predicted: FloatArray
    message: str = ""
    planned: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    qp_iterations: int = 0
    max_gap: float = 0.0
    terminal_violation_m: float = 0.0
    reference: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    obstacles_considered: int = 0
    obstacles_dropped: int = 0
    max_rate: float = 0.0

    @property
    def ok(self) -> bool:
        """A fresh plan was applied (converged or iteration limit)."""
        return self.status in ("converged", "iteration_limit")


def classify_solve(
    code: SolverStatus, finite: bool, gap: float, iterations: int, accept_gap: float
) -> tuple[str, str]:
    """Step status and message of a solve: ``converged``; ``iteration_limit`` when an
    unconverged solve is finite with dynamics gaps at most ``accept_gap`` (and, for a stalled
    line search, moved at least once); ``fallback`` otherwise.

    >>> classify_solve(SolverStatus.MAXITER, True, 1e-3, 20, 2e-2)
    ('iteration_limit', 'iteration limit')
    >>> classify_solve(SolverStatus.QPFAIL, True, 0.0, 1, 2e-2)
    ('fallback', 'QP solver failed')
    """
    if code == SolverStatus.CONVERGED and finite:
        return "converged", ""
    unconverged = code in (SolverStatus.MAXITER, SolverStatus.LINESEARCH)
    if (
        unconverged
        and finite
        and gap <= accept_gap
        and (code == SolverStatus.MAXITER or iterations > 0)
    ):
        return "iteration_limit", (
            "iteration limit" if code == SolverStatus.MAXITER else "line search stalled"
        )
    return "fallback", _FALLBACK_REASONS.get(code, f"solver code {code}")
