"""Codes that cross the C boundary of the structured SQP, mirrored from ``csrc/omf_sqp.h``.

Each enumeration has the members of the C enumeration of the same role without its prefix
(``OMF_CONVERGED`` is :attr:`SolverStatus.CONVERGED`, ``IO_MAXSQP`` is
:attr:`IntOption.MAXSQP`); the C ``*_LEN`` entries are the lengths of the arrays, here
``len(enum)``. ``tests/test_native_codes.py`` parses the header and checks both sides.

>>> SolverStatus(0).name, WarmStart.SHIFT.value, len(Info)
('CONVERGED', 2, 11)
"""

from __future__ import annotations

from enum import IntEnum


class SolverStatus(IntEnum):
    """Outcome of a solve (``enum omf_status``); every back-end returns these."""

    CONVERGED = 0  #: step and dynamics-gap tolerances met
    MAXITER = 1  #: iteration limit reached
    LINESEARCH = 2  #: no step decreased the merit function
    QPFAIL = 3  #: the QP (or NLP) solver failed
    NONFINITE = 4  #: non-finite values in the model or the solution
    BADDIMS = 5  #: dimensions do not match the compiled library or are out of range


class WarmStart(IntEnum):
    """Initial guess of a solve (``enum omf_warm``)."""

    COLD = 0  #: the inputs rolled out from the initial state, duals zero
    GUESS = 1  #: the buffers' trajectory and duals as they are
    SHIFT = 2  #: the previous solution shifted by one stage (primal and dual)
    ROLLOUT = 3  #: shifted, then the states rolled out from the shifted inputs


class IntOption(IntEnum):
    """Indices of the integer options ``iopt`` (``enum omf_int_option``)."""

    N = 0  #: horizon
    NU = 1  #: number of wheels (must equal the compiled one)
    M = 2  #: obstacle slots (must equal the compiled ones)
    MAXSQP = 3  #: SQP iterations
    MAXIPM = 4  #: interior-point iterations per QP
    WARM = 5  #: :class:`WarmStart`
    TERM_ON = 6  #: soft terminal set enabled
    MAXLS = 7  #: backtracking steps per iteration
    CURV = 8  #: curvature of active obstacle rows in the Hessian
    RATE_ON = 9  #: hard wheel-rate rows ``|u_k - u_{k-1}| <= DU_MAX``


class RealOption(IntEnum):
    """Indices of the real options ``dopt`` (``enum omf_real_option``)."""

    TOL_DU = 0  #: step tolerance on wheel speeds [rad/s]
    TOL_DX = 1  #: step tolerance on poses [m, rad]
    TOL_EQ = 2  #: dynamics gap tolerance
    TOL_MU = 3  #: interior-point complementarity tolerance
    RHO = 4  #: L1 slack weight [cost per m]
    DT = 5  #: sampling time [s]
    RW = 6  #: input weight
    RDW = 7  #: input-rate weight
    UMAX = 8  #: wheel-speed bound [rad/s]
    DUAL_FLOOR = 9  #: floor of warm-started slacks and duals
    ARMIJO = 10  #: sufficient-decrease constant of the line search
    LS_BACKTRACK = 11  #: step reduction factor of the line search
    FRAC_BOUNDARY = 12  #: interior-point fraction to the boundary
    TOL_QP_PRIMAL = 13  #: interior-point primal residual tolerance
    TOL_QP_DUAL = 14  #: interior-point dual residual tolerance
    DU_MAX = 15  #: largest change of a wheel command per stage [rad/s] (with ``RATE_ON``)


class Info(IntEnum):
    """Indices of the statistics array ``info`` (``enum omf_info``)."""

    STATUS = 0  #: :class:`SolverStatus`
    SQP_ITER = 1  #: SQP (or NLP solver) iterations
    IPM_ITER = 2  #: interior-point iterations, summed
    COST = 3  #: cost of the returned trajectory
    MAX_VIOL = 4  #: largest obstacle violation [m]
    GAP = 5  #: largest dynamics gap
    STEP = 6  #: inf-norm of the last accepted step
    MERIT = 7  #: merit weight on the gaps
    IPM_FAIL = 8  #: QPs that hit the iteration limit
    LS_STEPS = 9  #: backtracking steps, summed
    TERM_VIOL = 10  #: terminal-set violation [m]


class IpmStat(IntEnum):
    """Indices of the statistics of the test entry ``omf_test_ipm_iteration``."""

    MU = 0  #: complementarity at the given iterate
    RES_P = 1  #: primal residual
    RES_D = 2  #: dual residual
    SIGMA = 3  #: centring parameter
    ALPHA_P = 4  #: primal step length
    ALPHA_D = 5  #: dual step length


#: Longest horizon the C solver accepts (``OMF_MAX_N``).
MAX_HORIZON = 2000
#: Most obstacle slots the C solver can be compiled with (``OMF_MAX_M``).
MAX_OBSTACLE_SLOTS = 64
