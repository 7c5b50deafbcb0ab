"""Solver back-ends of the NMPC: the compiled structured SQP and the CasADi + Ipopt reference.

Both expose the same buffers (``x0, ref, qw, gamma, offset, obs, obs_on, fixed, term`` in;
``X, U`` in/out; ``info`` out), a :meth:`solve` returning a status code of
:mod:`omnifault.control.native`, a :meth:`shift` that turns the last solution into the warm
start of the next step (primal and dual), and :meth:`reset`.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from omnifault.control import native as nat
from omnifault.control.problem import OCPFunctions, build_nlp
from omnifault.control.settings import NMPCSettings


class SqpBackend:
    """The compiled structured SQP (see ``csrc/omf_sqp.c``)."""

    name = "sqp"

    def __init__(self, fns: OCPFunctions, settings: NMPCSettings) -> None:
        so = settings.solver
        self.build = nat.build_library(fns, so.cache_dir)
        self.core = nat.NativeSQP(fns, settings.horizon, nat.load_library(self.build.path))
        c = self.core
        c.dopt[nat.DO_TOL_DU] = so.tol_step_u
        c.dopt[nat.DO_TOL_DX] = so.tol_step_x
        c.dopt[nat.DO_TOL_EQ] = so.tol_gap
        c.dopt[nat.DO_TOL_MU] = so.tol_mu
        c.dopt[nat.DO_RHO] = settings.slack_weight
        c.dopt[nat.DO_DT] = settings.dt
        c.dopt[nat.DO_RW] = settings.input_weight
        c.dopt[nat.DO_RDW] = settings.input_rate_weight
        c.dopt[nat.DO_UMAX] = fns.params.max_wheel_speed
        c.dopt[nat.DO_DUAL_FLOOR] = so.dual_floor
        c.iopt[nat.IO_MAXSQP] = so.max_iter
        c.iopt[nat.IO_MAXIPM] = so.max_qp_iter
        c.iopt[nat.IO_MAXLS] = so.max_line_search
        c.iopt[nat.IO_CURV] = int(so.constraint_curvature)
        c.iopt[nat.IO_TERM_ON] = int(settings.terminal_set_radius is not None)
        self.n_stage_rows = fns.n_stage_rows
        self.warm = False
        self._pending_shift = False
        self._fns = fns
        self._eval: nat.NativeSQP | None = None
        # the caller writes straight into the compiled solver's buffers
        for name in ("x0", "ref", "qw", "gamma", "offset", "obs", "obs_on", "fixed", "term",
                     "X", "U", "info"):  # fmt: skip
            setattr(self, name, getattr(c, name))

    def solve(self) -> int:
        self.core.iopt[nat.IO_WARM] = 2 if self._pending_shift else int(self.warm)
        self._pending_shift = False
        return self.core.solve()

    def solve_multistart(self, accept_gap: float) -> tuple[int, int, str]:
        """Solve from three initial guesses and keep the best: the shifted previous solution,
        its inputs rolled out through the current model, and a cold start (zero inputs).

        Used when the model has just changed (a fault): the previous plan was made for other
        dynamics and may lead the local solver into a poor local minimum. Returns the status
        code of the kept solution, the iterations of all solves and the kept guess's name.
        """
        c = self.core
        shift = self._pending_shift
        self._pending_shift = False
        X0, U0, lam0, pi0 = c.X.copy(), c.U.copy(), c.lam.copy(), c.pi.copy()
        best: tuple[float, int, str, tuple[np.ndarray, ...]] | None = None
        total = 0
        for name, mode in (("shifted plan", 2 if shift else 1), ("rolled-out plan", 3),
                           ("cold start", 0)):  # fmt: skip
            c.X[:], c.U[:], c.lam[:], c.pi[:] = X0, U0, lam0, pi0
            if mode == 0:
                c.U[:] = 0.0
            c.iopt[nat.IO_WARM] = mode
            code = c.solve()
            total += int(c.info[nat.INF_SQP_ITER])
            usable = code == nat.CONVERGED or (
                code in (nat.MAXITER, nat.LINESEARCH) and c.info[nat.INF_GAP] <= accept_gap
            )
            # rank: usable first, then by the cost (eq. 18 with the L1 penalty)
            score = float(c.info[nat.INF_COST]) if usable else np.inf
            if not np.isfinite(score):
                score = np.inf
            if best is None or score < best[0]:
                state = (c.X.copy(), c.U.copy(), c.lam.copy(), c.pi.copy(), c.info.copy())
                best = (score, code, name, state)
        assert best is not None
        X, U, lam, pi, info = best[3]
        c.X[:], c.U[:], c.lam[:], c.pi[:], c.info[:] = X, U, lam, pi, info
        c.info[nat.INF_SQP_ITER] = total
        return best[1], total, best[2]

    def shift(self) -> None:
        """Shift the last solution at the next :meth:`solve` (done in C, primal and dual)."""
        self._pending_shift = True
        self.warm = True

    def reset(self) -> None:
        c = self.core
        self._pending_shift = False
        c.X[:] = 0.0
        c.U[:] = 0.0
        c.lam[:] = 0.0
        c.pi[:] = 0.0
        self.warm = False

    def evaluate_buffers(self, buf: Any) -> tuple[float, float, float, float]:
        """(cost, max obstacle violation, terminal-set violation, max gap) of ``buf.X, buf.U``
        with ``buf``'s parameters, evaluated by the compiled model (a separate set of buffers,
        the warm start is untouched)."""
        if self._eval is None:
            self._eval = nat.NativeSQP(self._fns, self.core.N, self.core.lib)
            self._eval.dopt[:] = self.core.dopt
            self._eval.iopt[:] = self.core.iopt
        c = self._eval
        for name in ("ref", "qw", "gamma", "offset", "obs", "obs_on", "term", "X", "U"):
            getattr(c, name)[:] = getattr(buf, name)
        if c.evaluate() != 0:
            return float("nan"), float("nan"), float("nan"), float("nan")
        i = c.info
        return (
            float(i[nat.INF_COST]),
            float(i[nat.INF_MAX_VIOL]),
            float(i[nat.INF_TERM_VIOL]),
            float(i[nat.INF_GAP]),
        )


class IpoptBackend(nat.SolverBuffers):
    """The same problem as a full NLP (explicit slacks) solved by a CasADi ``nlpsol`` plugin,
    warm-started from the shifted previous primal and dual solution.

    ``plugin='ipopt'`` (default, the reference) or ``'sqpmethod'`` with a QP solver
    (``qpsol``; Gauss-Newton Hessian): used by the benchmark to compare solver choices.
    """

    name = "ipopt"

    def __init__(
        self,
        fns: OCPFunctions,
        settings: NMPCSettings,
        plugin: str = "ipopt",
        qpsol: str = "qrqp",
    ) -> None:
        N = settings.horizon
        self._alloc(fns, N)
        self.warm = False
        self.fns = fns
        self.settings = settings
        nlp, self.layout, self.cost_fn, hess = build_nlp(fns, N)
        opts: dict[str, Any]
        if plugin == "ipopt":
            opts = {
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "print_time": False,
                "ipopt.max_iter": int(settings.solver.max_iter) * 10,
                "ipopt.warm_start_init_point": "yes",
                "error_on_fail": False,
            }
            for k, v in settings.solver.ipopt_options.items():
                opts[k if "." in k else f"ipopt.{k}"] = v
        elif plugin == "sqpmethod":
            self.name = f"sqpmethod-{qpsol}"
            qp_opts: dict[str, Any] = {"error_on_fail": False}
            if qpsol in ("qrqp", "ipqp"):
                qp_opts.update({"print_iter": False, "print_header": False})
            elif qpsol == "osqp":
                qp_opts.update(
                    {"osqp": {"verbose": False}, "warm_start_primal": True, "warm_start_dual": True}
                )
            elif qpsol == "qpoases":
                qp_opts.update({"printLevel": "none"})
            opts = {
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
        else:
            raise ValueError(f"plugin must be 'ipopt' or 'sqpmethod', got {plugin!r}")
        self.solver = ca.nlpsol("omf_nlp", plugin, nlp, opts)
        lay = self.layout
        self.n_w = lay.n_w
        self.n_g = int(nlp["g"].shape[0])
        self.w = np.zeros(self.n_w)
        self.lam_x = np.zeros(self.n_w)
        self.lam_g = np.zeros(self.n_g)
        self.umax = fns.params.max_wheel_speed

    # layout helpers ------------------------------------------------------------------------
    def _soft_mask(self) -> np.ndarray:
        m = self.M
        on = self.obs_on[:m].astype(bool) if m else np.zeros(0, dtype=bool)
        stage = np.tile(on, self.N - 1) if self.N > 1 else np.zeros(0, dtype=bool)
        term_on = self.settings.terminal_set_radius is not None
        return np.concatenate([stage, on, [term_on]])

    def _params(self) -> np.ndarray:
        s = self.settings
        return np.concatenate(
            [
                self.x0,
                self.ref.ravel(),
                self.qw.ravel(),
                self.gamma,
                self.offset,
                self.obs[: self.M].ravel(),
                [s.dt, s.input_weight, s.input_rate_weight],
                self.term,
                [s.slack_weight],
            ]
        )

    def solve(self) -> int:
        lay = self.layout
        N, nx, nu = self.N, self.nx, self.nu
        nX = (N + 1) * nx
        nU = N * nu
        soft = self._soft_mask()
        lbw = np.full(self.n_w, -np.inf)
        ubw = np.full(self.n_w, np.inf)
        Ub_lo = np.where(self.fixed.astype(bool), 0.0, -self.umax)
        Ub_hi = np.where(self.fixed.astype(bool), 0.0, self.umax)
        lbw[nX : nX + nU] = np.tile(Ub_lo, N)
        ubw[nX : nX + nU] = np.tile(Ub_hi, N)
        lbw[nX + nU :] = 0.0
        ubw[nX + nU :] = np.where(soft, np.inf, 0.0)
        lbg = np.zeros(self.n_g)
        ubg = np.zeros(self.n_g)
        n_eq = nx + N * nx
        lbg[n_eq:] = np.where(soft, 0.0, -np.inf)
        ubg[n_eq:] = np.inf
        if self.warm:
            w0 = np.concatenate([self.X.ravel(), self.U.ravel(), self.w[nX + nU :]])
            w0[:nx] = self.x0
            lam_x0, lam_g0 = self.lam_x, self.lam_g
        else:
            U0 = np.zeros((N, nu))
            X0 = np.tile(self.x0, (N + 1, 1))
            w0 = np.concatenate([X0.ravel(), U0.ravel(), np.zeros(lay.n_rows)])
            lam_x0 = np.zeros(self.n_w)
            lam_g0 = np.zeros(self.n_g)
        w0 = np.clip(w0, lbw, ubw)
        sol = self.solver(
            x0=w0, p=self._params(), lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg,
            lam_x0=lam_x0, lam_g0=lam_g0,
        )  # fmt: skip
        st = self.solver.stats()
        w = np.asarray(sol["x"]).ravel()
        X, U, S = lay.split(w)
        self.info[:] = 0.0
        ok = bool(np.all(np.isfinite(w)))
        ret = st.get("return_status", "")
        if not ok:
            code = nat.NONFINITE
        elif ret in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            code = nat.CONVERGED
        elif ret == "Maximum_Iterations_Exceeded":
            code = nat.MAXITER
        else:
            code = nat.QPFAIL
        if ok:
            self.X[:] = X
            self.U[:] = U
            self.w = w
            self.lam_x = np.asarray(sol["lam_x"]).ravel()
            self.lam_g = np.asarray(sol["lam_g"]).ravel()
        g = np.asarray(sol["g"]).ravel()
        gaps = np.abs(g[nx:n_eq]) if ok else np.array([np.inf])
        viol = S[:-1][soft[:-1]] if ok else np.array([np.inf])
        self.info[nat.INF_STATUS] = code
        self.info[nat.INF_SQP_ITER] = st.get("iter_count", 0)
        self.info[nat.INF_COST] = float(sol["f"])
        self.info[nat.INF_MAX_VIOL] = float(viol.max()) if viol.size else 0.0
        self.info[nat.INF_GAP] = float(gaps.max()) if gaps.size else 0.0
        self.info[nat.INF_TERM_VIOL] = float(S[-1]) if ok and soft[-1] else 0.0
        self.message = ret
        return code

    def shift(self) -> None:
        N, nx, nu = self.N, self.nx, self.nu
        nX = (N + 1) * nx
        nU = N * nu
        self.X[:-1] = self.X[1:]
        self.U[:-1] = self.U[1:]
        m = self.M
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
        self.warm = True

    def reset(self) -> None:
        self.X[:] = 0.0
        self.U[:] = 0.0
        self.w[:] = 0.0
        self.lam_x[:] = 0.0
        self.lam_g[:] = 0.0
        self.warm = False


def evaluate_trajectory(
    fns: OCPFunctions, settings: NMPCSettings, buf: Any
) -> tuple[float, float, float, float]:
    """Cost, worst obstacle violation, terminal violation and max gap of ``buf.X, buf.U``,
    evaluated with the CasADi stage functions (no compiled code)."""
    N = settings.horizon
    m = fns.max_obstacles
    J = 0.0
    viol = 0.0
    gap = 0.0
    on = buf.obs_on[:m].astype(bool)
    obs = buf.obs[:m].T
    for k in range(N):
        out = fns.stage(
            buf.X[k], buf.U[k], buf.ref[k], buf.qw[k], buf.gamma, buf.offset, obs,
            settings.dt, settings.input_weight, settings.input_rate_weight,
        )  # fmt: skip
        f = np.asarray(out[0]).ravel()
        r = np.asarray(out[3]).ravel()
        c = np.asarray(out[6]).ravel()
        J += float(r @ r)
        gap = max(gap, float(np.max(np.abs(f - buf.X[k + 1]))))
        if k >= 1 and m:
            v = np.maximum(0.0, -c[on])
            J += settings.slack_weight * float(v.sum())
            viol = max(viol, float(v.max(initial=0.0)))
    out = fns.terminal(buf.X[N], buf.ref[N], buf.qw[N], obs, buf.term)
    r = np.asarray(out[0]).ravel()
    c = np.asarray(out[2]).ravel()
    J += float(r @ r)
    if m:
        v = np.maximum(0.0, -c[:m][on])
        J += settings.slack_weight * float(v.sum())
        viol = max(viol, float(v.max(initial=0.0)))
    tv = 0.0
    if settings.terminal_set_radius is not None:
        tv = max(0.0, -float(c[m]))
        J += settings.slack_weight * tv
    return J, viol, tv, gap
