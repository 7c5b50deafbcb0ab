"""The compiled structured SQP back-end (``csrc/omf_sqp.c``), the NMPC's default solver."""

from __future__ import annotations

import numpy as np

from omnifault.control.buffers import SolverBuffers
from omnifault.control.build import BuildInfo, build_library
from omnifault.control.codes import Info, IntOption, RealOption, SolverStatus, WarmStart
from omnifault.control.native import NativeSQP, load_library
from omnifault.control.problem import OCPFunctions, TrajectoryEvaluation, mix_size
from omnifault.control.rates import rate_limit
from omnifault.control.settings import NMPCSettings

#: the initial guesses tried after a model change, in order of preference on ties
_MULTISTART = (
    ("shifted plan", None),
    ("rolled-out plan", WarmStart.ROLLOUT),
    ("cold start", WarmStart.COLD),
)


def real_options(fns: OCPFunctions, settings: NMPCSettings) -> dict[RealOption, float]:
    """The ``dopt`` array of the C solver from the settings, member by member."""
    so = settings.solver
    du_max = rate_limit(fns.params, settings.dt)
    return {
        RealOption.TOL_DU: so.tol_step_u,
        RealOption.TOL_DX: so.tol_step_x,
        RealOption.TOL_EQ: so.tol_gap,
        RealOption.TOL_MU: so.tol_mu,
        RealOption.RHO: settings.slack_weight,
        RealOption.DT: settings.dt,
        RealOption.RW: settings.input_weight,
        RealOption.RDW: settings.input_rate_weight,
        RealOption.UMAX: fns.params.max_wheel_speed,
        RealOption.DUAL_FLOOR: so.dual_floor,
        RealOption.ARMIJO: so.line_search_armijo,
        RealOption.LS_BACKTRACK: so.line_search_backtrack,
        RealOption.FRAC_BOUNDARY: so.fraction_to_boundary,
        RealOption.TOL_QP_PRIMAL: so.qp_tol_primal,
        RealOption.TOL_QP_DUAL: so.qp_tol_dual,
        RealOption.DU_MAX: 0.0 if du_max is None else du_max,
    }


def int_options(fns: OCPFunctions, settings: NMPCSettings) -> dict[IntOption, int]:
    """The ``iopt`` entries set from the problem and the settings (dimensions and the warm
    start are set by the solver object)."""
    so = settings.solver
    return {
        IntOption.MAXSQP: so.max_iter,
        IntOption.MAXIPM: so.max_qp_iter,
        IntOption.MAXLS: so.max_line_search,
        IntOption.CURV: int(so.constraint_curvature),
        IntOption.TERM_ON: int(settings.terminal_set_radius is not None),
        IntOption.RATE_ON: int(fns.rate_limited),
    }


class SqpBackend:
    """The structured Gauss-Newton SQP compiled to C (implements :class:`Backend`).

    Building it generates and compiles the model once per geometry and obstacle-slot count
    (cached, see :mod:`omnifault.control.build`).

    Raises
    ------
    CompilerUnavailable
        No C compiler, or the library cannot be built or loaded.
    """

    name = "sqp"
    compiled = True

    def __init__(self, fns: OCPFunctions, settings: NMPCSettings) -> None:
        self.build: BuildInfo = build_library(fns, settings.solver.cache_dir)
        self.buffers = SolverBuffers.zeros(
            settings.horizon, fns.nx, fns.nu, fns.max_obstacles, mix_size(fns.params)
        )
        n_rows = settings.horizon * fns.n_stage_rows + fns.n_terminal_rows
        self.core = NativeSQP(load_library(self.build.path), self.buffers, n_rows)
        for i, v in real_options(fns, settings).items():
            self.core.dopt[i] = v
        for j, n in int_options(fns, settings).items():
            self.core.iopt[j] = n
        self.message = ""
        self.warm = False
        self._pending_shift = False

    def _warm_mode(self) -> WarmStart:
        if self._pending_shift:
            return WarmStart.SHIFT
        return WarmStart.GUESS if self.warm else WarmStart.COLD

    def solve(self) -> SolverStatus:
        self.core.iopt[IntOption.WARM] = self._warm_mode()
        self._pending_shift = False
        return self.core.solve()

    def solve_after_model_change(self, accept_gap: float) -> tuple[SolverStatus, str]:
        """Solve from three initial guesses and keep the best: the shifted previous solution,
        its inputs rolled out through the current model, and a cold start (zero inputs).
        With a rate limit the C code clips each guess's inputs into it first (the cold start
        becomes a ramp from the applied command to zero), so every guess is feasible for
        the hard rows and the plan kept starts within the limit of the applied command.

        The previous plan was made for other dynamics and may lead the local solver into a
        poor local minimum. Usable solutions (converged, or unconverged with gaps at most
        ``accept_gap``) rank by cost; ``info[SQP_ITER]`` counts the iterations of all three.
        """
        c, b = self.core, self.buffers
        first = WarmStart.SHIFT if self._pending_shift else WarmStart.GUESS
        self._pending_shift = False
        start = (b.X.copy(), b.U.copy(), c.lam.copy(), c.pi.copy())
        best: tuple[float, SolverStatus, str, tuple[np.ndarray, ...]] | None = None
        total = 0
        for name, mode in _MULTISTART:
            b.X[:], b.U[:], c.lam[:], c.pi[:] = start
            if mode is WarmStart.COLD:
                b.U[:] = 0.0
            c.iopt[IntOption.WARM] = first if mode is None else mode
            code = c.solve()
            total += int(b.info[Info.SQP_ITER])
            usable = code == SolverStatus.CONVERGED or (
                code in (SolverStatus.MAXITER, SolverStatus.LINESEARCH)
                and b.info[Info.GAP] <= accept_gap
            )
            score = float(b.info[Info.COST]) if usable else np.inf
            if not np.isfinite(score):
                score = np.inf
            if best is None or score < best[0]:
                state = (b.X.copy(), b.U.copy(), c.lam.copy(), c.pi.copy(), b.info.copy())
                best = (score, code, name, state)
        assert best is not None
        b.X[:], b.U[:], c.lam[:], c.pi[:], b.info[:] = best[3]
        b.info[Info.SQP_ITER] = total
        return best[1], f"model changed: best of 3 initial guesses ({best[2]})"

    def shift(self) -> None:
        """Shift the last solution at the next :meth:`solve` (done in C, primal and dual)."""
        self._pending_shift = True
        self.warm = True

    def reset(self) -> None:
        self._pending_shift = False
        self.buffers.X[:] = 0.0
        self.buffers.U[:] = 0.0
        self.core.lam[:] = 0.0
        self.core.pi[:] = 0.0
        self.warm = False

    def evaluate(self, buffers: SolverBuffers) -> TrajectoryEvaluation:
        """Evaluated by the compiled model (a separate workspace)."""
        if self.core.evaluate(buffers) != 0:  # omf_evaluate: 0 or a failure status
            return TrajectoryEvaluation.nan()
        i = buffers.info
        return TrajectoryEvaluation(
            float(i[Info.COST]), float(i[Info.MAX_VIOL]), float(i[Info.TERM_VIOL]),
            float(i[Info.GAP]),
        )  # fmt: skip
