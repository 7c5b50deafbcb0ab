"""The C kernels of the structured SQP against dense linear algebra.

``omf_test_riccati`` solves one stage-structured KKT system by the Riccati recursion and
``omf_test_ipm_iteration`` does one Mehrotra predictor-corrector iteration of the
interior-point method on a given QP. Both are compared with the same quantities computed
with NumPy from the dense KKT matrix of the same problem, on random small problems
(horizons 1 to 5, three and four wheels, hard rows only and hard plus soft rows).
``omf_test_rows`` returns the rows the solver builds at a trajectory: the wheel-rate rows
(``|u_k - v_k| <= du_max``, mixed input-state rows of one stage) are checked against their
definition, and one interior-point iteration on the solver's own rows (wheel bounds, rate
rows, obstacles; a failed wheel) against the dense Newton system.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np
import pytest

from omnifault.control.build import build_library
from omnifault.control.codes import IntOption, IpmStat, RealOption, SolverStatus
from omnifault.control.native import load_library, work_size
from omnifault.control.problem import ocp_functions
from omnifault.model import RobotParams

NQ = 3
#: obstacle slots of the test libraries, per wheel count
SLOTS = {3: 2, 4: 1}
RTOL = 1e-9


@dataclass(frozen=True)
class Lib:
    lib: ctypes.CDLL
    nu: int
    M: int

    @property
    def nx(self) -> int:
        return NQ + self.nu

    @property
    def nz(self) -> int:
        return self.nx + self.nu

    @property
    def ns(self) -> int:
        """Rows per stage: wheel bounds (2 nu), obstacle slots (M), wheel-rate rows (2 nu)."""
        return 4 * self.nu + self.M

    @property
    def rate0(self) -> int:
        """First wheel-rate row of a stage."""
        return 2 * self.nu + self.M

    def rows(self, N: int) -> int:
        return N * self.ns + self.M + 1

    def work(self, N: int) -> tuple[np.ndarray, np.ndarray]:
        nd, ni = work_size(self.lib, N, self.nu, self.M)
        return np.zeros(nd), np.zeros(ni, dtype=np.int32)


@pytest.fixture(scope="module", params=sorted(SLOTS), ids=lambda nu: f"nu{nu}")
def clib(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Lib:
    nu = request.param
    fns = ocp_functions(RobotParams.regular(nu), SLOTS[nu])
    build = build_library(fns, tmp_path_factory.mktemp(f"cache{nu}"))
    return Lib(load_library(build.path), nu, SLOTS[nu])


def _p(a: np.ndarray) -> int:
    assert a.flags.c_contiguous
    return a.ctypes.data


# --- random structured problems and their dense form -------------------------------------------


@dataclass
class Stages:
    """Stage data of one problem (matrices as ordinary NumPy matrices)."""

    A: np.ndarray  # (N, nx, nx)
    B: np.ndarray  # (N, nx, nu)
    H: np.ndarray  # (N+1, nz, nz); stage N: the nx x nx block only
    g: np.ndarray  # (N+1, nz)
    e: np.ndarray  # (N, nx)

    @property
    def N(self) -> int:
        return self.A.shape[0]

    def column_major(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A, B, H in the solver's per-stage column-major storage."""
        cm = lambda M: np.ascontiguousarray(np.swapaxes(M, 1, 2))  # noqa: E731
        return cm(self.A), cm(self.B), cm(self.H)


def random_stages(rng: np.random.Generator, N: int, nx: int, nu: int) -> Stages:
    nz = nx + nu
    A = np.eye(nx) + 0.3 * rng.standard_normal((N, nx, nx))
    B = 0.5 * rng.standard_normal((N, nx, nu))
    H = np.zeros((N + 1, nz, nz))
    for k in range(N + 1):
        n = nz if k < N else nx
        L = rng.standard_normal((n, n))
        H[k, :n, :n] = L @ L.T / n + np.eye(n)
    g = rng.standard_normal((N + 1, nz))
    g[N, nx:] = 0.0
    return Stages(A, B, H, g, 0.1 * rng.standard_normal((N, nx)))


def free_index(N: int, nx: int, nu: int) -> np.ndarray:
    """Positions of the free variables (x_1..x_N, u_0..u_{N-1}) in the (N+1) nz layout: the
    initial state is fixed and the last stage has no input."""
    nz = nx + nu
    idx = []
    for k in range(N + 1):
        if k >= 1:
            idx += range(k * nz, k * nz + nx)
        if k < N:
            idx += range(k * nz + nx, (k + 1) * nz)
    return np.array(idx)


def dense(st: Stages, nx: int, nu: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hessian, gradient and dynamics matrix ``C`` over the free variables, ``C z`` being
    ``A_k x_k + B_k u_k - x_{k+1}`` (one block row per stage)."""
    N, nz = st.N, nx + nu
    n = (N + 1) * nz
    H = np.zeros((n, n))
    for k in range(N + 1):
        H[k * nz : (k + 1) * nz, k * nz : (k + 1) * nz] = st.H[k]
    C = np.zeros((N * nx, n))
    for k in range(N):
        r = slice(k * nx, (k + 1) * nx)
        C[r, k * nz : k * nz + nx] = st.A[k]
        C[r, k * nz + nx : (k + 1) * nz] = st.B[k]
        C[r, (k + 1) * nz : (k + 1) * nz + nx] = -np.eye(nx)
    f = free_index(N, nx, nu)
    return H[np.ix_(f, f)], st.g.reshape(-1)[f], C[:, f]


def rel_err(c: np.ndarray, d: np.ndarray) -> float:
    """Largest difference relative to the largest entry (at least 1)."""
    if c.size == 0 and d.size == 0:
        return 0.0
    return float(np.max(np.abs(c - d)) / max(1.0, float(np.max(np.abs(d)))))


# --- the Riccati recursion ---------------------------------------------------------------------


def c_riccati(clib: Lib, st: Stages) -> tuple[np.ndarray, np.ndarray]:
    N = st.N
    A, B, H = st.column_major()
    qt = np.ascontiguousarray(st.g)
    e = np.ascontiguousarray(st.e)
    dz = np.zeros((N + 1, clib.nz))
    dpi = np.zeros((N + 1, clib.nx))
    work, iwork = clib.work(N)
    code = clib.lib.omf_test_riccati(
        N, _p(A), _p(B), _p(H), _p(qt), _p(e), _p(dz), _p(dpi), _p(work), _p(iwork)
    )
    assert code == 0
    return dz, dpi


def dense_riccati(st: Stages, nx: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """``[H C^T; C 0] [dz; pi] = [-g; -e]``; returns dz in the (N+1) nz layout and pi."""
    Hd, gd, C = dense(st, nx, nu)
    nf, nc = Hd.shape[0], C.shape[0]
    K = np.block([[Hd, C.T], [C, np.zeros((nc, nc))]])
    sol = np.linalg.solve(K, np.concatenate([-gd, -st.e.reshape(-1)]))
    dz = np.zeros((st.N + 1) * (nx + nu))
    dz[free_index(st.N, nx, nu)] = sol[:nf]
    pi = np.vstack([np.zeros(nx), sol[nf:].reshape(st.N, nx)])
    return dz.reshape(st.N + 1, nx + nu), pi


@pytest.mark.parametrize("N", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_riccati_solves_the_kkt_system(clib: Lib, N: int, seed: int) -> None:
    st = random_stages(np.random.default_rng([seed, N, clib.nu]), N, clib.nx, clib.nu)
    dz, dpi = c_riccati(clib, st)
    dz_d, pi_d = dense_riccati(st, clib.nx, clib.nu)
    assert rel_err(dz, dz_d) < RTOL
    assert rel_err(dpi, pi_d) < RTOL
    # the step satisfies the dynamics: dx_{k+1} = A dx_k + B du_k + e_k
    nx = clib.nx
    for k in range(N):
        pred = st.A[k] @ dz[k, :nx] + st.B[k] @ dz[k, nx:] + st.e[k]
        np.testing.assert_allclose(dz[k + 1, :nx], pred, rtol=0, atol=1e-12)


def test_dense_reference_detects_a_wrong_sign(clib: Lib) -> None:
    """The comparison is sharp: one input-matrix entry with the wrong sign on the dense side
    makes it fail by orders of magnitude."""
    st = random_stages(np.random.default_rng(7), 3, clib.nx, clib.nu)
    dz, dpi = c_riccati(clib, st)
    st.B[1, 0, 0] *= -1.0
    dz_d, pi_d = dense_riccati(st, clib.nx, clib.nu)
    assert max(rel_err(dz, dz_d), rel_err(dpi, pi_d)) > 1e-3


def test_riccati_refuses_bad_dimensions(clib: Lib) -> None:
    z = np.zeros(1)
    assert clib.lib.omf_test_riccati(0, *([_p(z)] * 9)) == SolverStatus.BADDIMS


def test_riccati_reports_an_indefinite_system(clib: Lib) -> None:
    st = random_stages(np.random.default_rng(3), 2, clib.nx, clib.nu)
    st.H[0, clib.nx :, clib.nx :] = -100.0 * np.eye(clib.nu)
    A, B, H = st.column_major()
    work, iwork = clib.work(2)
    dz, dpi = np.zeros((3, clib.nz)), np.zeros((3, clib.nx))
    code = clib.lib.omf_test_riccati(
        2, _p(A), _p(B), _p(H), _p(st.g), _p(st.e), _p(dz), _p(dpi), _p(work), _p(iwork)
    )
    assert code == SolverStatus.QPFAIL


# --- one interior-point iteration ----------------------------------------------------------------


@dataclass
class QP:
    st: Stages
    G: np.ndarray  # (R, nz) row coefficients on the row's own stage
    cv: np.ndarray  # (R,) row values at dz = 0
    mask: np.ndarray  # (R,) 0 off, 1 hard, 2 soft
    rho: float
    dz: np.ndarray  # iterate
    pi: np.ndarray
    t: np.ndarray
    lam: np.ndarray
    s: np.ndarray
    sig: np.ndarray


def row_stage(clib: Lib, N: int) -> np.ndarray:
    return np.minimum(np.arange(clib.rows(N)) // clib.ns, N)


def random_qp(clib: Lib, rng: np.random.Generator, N: int, soft: bool) -> QP:
    nx, nu, nz = clib.nx, clib.nu, clib.nz
    st = random_stages(rng, N, nx, nu)
    R = clib.rows(N)
    stage = row_stage(clib, N)
    G = rng.standard_normal((R, nz)) * (rng.random((R, nz)) < 0.6)
    G[stage == 0, :nx] = 0.0  # the initial state is fixed
    G[stage == N, nx:] = 0.0  # the last stage has no input
    mask = rng.choice([0, 1, 1, 1], size=R)
    if soft:
        mask[rng.random(R) < 0.4] = 2
    mask[np.abs(G).sum(axis=1) == 0] = 0
    dz = 0.1 * rng.standard_normal((N + 1, nz))
    dz[0, :nx] = 0.0
    dz[N, nx:] = 0.0
    rho = 5.0
    lam = rng.uniform(0.2, 2.0, R)
    lam[mask == 2] = rng.uniform(0.2, 0.8 * rho, int((mask == 2).sum()))
    return QP(
        st=st,
        G=G,
        cv=rng.standard_normal(R),
        mask=mask.astype(np.int32),
        rho=rho,
        dz=dz,
        pi=0.3 * rng.standard_normal((N + 1, nx)),
        t=rng.uniform(0.2, 2.0, R),
        lam=lam,
        s=rng.uniform(0.2, 2.0, R),
        sig=rng.uniform(0.2, 2.0, R),
    )


def c_ipm_iteration(clib: Lib, qp: QP, frac: float) -> dict[str, np.ndarray]:
    N, R = qp.st.N, clib.rows(qp.st.N)
    A, B, H = qp.st.column_major()
    dopt = np.zeros(len(RealOption))
    dopt[RealOption.FRAC_BOUNDARY] = frac
    it = {k: np.array(getattr(qp, k), dtype=float) for k in ("dz", "pi", "t", "lam", "s", "sig")}
    step = np.zeros((N + 1) * (clib.nz + clib.nx) + 4 * R)
    stats = np.zeros(len(IpmStat))
    work, iwork = clib.work(N)
    code = clib.lib.omf_test_ipm_iteration(
        N, _p(dopt), qp.rho, _p(A), _p(B), _p(H), _p(qp.st.g), _p(qp.st.e), _p(qp.G),
        _p(qp.cv), _p(qp.mask), *(_p(it[k]) for k in ("dz", "pi", "t", "lam", "s", "sig")),
        _p(step), _p(stats), _p(work), _p(iwork),
    )  # fmt: skip
    assert code == 0
    n1, n2 = (N + 1) * clib.nz, (N + 1) * (clib.nz + clib.nx)
    out = {f"new_{k}": v for k, v in it.items()}
    out["ddz"] = step[:n1].reshape(N + 1, clib.nz)
    out["dpi"] = step[n1:n2].reshape(N + 1, clib.nx)
    for j, k in enumerate(("dt", "dlam", "ds", "dsig")):
        out[k] = step[n2 + j * R : n2 + (j + 1) * R]
    out["stats"] = stats
    return out


def dense_ipm_iteration(clib: Lib, qp: QP, frac: float) -> dict[str, np.ndarray]:
    """The same iteration from the full (unreduced) Newton system of the QP's optimality
    conditions, solved densely:

    ``H dz + C^T dpi - G^T dlam = -rd``, ``C dz = -dyn``, ``G dz - dt + ds = -rp``,
    ``dlam + dsig = rs`` (soft rows), ``lam dt + t dlam = rc1``, ``sig ds + s dsig = rc2``.
    """
    st, N = qp.st, qp.st.N
    nx, nu, nz = clib.nx, clib.nu, clib.nz
    f = free_index(N, nx, nu)
    Hd, gd, C = dense(st, nx, nu)
    R = clib.rows(N)
    stage = row_stage(clib, N)
    Gfull = np.zeros((R, (N + 1) * nz))
    for i in range(R):
        Gfull[i, stage[i] * nz : (stage[i] + 1) * nz] = qp.G[i]
    act = np.flatnonzero(qp.mask > 0)
    sft = qp.mask[act] == 2
    G = Gfull[np.ix_(act, f)]
    z = qp.dz.reshape(-1)[f]
    pi = qp.pi[1:].reshape(-1)
    t, lam, s, sig = (getattr(qp, k)[act] for k in ("t", "lam", "s", "sig"))
    s, sig = np.where(sft, s, 0.0), np.where(sft, sig, 0.0)
    # residuals of the optimality conditions
    neg_dyn = -(C @ z) - st.e.reshape(-1)  # the step must satisfy C dz = -(C z + gap)
    rd = Hd @ z + gd + C.T @ pi - G.T @ lam
    rp = qp.cv[act] + G @ z - t + s
    rs = qp.rho - lam - sig
    ncomp = act.size + int(sft.sum())
    mu = (lam @ t + sig @ s) / ncomp if ncomp else 0.0
    res_p = max(np.abs(neg_dyn).max(initial=0.0), np.abs(rp).max(initial=0.0))
    res_d = float(np.abs(rd).max(initial=0.0))

    nf, nc, na, ns_ = f.size, C.shape[0], act.size, int(sft.sum())
    si = np.flatnonzero(sft)  # soft rows among the active ones
    n = nf + nc + 2 * na + 2 * ns_
    iz, ip, it_, il = 0, nf, nf + nc, nf + nc + na
    is_, ig = nf + nc + 2 * na, nf + nc + 2 * na + ns_
    K = np.zeros((n, n))
    K[iz:ip, iz:ip] = Hd
    K[iz:ip, ip:it_] = C.T
    K[iz:ip, il:is_] = -G.T
    K[ip:it_, iz:ip] = C
    K[it_ : it_ + na, iz:ip] = G  # primal rows
    K[it_ : it_ + na, it_:il] = -np.eye(na)
    K[it_ + si, is_ + np.arange(ns_)] = 1.0
    K[il : il + na, it_:il] = np.diag(lam)  # complementarity lam t
    K[il : il + na, il:is_] = np.diag(t)
    K[is_ : is_ + ns_, is_:ig] = np.diag(sig[si])  # complementarity sig s
    K[is_ : is_ + ns_, ig:] = np.diag(s[si])
    K[ig + np.arange(ns_), il + si] = 1.0  # dlam + dsig = rs
    K[ig:, ig:] = np.eye(ns_)

    def solve(rc1: np.ndarray, rc2: np.ndarray) -> tuple[np.ndarray, ...]:
        rhs = np.concatenate([-rd, neg_dyn, -rp, rc1, rc2[si], rs[si]])
        x = np.linalg.solve(K, rhs)
        ds, dsig = np.zeros(na), np.zeros(na)
        ds[si], dsig[si] = x[is_:ig], x[ig:]
        return x[iz:ip], x[ip:it_], x[it_:il], x[il:is_], ds, dsig

    def max_step(v: np.ndarray, dv: np.ndarray) -> float:
        neg = dv < 0
        return float(min(1.0, np.min(-v[neg] / dv[neg], initial=1.0)))

    def steps(dt, dl, ds, dsg) -> tuple[float, float]:  # type: ignore[no-untyped-def]
        ap = min(max_step(t, dt), max_step(s[si], ds[si]))
        ad = min(max_step(lam, dl), max_step(sig[si], dsg[si]))
        return ap, ad

    aff = solve(-lam * t, -sig * s)
    ap, ad = steps(*aff[2:])
    _, _, dt_a, dl_a, ds_a, dsg_a = aff
    mu_aff = ((lam + ad * dl_a) @ (t + ap * dt_a) + (sig + ad * dsg_a) @ (s + ap * ds_a)) / ncomp
    sigma = (mu_aff / mu) ** 3
    cor = solve(-lam * t + sigma * mu - dl_a * dt_a, -sig * s + sigma * mu - dsg_a * ds_a)
    ap, ad = steps(*cor[2:])
    alpha_p, alpha_d = min(1.0, frac * ap), min(1.0, frac * ad)
    ddz_f, dpi_f, dt, dl, ds, dsg = cor
    ddz = np.zeros((N + 1) * nz)
    ddz[f] = ddz_f
    out: dict[str, np.ndarray] = {
        "ddz": ddz.reshape(N + 1, nz),
        "dpi": np.vstack([np.zeros(nx), dpi_f.reshape(N, nx)]),
        "act": act,
        "soft": act[sft],
        "stats": np.array([mu, res_p, res_d, sigma, alpha_p, alpha_d]),
    }
    for name, d, full in (("dt", dt, qp.t), ("dlam", dl, qp.lam), ("ds", ds, qp.s),
                          ("dsig", dsg, qp.sig)):  # fmt: skip
        out[name] = d
        a = alpha_p if name in ("dt", "ds") else alpha_d
        new = full.astype(float).copy()
        new[act] += a * d
        out[f"new_{name[1:]}"] = new
    out["new_dz"] = qp.dz + alpha_p * out["ddz"]
    out["new_pi"] = qp.pi + alpha_d * out["dpi"]
    return out


@pytest.mark.parametrize("soft", [False, True], ids=["hard", "soft"])
@pytest.mark.parametrize("N", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ipm_iteration_matches_the_dense_newton_steps(
    clib: Lib, N: int, seed: int, soft: bool
) -> None:
    qp = random_qp(clib, np.random.default_rng([seed, N, clib.nu, soft]), N, soft)
    if soft:
        assert (qp.mask == 2).any()
    else:
        assert not (qp.mask == 2).any()
    frac = 0.995
    c = c_ipm_iteration(clib, qp, frac)
    d = dense_ipm_iteration(clib, qp, frac)
    act, sft = d["act"], d["soft"]
    # residuals, complementarity, centring and step lengths
    np.testing.assert_allclose(c["stats"], d["stats"], rtol=RTOL, atol=1e-12)
    # primal and dual steps
    assert rel_err(c["ddz"], d["ddz"]) < RTOL
    assert rel_err(c["dpi"][1:], d["dpi"][1:]) < RTOL
    assert rel_err(c["dt"][act], d["dt"]) < RTOL
    assert rel_err(c["dlam"][act], d["dlam"]) < RTOL
    pos = np.searchsorted(act, sft)
    assert rel_err(c["ds"][sft], d["ds"][pos]) < RTOL
    assert rel_err(c["dsig"][sft], d["dsig"][pos]) < RTOL
    # the new iterate (inactive rows untouched)
    for k in ("dz", "pi", "t", "lam"):
        assert rel_err(c[f"new_{k}"], d[f"new_{k}"]) < RTOL, k
    for k in ("s", "sig"):
        assert rel_err(c[f"new_{k}"][sft], d[f"new_{k}"][sft]) < RTOL, k
    assert np.all(c["new_t"][act] > 0) and np.all(c["new_lam"][act] > 0)


def test_ipm_iteration_uses_the_fraction_to_the_boundary(clib: Lib) -> None:
    qp = random_qp(clib, np.random.default_rng(11), 3, True)
    a = c_ipm_iteration(clib, qp, 0.995)["stats"]
    b = c_ipm_iteration(clib, qp, 0.9)["stats"]
    for i in (IpmStat.ALPHA_P, IpmStat.ALPHA_D):
        if a[i] < 1.0:
            assert b[i] == pytest.approx(a[i] * 0.9 / 0.995, rel=1e-12)


def test_ipm_dense_reference_detects_a_wrong_sign(clib: Lib) -> None:
    qp = random_qp(clib, np.random.default_rng(5), 3, True)
    c = c_ipm_iteration(clib, qp, 0.995)
    qp.cv[np.flatnonzero(qp.mask)[0]] *= -1.0
    d = dense_ipm_iteration(clib, qp, 0.995)
    assert rel_err(c["ddz"], d["ddz"]) > 1e-3


# --- the rows the solver builds: the wheel-rate limit ---------------------------------------------

UMAX = 20.0


def c_rows(
    clib: Lib, X: np.ndarray, U: np.ndarray, fixed: np.ndarray, rate_on: bool, du_max: float,
    obs: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``G (R, nz), cv (R,), rmask (R,)`` of ``omf_test_rows`` at ``(X, U)``; obstacle slots
    at ``obs`` (M, 3) at every stage or (N+1, M, 3) per stage, all enabled, or all disabled
    when None."""
    N, nu, M = U.shape[0], clib.nu, clib.M
    iopt = np.zeros(len(IntOption), dtype=np.int32)
    iopt[IntOption.N], iopt[IntOption.NU], iopt[IntOption.M] = N, nu, M
    iopt[IntOption.RATE_ON] = int(rate_on)
    dopt = np.zeros(len(RealOption))
    dopt[RealOption.DT], dopt[RealOption.UMAX], dopt[RealOption.DU_MAX] = 0.1, UMAX, du_max
    dopt[RealOption.RW], dopt[RealOption.RDW] = 1e-3, 1e-2
    ref, qw = np.zeros((N + 1, 3)), np.ones((N + 1, 3))
    gamma, offset = np.ones(nu), np.zeros(nu)
    o = np.full((N + 1, max(M, 1), 3), 1e4)
    if obs is not None:
        o[:] = obs
    on = np.full(max(M, 1), 0 if obs is None else 1, dtype=np.int32)
    fx = np.ascontiguousarray(fixed, dtype=np.int32)
    term = np.zeros(3)
    Xc, Uc = np.ascontiguousarray(X, dtype=float), np.ascontiguousarray(U, dtype=float)
    x0 = Xc[0].copy()
    R = clib.rows(N)
    G, cv, mask = np.zeros((R, clib.nz)), np.zeros(R), np.zeros(R, dtype=np.int32)
    work, iwork = clib.work(N)
    args = (iopt, dopt, x0, ref, qw, gamma, offset, o, on, fx, term, Xc, Uc, G, cv, mask,
            work, iwork)  # fmt: skip
    assert clib.lib.omf_test_rows(*(_p(a) for a in args)) == 0
    return G, cv, mask


def random_trajectory(
    clib: Lib, rng: np.random.Generator, N: int
) -> tuple[np.ndarray, np.ndarray]:
    X = rng.uniform(-1.0, 1.0, (N + 1, clib.nx))
    X[:, NQ:] *= UMAX
    return X, rng.uniform(-UMAX, UMAX, (N, clib.nu))


@pytest.mark.parametrize("N", [1, 2, 5])
@pytest.mark.parametrize("seed", [0, 1])
def test_rate_rows_bound_u_minus_the_previous_command(clib: Lib, N: int, seed: int) -> None:
    """Stage k has the hard rows ``+-(u_k - v_k) + du_max >= 0`` with coefficients on its own
    u and v (v_0, the applied command, is fixed: only u at k = 0); a failed wheel has none;
    without the limit they are disabled and every other row is as before."""
    rng = np.random.default_rng([seed, N, clib.nu])
    X, U = random_trajectory(clib, rng, N)
    fixed = np.zeros(clib.nu, dtype=np.int32)
    fixed[seed % clib.nu] = 1
    du = 2.5
    G, cv, mask = c_rows(clib, X, U, fixed, True, du)
    G0, cv0, mask0 = c_rows(clib, X, U, fixed, False, du)
    nx, nu, ns, r0 = clib.nx, clib.nu, clib.ns, clib.rate0
    expect_G = np.zeros_like(G)
    expect_cv = np.zeros_like(cv)
    expect_mask = np.zeros_like(mask)
    for k in range(N):
        for j in range(nu):
            if fixed[j]:
                continue
            for half, sgn in ((0, 1.0), (1, -1.0)):
                i = k * ns + r0 + half * nu + j
                expect_mask[i] = 1
                expect_G[i, nx + j] = sgn
                if k >= 1:
                    expect_G[i, NQ + j] = -sgn
                expect_cv[i] = sgn * (U[k, j] - X[k, NQ + j]) + du
    rate = np.zeros(clib.rows(N), dtype=bool)
    for k in range(N):
        rate[k * ns + r0 : (k + 1) * ns] = True
    np.testing.assert_array_equal(mask[rate], expect_mask[rate])
    np.testing.assert_array_equal(G[rate], expect_G[rate])
    np.testing.assert_allclose(cv[rate], expect_cv[rate], rtol=0, atol=1e-12)
    assert not mask0[rate].any()
    np.testing.assert_array_equal(mask[~rate], mask0[~rate])
    np.testing.assert_array_equal(G[~rate], G0[~rate])
    np.testing.assert_array_equal(cv[~rate], cv0[~rate])
    # the wheel-bound rows of a working wheel are on: the rate rows come in addition
    assert mask[: 2 * nu].sum() == 2 * (nu - 1)


def solver_rows_qp(clib: Lib, rng: np.random.Generator, N: int) -> QP:
    """A QP with random stages and the solver's own rows at a random trajectory: wheel
    bounds, wheel-rate rows (one wheel failed), obstacle slots near the path (soft)."""
    X, U = random_trajectory(clib, rng, N)
    fixed = np.zeros(clib.nu, dtype=np.int32)
    fixed[-1] = 1
    obs = None
    if clib.M:  # moving slots: near the path at every stage, their radii growing
        near = rng.integers(0, N + 1, (N + 1, clib.M))
        obs = np.stack([X[near, 0] + 0.1, X[near, 1], 0.5 + 0.01 * np.arange(N + 1)[:, None]
                        + np.zeros((1, clib.M))], axis=2)  # fmt: skip
    G, cv, mask = c_rows(clib, X, U, fixed, True, 2.5, obs)
    qp = random_qp(clib, rng, N, soft=False)
    qp.G, qp.cv, qp.mask = G, cv, mask
    qp.lam[mask == 2] = rng.uniform(0.2, 0.8 * qp.rho, int((mask == 2).sum()))
    return qp


@pytest.mark.parametrize("N", [1, 2, 3, 5])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ipm_iteration_on_the_solver_rows_matches_the_dense_newton_steps(
    clib: Lib, N: int, seed: int
) -> None:
    qp = solver_rows_qp(clib, np.random.default_rng([seed, N, clib.nu, 7]), N)
    r0, ns, nu = clib.rate0, clib.ns, clib.nu
    assert all(qp.mask[k * ns + r0 : k * ns + r0 + nu - 1].all() for k in range(N))
    c = c_ipm_iteration(clib, qp, 0.995)
    d = dense_ipm_iteration(clib, qp, 0.995)
    act = d["act"]
    np.testing.assert_allclose(c["stats"], d["stats"], rtol=RTOL, atol=1e-12)
    assert rel_err(c["ddz"], d["ddz"]) < RTOL
    assert rel_err(c["dpi"][1:], d["dpi"][1:]) < RTOL
    assert rel_err(c["dt"][act], d["dt"]) < RTOL
    assert rel_err(c["dlam"][act], d["dlam"]) < RTOL
    for k in ("dz", "pi", "t", "lam"):
        assert rel_err(c[f"new_{k}"], d[f"new_{k}"]) < RTOL, k


def test_dense_reference_sees_the_state_part_of_a_rate_row(clib: Lib) -> None:
    """The comparison is sharp for the new rows: dropping the previous-command coefficient
    of one rate row (treating it as a plain input bound) on the dense side is detected."""
    N = 3
    qp = solver_rows_qp(clib, np.random.default_rng(13), N)
    c = c_ipm_iteration(clib, qp, 0.995)
    i = clib.ns + clib.rate0  # stage 1, lower rate row of wheel 1
    assert qp.mask[i] == 1 and qp.G[i, NQ] == -1.0
    qp.G[i, NQ] = 0.0
    d = dense_ipm_iteration(clib, qp, 0.995)
    assert rel_err(c["ddz"], d["ddz"]) > 1e-6


def test_obstacle_rows_take_the_slots_of_their_stage(clib: Lib) -> None:
    """Per-stage obstacle parameters reach the rows of their stage: with slot m of stage k at
    ``o_km`` and radius ``R_km`` (each stage different), the soft row of stage k >= 1 is
    ``|p_k - o_km| - R_km`` with the unit gradient of the distance on the position, stage 0
    has none, and the terminal rows use stage N's slots; checked against the values by hand."""
    if not clib.M:
        pytest.skip("no obstacle slots")
    N, M, nx, ns = 4, clib.M, clib.nx, clib.ns
    rng = np.random.default_rng(5)
    X, U = random_trajectory(clib, rng, N)
    obs = np.empty((N + 1, M, 3))
    for k in range(N + 1):
        for m in range(M):
            obs[k, m] = (0.3 * k - 0.2 * m, 0.1 * m - 0.25 * k, 0.2 + 0.05 * k + 0.01 * m)
    fixed = np.zeros(clib.nu, dtype=np.int32)
    G, cv, mask = c_rows(clib, X, U, fixed, False, 1.0, obs)
    for k in range(N + 1):
        for m in range(M):
            i = k * ns + 2 * clib.nu + m if k < N else N * ns + m
            d = X[k, :2] - obs[k, m, :2]
            dist = float(np.hypot(*d))
            if k == 0:
                assert mask[i] == 0
                continue
            assert mask[i] == 2
            assert cv[i] == pytest.approx(dist - obs[k, m, 2], abs=1e-9)
            np.testing.assert_allclose(G[i, :2], d / dist, atol=1e-9)
            assert not G[i, 2:nx].any()
    # the same slots at every stage give the rows of stage 1 everywhere (the static case)
    G1, cv1, _ = c_rows(clib, X, U, fixed, False, 1.0, obs[1])
    for k in range(1, N):
        i = k * ns + 2 * clib.nu
        d = X[k, :2] - obs[1, :, :2]
        np.testing.assert_allclose(cv1[i : i + M], np.hypot(d[:, 0], d[:, 1]) - obs[1, :, 2],
                                   atol=1e-9)  # fmt: skip
