"""The interface every NMPC solver back-end implements.

A back-end owns a :class:`SolverBuffers` (parameters in, trajectory in/out, statistics out);
the controller writes a step's parameters into it and calls :meth:`Backend.solve`. Two
implementations ship with the package: :class:`~omnifault.control.sqp_backend.SqpBackend`
(the compiled structured SQP, the default) and
:class:`~omnifault.control.ipopt_backend.IpoptBackend` (the same NLP with CasADi + Ipopt, the
reference). Another solver plugs in through ``NMPC(..., backend_factory=...)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

from omnifault.control.buffers import SolverBuffers
from omnifault.control.codes import SolverStatus
from omnifault.control.problem import OCPFunctions, TrajectoryEvaluation
from omnifault.control.settings import NMPCSettings


@runtime_checkable
class Backend(Protocol):
    """A solver of the NMPC problem declared by :func:`~omnifault.control.problem.ocp_functions`.

    Attributes
    ----------
    name : str
        Short name (``'sqp'``, ``'ipopt'``, ``'sqpmethod-qrqp'``...), reported by the NMPC.
    buffers : SolverBuffers
        The arrays of the problem; ``buffers.info`` is indexed by
        :class:`~omnifault.control.codes.Info` after each solve.
    message : str
        Details of the last solve from the solver itself (empty when there are none).
    compiled : bool
        :meth:`evaluate` runs compiled code (checked against the CasADi functions by
        ``NMPC.evaluate(..., compiled=True)``).
    """

    name: str
    buffers: SolverBuffers
    message: str
    compiled: bool

    def solve(self) -> SolverStatus:
        """Solve from the warm start (the shifted previous solution after :meth:`shift`, the
        buffers' trajectory otherwise; a cold start after :meth:`reset`).

        The solution keeps the hard constraints: the wheel bounds and, when the problem has
        one (``OCPFunctions.rate_limited``), the rate limit ``|u_k - u_{k-1}| <= a dt`` from
        ``u_{-1} = x0[3:]`` on the wheels not ``fixed``. The controller clips what a solver
        leaves beyond its tolerance; a guess outside the limit is the back-end's to repair."""
        ...

    def solve_after_model_change(self, accept_gap: float) -> tuple[SolverStatus, str]:
        """Solve right after the model changed (a fault, or its estimate, moved ``gamma`` or
        the offset): the warm start was planned for other dynamics. Returns the status and a
        note for ``StepInfo.message`` (empty if the solve was an ordinary one).

        ``accept_gap`` is the largest dynamics gap of an unconverged solution the controller
        would apply (used to rank several initial guesses)."""
        ...

    def shift(self) -> None:
        """Make the last solution, shifted by one stage (primal and dual), the warm start of
        the next :meth:`solve`."""
        ...

    def reset(self) -> None:
        """Forget the warm start (the next solve starts cold)."""
        ...

    def evaluate(self, buffers: SolverBuffers) -> TrajectoryEvaluation:
        """Cost and constraint values of ``buffers.X, buffers.U`` with ``buffers``'
        parameters (the back-end's own buffers and warm start are untouched)."""
        ...


#: Builds a back-end for the declared problem and the (validated) settings.
BackendFactory = Callable[[OCPFunctions, NMPCSettings], Backend]
