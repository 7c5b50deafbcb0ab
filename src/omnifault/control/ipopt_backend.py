"""The CasADi ``nlpsol`` back-end: the same NMPC problem as a full NLP with explicit slacks.

``plugin='ipopt'`` is the reference solver of the tests and the benchmark (and the fallback
without a C compiler); ``plugin='sqpmethod'`` with a QP solver is one of the benchmark's
alternative solver choices.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from omnifault.control.buffers import SolverBuffers
from omnifault.control.codes import Info, SolverStatus
from omnifault.control.problem import (
    OCPFunctions,
    TrajectoryEvaluation,
    build_nlp,
    evaluate_trajectory,
    mix_size,
)
from omnifault.control.rates import clip_rates, rate_limit
from omnifault.control.settings import NMPCSettings

#: Ipopt return statuses that count as converged
_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def nlpsol_options(settings: NMPCSettings, plugin: str, qpsol: str, hess: ca.Function) -> dict:
    """Options of ``casadi.nlpsol`` for ``plugin`` ('ipopt' or 'sqpmethod' with ``qpsol``)."""
    if plugin == "ipopt":
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.max_iter": int(settings.solver.max_iter) * 10,
            "ipopt.warm_start_init_point": "yes",
            "error_on_fail": False,
        }
        for k, v in settings.solver.ipopt_options.items():
            opts[k if "." in k else f"ipopt.{k}"] = v
        return opts
    if plugin != "sqpmethod":
        raise ValueError(f"plugin must be 'ipopt' or 'sqpmethod', got {plugin!r}")
    qp_opts: dict[str, Any] = {"error_on_fail": False}
    if qpsol in ("qrqp", "ipqp"):
        qp_opts.update({"print_iter": False, "print_header": False})
    elif qpsol == "osqp":
        qp_opts.update(
            {"osqp": {"verbose": False}, "warm_start_primal": True, "warm_start_dual": True}
        )
    elif qpsol == "qpoases":
        qp_opts.update({"printLevel": "none"})
    return {
        "qpsol": qpsol,
        "qpsol_options": qp_opts,
        "hess_lag": hess,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "print_time": False,
        "max_iter": int(settings.solver.max_iter),
        "error_on_fail": False,
    }


class IpoptBackend:
    """The NLP solved by a CasADi ``nlpsol`` plugin, warm-started from the shifted previous
    primal and dual solution (implements :class:`Backend`).

    Parameters
    ----------
    fns : OCPFunctions
        The declared problem.
    settings : NMPCSettings
        Horizon, weights and solver options.
    plugin : {'ipopt', 'sqpmethod'}
        ``'sqpmethod'`` uses a Gauss-Newton Hessian and the QP solver ``qpsol``.
    qpsol : str
        QP solver of ``sqpmethod`` (``'qrqp'``, ``'osqp'``, ``'qpoases'``, ...).
    """

    compiled = False

    def __init__(
        self,
        fns: OCPFunctions,
        settings: NMPCSettings,
        plugin: str = "ipopt",
        qpsol: str = "qrqp",
    ) -> None:
        N = settings.horizon
        self.name = "ipopt" if plugin == "ipopt" else f"{plugin}-{qpsol}"
        self.buffers = SolverBuffers.zeros(
            N, fns.nx, fns.nu, fns.max_obstacles, mix_size(fns.params)
        )
        self.message = ""
        self.warm = False
        self.fns = fns
        self.settings = settings
        nlp, self.layout, self.cost_fn, hess = build_nlp(fns, N)
        opts = nlpsol_options(settings, plugin, qpsol, hess)
        self.solver = ca.nlpsol("omf_nlp", plugin, nlp, opts)
        self.n_w = self.layout.n_w
        self.n_g = int(nlp["g"].shape[0])
        self.w = np.zeros(self.n_w)
        self.lam_x = np.zeros(self.n_w)
        self.lam_g = np.zeros(self.n_g)
        self.umax = fns.params.max_wheel_speed
        self.du_max = rate_limit(fns.params, settings.dt)

    # layout helpers ------------------------------------------------------------------------
    def _soft_mask(self) -> np.ndarray:
        b = self.buffers
        m = b.M
        on = b.obs_on[:m].astype(bool) if m else np.zeros(0, dtype=bool)
        stage = np.tile(on, b.N - 1) if b.N > 1 else np.zeros(0, dtype=bool)
        term_on = self.settings.terminal_set_radius is not None
        return np.concatenate([stage, on, [term_on]])

    def _params(self) -> np.ndarray:
        s, b = self.settings, self.buffers
        return np.concatenate(
            [
                b.x0,
                b.ref.ravel(),
                b.qw.ravel(),
                b.gamma,
                b.wheel,
                b.obs[:, : b.M].ravel(),
                [s.dt, s.input_weight, s.input_rate_weight],
                b.term,
                [s.slack_weight],
            ]
        )

    def _bounds(self, soft: np.ndarray) -> tuple[np.ndarray, ...]:
        """``lbw, ubw, lbg, ubg``: wheel bounds (failed wheels fixed to zero), slacks >= 0
        on enabled soft rows (0 on disabled ones), dynamics equalities, soft rows >= 0 and
        the rate rows within ``+-du_max`` (free for a failed wheel)."""
        b = self.buffers
        N, nx, nu = b.N, b.nx, b.nu
        nX, nU = (N + 1) * nx, N * nu
        fixed = b.fixed.astype(bool)
        lbw = np.full(self.n_w, -np.inf)
        ubw = np.full(self.n_w, np.inf)
        lbw[nX : nX + nU] = np.tile(np.where(fixed, 0.0, -self.umax), N)
        ubw[nX : nX + nU] = np.tile(np.where(fixed, 0.0, self.umax), N)
        lbw[nX + nU :] = 0.0
        ubw[nX + nU :] = np.where(soft, np.inf, 0.0)
        lbg = np.zeros(self.n_g)
        ubg = np.zeros(self.n_g)
        n_eq = nx + N * nx
        n_soft = soft.size
        lbg[n_eq : n_eq + n_soft] = np.where(soft, 0.0, -np.inf)
        ubg[n_eq : n_eq + n_soft] = np.inf
        if self.du_max is not None:
            lim = np.where(fixed, np.inf, self.du_max)
            lbg[n_eq + n_soft :] = np.tile(-lim, N)
            ubg[n_eq + n_soft :] = np.tile(lim, N)
        return lbw, ubw, lbg, ubg

    def _initial_guess(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``w0, lam_x0, lam_g0``: the (shifted) previous solution, or a cold start."""
        b = self.buffers
        nXU = (b.N + 1) * b.nx + b.N * b.nu
        if self.warm:
            w0 = np.concatenate([b.X.ravel(), b.U.ravel(), self.w[nXU:]])
            w0[: b.nx] = b.x0
            return w0, self.lam_x, self.lam_g
        X0 = np.tile(b.x0, (b.N + 1, 1))
        w0 = np.concatenate([X0.ravel(), np.zeros(b.N * b.nu), np.zeros(self.layout.n_rows)])
        return w0, np.zeros(self.n_w), np.zeros(self.n_g)

    def solve(self) -> SolverStatus:
        b = self.buffers
        soft = self._soft_mask()
        lbw, ubw, lbg, ubg = self._bounds(soft)
        w0, lam_x0, lam_g0 = self._initial_guess()
        w0 = np.clip(w0, lbw, ubw)
        if self.du_max is not None:  # the guess within the rate limit too, as the SQP's
            nX = (b.N + 1) * b.nx
            U0 = w0[nX : nX + b.N * b.nu].reshape(b.N, b.nu)
            clip_rates(U0, b.x0[3:], self.du_max, ~b.fixed.astype(bool))
        sol = self.solver(
            x0=w0, p=self._params(), lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg,
            lam_x0=lam_x0, lam_g0=lam_g0,
        )  # fmt: skip
        st = self.solver.stats()
        w = np.asarray(sol["x"]).ravel()
        ok = bool(np.all(np.isfinite(w)))
        ret = st.get("return_status", "")
        if not ok:
            code = SolverStatus.NONFINITE
        elif ret in _CONVERGED:
            code = SolverStatus.CONVERGED
        elif ret == "Maximum_Iterations_Exceeded":
            code = SolverStatus.MAXITER
        else:
            code = SolverStatus.QPFAIL
        X, U, S = self.layout.split(w)
        if ok:
            b.X[:] = X
            b.U[:] = U
            self.w = w
            self.lam_x = np.asarray(sol["lam_x"]).ravel()
            self.lam_g = np.asarray(sol["lam_g"]).ravel()
        self._write_info(code, sol, st, S, soft, ok)
        self.message = ret
        return code

    def _write_info(
        self, code: SolverStatus, sol: dict, st: dict, S: np.ndarray, soft: np.ndarray, ok: bool
    ) -> None:
        b = self.buffers
        n_eq = b.nx + b.N * b.nx
        g = np.asarray(sol["g"]).ravel()
        gaps = np.abs(g[b.nx : n_eq]) if ok else np.array([np.inf])
        viol = S[:-1][soft[:-1]] if ok else np.array([np.inf])
        info = b.info
        info[:] = 0.0
        info[Info.STATUS] = code
        info[Info.SQP_ITER] = st.get("iter_count", 0)
        info[Info.COST] = float(sol["f"])
        info[Info.MAX_VIOL] = float(viol.max()) if viol.size else 0.0
        info[Info.GAP] = float(gaps.max()) if gaps.size else 0.0
        info[Info.TERM_VIOL] = float(S[-1]) if ok and soft[-1] else 0.0

    def solve_after_model_change(self, accept_gap: float) -> tuple[SolverStatus, str]:
        """One solve from the shifted warm start: Ipopt's interior-point start does not keep
        the previous plan's local optimum the way the SQP's does, and three Ipopt solves
        would cost about 20 ms."""
        return self.solve(), ""

    def shift(self) -> None:
        b = self.buffers
        N, nx, nu, m = b.N, b.nx, b.nu, b.M
        nX = (N + 1) * nx
        nU = N * nu
        b.X[:-1] = b.X[1:]
        b.U[:-1] = b.U[1:]
        S = self.w[nX + nU :]
        lx = self.lam_x
        lXs = lx[:nX].reshape(N + 1, nx)
        lXs[:-1] = lXs[1:]
        lUs = lx[nX : nX + nU].reshape(N, nu)
        lUs[:-1] = lUs[1:]
        if m and N > 1:
            # stage rows 1..N-1 then terminal obstacle rows: shift by one stage
            blocks = S[: N * m].reshape(N, m)
            blocks[:-1] = blocks[1:]
            ls = lx[nX + nU : nX + nU + N * m].reshape(N, m)
            ls[:-1] = ls[1:]
            lg_soft = self.lam_g[nx + N * nx : nx + N * nx + N * m].reshape(N, m)
            lg_soft[:-1] = lg_soft[1:]
        dyn = self.lam_g[nx : nx + N * nx].reshape(N, nx)
        dyn[:-1] = dyn[1:]
        n_rate = self.layout.n_rate
        if n_rate:
            rate = self.lam_g[self.n_g - n_rate :].reshape(N, nu)
            rate[:-1] = rate[1:]
        self.warm = True

    def reset(self) -> None:
        self.buffers.X[:] = 0.0
        self.buffers.U[:] = 0.0
        self.w[:] = 0.0
        self.lam_x[:] = 0.0
        self.lam_g[:] = 0.0
        self.warm = False

    def evaluate(self, buffers: SolverBuffers) -> TrajectoryEvaluation:
        """Evaluated with the CasADi stage functions."""
        return evaluate_trajectory(self.fns, self.settings, buffers)
