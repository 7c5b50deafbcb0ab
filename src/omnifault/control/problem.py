"""The NMPC optimal control problem, declared once as CasADi functions.

Both solver back-ends evaluate these functions: the structured SQP through C code generated
from them, the Ipopt reference through the symbolic NLP assembled from them;
:func:`evaluate_trajectory` evaluates them numerically along a given trajectory.

Stage ``k`` (``0 <= k < N``) has the augmented state ``x_k = [q_k, v_k]`` (pose and the
previous wheel command, for the input-rate penalty) and the input ``u_k`` (wheel speeds):

* dynamics ``x_{k+1} = [step_exact(q_k, u_k, dt, gamma, offset, mix), u_k]`` (paper eq. 20);
  for more than three wheels the ``offset`` input carries the wheel mix of the failed-wheel
  model after the stuck offsets (:func:`mix_size`; a locked wheel's rolling constraint held
  exactly, :func:`omnifault.model.wheel_mix`);
* residuals ``r_k`` such that ``|r_k|^2`` is the stage cost of eq. 18 plus the rate term:
  ``sqrt(Q) (q - ref)`` with the heading error as the pair ``(sin e, 1 - cos e)`` (periodic,
  no 2 pi jumps; ``sin^2 e + (1 - cos e)^2 = 4 sin^2(e/2)``), ``sqrt(R) u``,
  ``sqrt(R_delta) (u - v)``;
* obstacle functions ``c_m(x) = |p - o_m| - R_m`` (``R_m`` inflated by footprint and margin),
  soft: ``c_m >= -s``, ``s >= 0`` with the exact L1 penalty ``slack_weight * s``; the slots
  ``o_m, R_m`` are parameters of each stage (a moving obstacle's prediction at the stage's
  time, its radius grown with the prediction's uncertainty);
* hard bounds ``|u_k| <= max_wheel_speed`` and, when ``params.max_wheel_accel`` is set, the
  wheel-rate limit ``|u_k - u_{k-1}| <= max_wheel_accel * dt`` (``u_{-1} = v_0``, the command
  applied last; ``u_{k-1} = v_k`` along the dynamics, so it is a row of stage ``k`` alone),
  both left out for a failed wheel (its command is fixed to zero).

The terminal function adds ``sqrt(Q_t) (q_N - ref_N)`` and the optional terminal set
``radius - |p_N - ref_N| >= -s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from omnifault.control.buffers import SolverBuffers
from omnifault.control.settings import NMPCSettings
from omnifault.model import RobotParams, step_exact

#: smoothing of the distance function (|p - o| is evaluated as sqrt(d^2 + EPS^2)) [m]
DIST_EPS = 1e-6


@dataclass(frozen=True)
class OCPFunctions:
    """CasADi functions of one stage and of the terminal stage (dense outputs).

    ``stage(x, u, ref, qw, gamma, offset, obs, dt, rw, rdw) -> (f, A, B, r, Jx, Ju, c, Cx)``
    and ``terminal(x, ref, qw, obs, term) -> (r, Jx, c, Cx)``; ``obs`` is ``[ox, oy, R]`` per
    slot (column-major 3 x M) of that stage, ``term = [cx, cy, radius]``.
    """

    params: RobotParams
    max_obstacles: int
    stage: ca.Function
    terminal: ca.Function
    nx: int
    nu: int
    nr: int

    @property
    def n_stage_rows(self) -> int:
        """Inequality rows per stage of the structured SQP: lower and upper wheel bounds,
        obstacles, lower and upper wheel-rate rows (disabled without a rate limit)."""
        return 4 * self.nu + self.max_obstacles

    @property
    def rate_limited(self) -> bool:
        """The problem has the hard wheel-rate rows (``params.max_wheel_accel`` is set)."""
        return self.params.max_wheel_accel is not None

    @property
    def n_terminal_rows(self) -> int:
        return self.max_obstacles + 1


def _tracking_residual(q: ca.SX, ref: ca.SX, qw: ca.SX) -> ca.SX:
    e = q - ref
    sq = ca.sqrt(qw)
    return ca.vertcat(sq[0] * e[0], sq[1] * e[1], sq[2] * ca.sin(e[2]), sq[2] * (1 - ca.cos(e[2])))


def _obstacle_values(p: ca.SX, obs: ca.SX, m: int) -> ca.SX:
    out = []
    for j in range(m):
        dx = p[0] - obs[0, j]
        dy = p[1] - obs[1, j]
        out.append(ca.sqrt(dx * dx + dy * dy + DIST_EPS**2) - obs[2, j])
    return ca.vertcat(*out) if out else ca.SX(0, 1)


def mix_size(params: RobotParams) -> int:
    """Entries of the wheel mix (:func:`omnifault.model.wheel_mix`, column-major) that follow
    the stuck offsets in the ``offset`` input: ``N^2`` for more than three wheels, else 0
    (three wheels need no mix; their problem is the same as before it existed)."""
    n = params.n_wheels
    return n * n if n > 3 else 0


def ocp_functions(params: RobotParams, max_obstacles: int) -> OCPFunctions:
    """Declare the stage and terminal functions for a robot geometry and obstacle slots."""
    n = params.n_wheels
    nx = 3 + n
    m = int(max_obstacles)
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", n)
    ref = ca.SX.sym("ref", 3)
    qw = ca.SX.sym("qw", 3)
    gamma = ca.SX.sym("gamma", n)
    n_mix = mix_size(params)
    offset = ca.SX.sym("offset", n + n_mix)
    obs = ca.SX.sym("obs", 3, m)
    dt = ca.SX.sym("dt")
    rw = ca.SX.sym("rw")
    rdw = ca.SX.sym("rdw")
    term = ca.SX.sym("term", 3)

    q = x[:3]
    v = x[3:]
    mix = ca.reshape(offset[n:], n, n) if n_mix else None
    f = ca.vertcat(step_exact(params, q, u, dt, gamma, offset[:n], mix), u)
    r = ca.vertcat(_tracking_residual(q, ref, qw), ca.sqrt(rw) * u, ca.sqrt(rdw) * (u - v))
    c = _obstacle_values(q, obs, m)

    def dense(e: ca.SX) -> ca.SX:
        return ca.densify(e)

    stage = ca.Function(
        "omf_stage",
        [x, u, ref, qw, gamma, offset, obs, dt, rw, rdw],
        [
            dense(f),
            dense(ca.jacobian(f, x)),
            dense(ca.jacobian(f, u)),
            dense(r),
            dense(ca.jacobian(r, x)),
            dense(ca.jacobian(r, u)),
            dense(c),
            dense(ca.jacobian(c, x)) if m else ca.SX(0, nx),
        ],
        ["x", "u", "ref", "qw", "gamma", "offset", "obs", "dt", "rw", "rdw"],
        ["f", "A", "B", "r", "Jx", "Ju", "c", "Cx"],
    )
    rT = _tracking_residual(q, ref, qw)
    dp = q[:2] - term[:2]
    cT = ca.vertcat(c, term[2] - ca.sqrt(ca.dot(dp, dp) + DIST_EPS**2))
    terminal = ca.Function(
        "omf_term",
        [x, ref, qw, obs, term],
        [dense(rT), dense(ca.jacobian(rT, x)), dense(cT), dense(ca.jacobian(cT, x))],
        ["x", "ref", "qw", "obs", "term"],
        ["r", "Jx", "c", "Cx"],
    )
    return OCPFunctions(
        params=params,
        max_obstacles=m,
        stage=stage,
        terminal=terminal,
        nx=nx,
        nu=n,
        nr=int(r.shape[0]),
    )


@dataclass(frozen=True)
class NLPLayout:
    """Index layout of the Ipopt NLP: ``w = [X (N+1, nx), U (N, nu), S (rows)]``;
    constraints ``g = [x_0 - x0 (nx), gaps (N nx), soft rows (n_rows), rates (n_rate)]``."""

    N: int
    nx: int
    nu: int
    n_rows: int
    n_rate: int = 0  #: wheel-rate rows ``u_k - u_{k-1}`` (N nu with a rate limit, else 0)

    @property
    def n_w(self) -> int:
        return (self.N + 1) * self.nx + self.N * self.nu + self.n_rows

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nX = (self.N + 1) * self.nx
        nU = self.N * self.nu
        X = w[:nX].reshape(self.N + 1, self.nx)
        U = w[nX : nX + nU].reshape(self.N, self.nu)
        return X, U, w[nX + nU :]


def build_nlp(
    fns: OCPFunctions, N: int
) -> tuple[dict[str, ca.SX], NLPLayout, ca.Function, ca.Function]:
    """Assemble the full-horizon NLP (explicit slacks) from the stage functions.

    With a rate limit (``fns.rate_limited``) the constraints end with the rows
    ``u_k - u_{k-1}`` (``u_{-1} = x0[3:]``), bounded by the back-end; without one the NLP
    is the same as before the limit existed.

    Returns the ``nlpsol`` problem dict, its layout, ``cost(w, p) -> J`` and the Gauss-Newton
    Hessian of the Lagrangian ``hess_lag(w, p, lam_f, lam_g) -> lam_f * 2 J_r^T J_r`` (for
    SQP solvers; ``J_r`` is the Jacobian of the least-squares residuals).
    Parameters ``p = [x0 (nx), ref (3(N+1)), qw (3(N+1)), gamma, offset, obs (3M(N+1)), dt,
    rw, rdw, term (3), rho]``; ``obs`` holds the slots of stage ``k = 0..N`` one after the
    other (:attr:`SolverBuffers.obs` raveled).
    """
    nx, nu, m = fns.nx, fns.nu, fns.max_obstacles
    n_soft = N * m + 1  # soft rows: obstacles at x_1..x_N, then the terminal set
    X = ca.SX.sym("X", nx, N + 1)
    U = ca.SX.sym("U", nu, N)
    S = ca.SX.sym("S", n_soft)
    x0 = ca.SX.sym("x0", nx)
    ref = ca.SX.sym("ref", 3, N + 1)
    qw = ca.SX.sym("qw", 3, N + 1)
    gamma = ca.SX.sym("gamma", nu)
    offset = ca.SX.sym("offset", nu + mix_size(fns.params))
    obs = ca.SX.sym("obs", 3, m * (N + 1))  # stage k: columns k m .. (k + 1) m - 1
    dt = ca.SX.sym("dt")
    rw = ca.SX.sym("rw")
    rdw = ca.SX.sym("rdw")
    term = ca.SX.sym("term", 3)
    rho = ca.SX.sym("rho")

    def obs_of(k: int) -> ca.SX:
        return obs[:, k * m : (k + 1) * m]

    J: ca.SX = ca.SX(0)
    residuals = []
    g = [X[:, 0] - x0]
    soft = []
    for k in range(N):
        out = fns.stage(X[:, k], U[:, k], ref[:, k], qw[:, k], gamma, offset, obs_of(k), dt, rw,
                        rdw)  # fmt: skip
        f, r, c = out[0], out[3], out[6]
        J += ca.dot(r, r)
        residuals.append(r)
        g.append(f - X[:, k + 1])
        if k >= 1 and m:
            soft.append(c)
    outT = fns.terminal(X[:, N], ref[:, N], qw[:, N], obs_of(N), term)
    J += ca.dot(outT[0], outT[0])
    residuals.append(outT[0])
    soft.append(outT[2])
    c_all = ca.vertcat(*soft)  # x_1..x_{N-1} obstacle rows, terminal obstacles, terminal set
    J_total = J + rho * ca.sum1(S)
    g.append(c_all + S)
    n_rate = 0
    if fns.rate_limited:
        g.append(U[:, 0] - x0[3:])
        for k in range(1, N):
            g.append(U[:, k] - U[:, k - 1])
        n_rate = N * nu
    w = ca.vertcat(ca.vec(X), ca.vec(U), S)
    p = ca.vertcat(x0, ca.vec(ref), ca.vec(qw), gamma, offset, ca.vec(obs), dt, rw, rdw, term, rho)
    nlp = {"x": w, "p": p, "f": J_total, "g": ca.vertcat(*g)}
    cost = ca.Function("omf_nlp_cost", [w, p], [J_total])
    lay = NLPLayout(N=N, nx=nx, nu=nu, n_rows=n_soft, n_rate=n_rate)
    Jr = ca.jacobian(ca.vertcat(*residuals), w)
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", nlp["g"].shape[0])
    hess = ca.Function(
        "omf_nlp_gn_hess",
        [w, p, lam_f, lam_g],
        [2.0 * lam_f * ca.mtimes(Jr.T, Jr)],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )
    return nlp, lay, cost, hess


@dataclass(frozen=True)
class TrajectoryEvaluation:
    """Cost and constraint values of one trajectory (as reported in ``StepInfo``)."""

    cost: float  #: eq. 18 + rate term + L1 penalty
    max_violation_m: float  #: worst obstacle violation [m]
    terminal_violation_m: float  #: terminal-set violation [m]
    max_gap: float  #: largest dynamics defect

    @classmethod
    def nan(cls) -> TrajectoryEvaluation:
        """The model could not be evaluated."""
        return cls(float("nan"), float("nan"), float("nan"), float("nan"))


def evaluate_trajectory(
    fns: OCPFunctions, settings: NMPCSettings, buf: SolverBuffers
) -> TrajectoryEvaluation:
    """Cost, worst obstacle violation, terminal violation and max gap of ``buf.X, buf.U``
    with ``buf``'s parameters, evaluated with the CasADi stage functions (no compiled code)."""
    N = settings.horizon
    m = fns.max_obstacles
    J = 0.0
    viol = 0.0
    gap = 0.0
    on = buf.obs_on[:m].astype(bool)
    for k in range(N):
        out = fns.stage(
            buf.X[k], buf.U[k], buf.ref[k], buf.qw[k], buf.gamma, buf.wheel, buf.obs[k, :m].T,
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
    out = fns.terminal(buf.X[N], buf.ref[N], buf.qw[N], buf.obs[N, :m].T, buf.term)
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
    return TrajectoryEvaluation(J, viol, tv, gap)
