"""Compiled CasADi functions of the EKF equations (built once per geometry, stepped cheaply).

Every filter in this package has the state ``x = [x, y, phi, g, o]``: the pose and the two fault
parameters of *one* wheel (selected by a one-hot vector ``s``; ``s = 0`` leaves them unused). The
actual wheel speeds are::

    a = base_gamma * omega + base_offset          for the wheels not selected
    a_j = g * omega_j + o                         for the selected wheel j

and the pose is propagated with the project's exact discretisation
(:attr:`omnifault.model.CasadiKinematics.step_jacobians`), whose Jacobians give ``F`` (the
``g, o`` columns by the chain rule through ``a``) and the noise gain ``G = dq'/da`` for
``Q = G diag(wheel_var) G^T``.

The functions take one packed input vector and return one packed output vector, and are called
through CasADi's buffer interface (:mod:`omnifault.estimation._packed`, no argument conversion):
one bank step of four hypotheses costs a few tens of microseconds of evaluation.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca

from omnifault.estimation._packed import Compiled, Layout
from omnifault.model import RobotParams, casadi_kinematics

NX = 5  #: filter state size: pose (3) + gamma + offset of one wheel
LOG_2PI = math.log(2.0 * math.pi)


def chol3_inv(S: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Inverse and log-determinant of a 3x3 SPD matrix through its Cholesky factor."""
    l11 = ca.sqrt(S[0, 0])
    l21 = S[1, 0] / l11
    l31 = S[2, 0] / l11
    l22 = ca.sqrt(S[1, 1] - l21**2)
    l32 = (S[2, 1] - l31 * l21) / l22
    l33 = ca.sqrt(S[2, 2] - l31**2 - l32**2)
    # inverse of the lower-triangular factor
    m11 = 1 / l11
    m22 = 1 / l22
    m33 = 1 / l33
    m21 = -l21 * m11 / l22
    m32 = -l32 * m22 / l33
    m31 = -(l31 * m11 + l32 * m21) / l33
    Li = ca.vertcat(ca.horzcat(m11, 0, 0), ca.horzcat(m21, m22, 0), ca.horzcat(m31, m32, m33))
    Sinv = ca.mtimes(Li.T, Li)
    logdet = 2 * (ca.log(l11) + ca.log(l22) + ca.log(l33))
    return Sinv, logdet


def _sym(M: ca.SX) -> ca.SX:
    return 0.5 * (M + M.T)


def _nominal_calibration(n: int) -> tuple[ca.DM, ca.DM, ca.DM]:
    """``(wheel_scale, yaw_scale, covariance)`` of a robot exactly as modelled."""
    return ca.DM.ones(n), ca.DM.ones(1), ca.DM.zeros(n + 1, n + 1)


def _predict_sym(
    kin: ca.Function,
    n: int,
    x: ca.SX,
    P: ca.SX,
    omega: ca.SX,
    g: ca.SX,
    o: ca.SX,
    s: ca.SX,
    qw: ca.SX,
    qfloor: ca.SX,
    qth: ca.SX,
    dt: ca.SX,
    cal: tuple[ca.SX | ca.DM, ca.SX | ca.DM, ca.SX | ca.DM],
    mix: ca.SX | None = None,
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """Prediction of one filter: ``(x_pred, P_pred, F, Q, actual wheel speeds)``.

    ``mix`` (n x n, more than three wheels) is the filter's failed-wheel model
    (:func:`omnifault.model.wheel_mix`): the kinematics see ``mix a``, and the returned wheel
    speeds are those.

    ``kin`` is :attr:`omnifault.model.CasadiKinematics.calibrated_jacobians`; ``cal`` the
    calibration in force ``(wheel_scale (n), yaw_scale, its covariance (n+1, n+1))``, taken as
    known, its uncertainty added to the process noise ``C Pcal C^T``.
    """
    base = g * omega + o
    a = base + s * (x[3] * omega + x[4] - base)
    k, b, Pcal = cal
    if mix is not None:
        a = ca.mtimes(mix, a)
    qn, Jq, Ja, C = kin(x[0:3], a, k, b, dt)
    if mix is not None:
        Ja = ca.mtimes(Ja, mix)  # d q_next / d (unmixed speeds)
    xn = ca.vertcat(qn, x[3], x[4])
    top = ca.horzcat(Jq, ca.mtimes(Ja, s * omega), ca.mtimes(Ja, s))
    F = ca.vertcat(top, ca.horzcat(ca.DM.zeros(2, 3), ca.DM.eye(2)))
    Qq = ca.mtimes([Ja, ca.diag(qw), Ja.T]) + ca.diag(qfloor) + ca.mtimes([C, Pcal, C.T])
    Qth = ca.diag(qth) * ca.sum1(s)
    Q = ca.diagcat(Qq, Qth)
    Pn = _sym(ca.mtimes([F, P, F.T]) + Q)
    return xn, Pn, F, Q, a


def _update_sym(
    xn: ca.SX, Pn: ca.SX, z: ca.SX, r2: ca.SX
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """Joseph-form update with the pose measurement: ``(x, P, innovation, S, NIS, loglik)``."""
    e = z - xn[0:3]
    e = ca.vertcat(e[0], e[1], ca.atan2(ca.sin(e[2]), ca.cos(e[2])))
    R = ca.diag(r2)
    S = _sym(Pn[0:3, 0:3] + R)
    Sinv, logdet = chol3_inv(S)
    K = ca.mtimes(Pn[:, 0:3], Sinv)
    Hm = ca.horzcat(ca.DM.eye(3), ca.DM.zeros(3, NX - 3))
    IKH = ca.DM.eye(NX) - ca.mtimes(K, Hm)
    Pu = _sym(ca.mtimes([IKH, Pn, IKH.T]) + ca.mtimes([K, R, K.T]))
    xu = xn + ca.mtimes(K, e)
    nis = ca.mtimes([e.T, Sinv, e])
    ll = -0.5 * (nis + logdet + 3 * LOG_2PI)
    return xu, Pu, e, S, nis, ll


def _common_inputs(n: int, H: int) -> list[tuple[str, int, int]]:
    return [
        ("X", NX, H),
        ("P", NX * NX, H),
        ("omega", n, 1),
        ("G", n, H),
        ("O", n, H),
        ("Sel", n, H),
        ("qw", n, 1),
        ("qfloor", 3, 1),
        ("qth", 2, H),
        ("dt", 1, 1),
    ]


def mixes(n: int) -> bool:
    """The filters of an ``n``-wheel base take a wheel mix (an input ``Mix (n^2, H)``): more
    than three wheels. Three wheels need none, and their functions are as before it existed."""
    return n > 3


def _mix_of(a: dict[str, ca.SX], n: int, h: int) -> ca.SX | None:
    return ca.reshape(a["Mix"][:, h], n, n) if "Mix" in a else None


def _separations_sym(
    kin: ca.Function,
    n: int,
    H: int,
    a: dict[str, ca.SX],
    act: list[ca.SX],
    S_all: list[ca.SX],
) -> tuple[list[ca.SX], list[ca.SX]]:
    """``(SEP, LSEP)`` of every hypothesis from the decided one (see :func:`bank_function`).

    ``a`` are the bank's input blocks, ``act`` every filter's actual wheel speeds and ``S_all``
    its innovation covariance (vectorised) of this step.
    """
    # from the decided hypothesis' state, with the current command
    ref = a["ref"]
    Xref = ca.mtimes(a["X"], ref)
    a_ref = ca.mtimes(ca.horzcat(*act), ref)
    S_ref = ca.reshape(ca.mtimes(ca.horzcat(*S_all), ref), 3, 3)
    Sinv, logdet_ref = chol3_inv(S_ref)
    k, b = a["kcal"], a["bcal"]
    q_ref_next = kin(Xref[0:3], a_ref, k, b, a["dt"])[0]
    sep, lsep = [], []
    for h in range(H):
        a_nom = a["Gnom"][:, h] * a["omega"] + a["Onom"][:, h]
        mix = _mix_of(a, n, h)
        if mix is not None:
            a_nom = ca.mtimes(mix, a_nom)
        qh, _Jq, Ja, _C = kin(Xref[0:3], a_nom, k, b, a["dt"])
        if mix is not None:
            Ja = ca.mtimes(Ja, mix)
        d = qh - q_ref_next
        d = ca.vertcat(d[0], d[1], ca.atan2(ca.sin(d[2]), ca.cos(d[2])))
        quad = ca.mtimes([d.T, Sinv, d])
        # a freshly started hypothesis h also spreads its prediction by its parameter prior
        s_h = a["Sel"][:, h]
        B = ca.horzcat(ca.mtimes(Ja, s_h * a["omega"]), ca.mtimes(Ja, s_h))
        S_h = S_ref + ca.mtimes([B, ca.diag(a["thvar"]), B.T])
        _Sh_inv, logdet_h = chol3_inv(_sym(S_h))
        tr = ca.trace(ca.mtimes(Sinv, S_h))
        sep.append(0.5 * (tr - 3 + quad + logdet_ref - logdet_h))
        lsep.append(0.5 * quad)
    return sep, lsep


@lru_cache(maxsize=32)
def bank_function(params: RobotParams, H: int) -> Compiled:
    """One predict + update step of a bank of ``H`` filters, plus the per-hypothesis separation.

    Packed inputs: ``X (5,H), P (25,H), omega (n), G, O, Sel (n,H)`` (base fault vectors and the
    one-hot estimated wheel of each hypothesis), ``qw (n)`` wheel-speed variances, ``qfloor (3)``,
    ``qth (2,H)`` random-walk variances of ``g, o`` per sample, ``dt``, ``z (3)``, ``r2 (3)``
    measurement variances, ``ref (H)`` one-hot decided hypothesis, ``Gnom, Onom (n,H)`` nominal
    fault vectors of each hypothesis (its parameters at their prior mean) for the separation,
    ``thvar (2)`` prior variances of ``g, o``, ``rel`` the relative wheel-speed error: the
    wheel-speed variances in force are ``qw + (rel * omega)^2``; ``kcal (n)``, ``bcal`` and
    ``Pcal ((n+1)^2)`` the calibration in force (wheel scales, yaw scale, their covariance),
    shared by every filter (:mod:`omnifault.estimation.calibration`).

    Packed outputs: predicted ``Xp, Pp``, updated ``Xu, Pu``, innovations ``E (3,H)``,
    ``S (9,H)``, ``NIS, LL (1,H)``, ``SEP (1,H)``: the KL divergence [nats]
    ``KL(p_h || p_ref)`` of the measurement predicted by a freshly started hypothesis ``h``
    (nominal mean, parameter prior) from the one predicted by the decided hypothesis, both from
    the decided state with the current command, and ``LSEP (1,H)``: the mean part alone
    ``1/2 d^T S^-1 d`` (what a wheel locked at the prior mean would show).
    """
    n = params.n_wheels
    kin = casadi_kinematics(params).calibrated_jacobians
    inp = Layout.of(
        _common_inputs(n, H)
        + [("z", 3, 1), ("r2", 3, 1), ("ref", H, 1), ("Gnom", n, H), ("Onom", n, H),
           ("thvar", 2, 1), ("rel", 1, 1), ("kcal", n, 1), ("bcal", 1, 1),
           ("Pcal", (n + 1) ** 2, 1)]
        + ([("Mix", n * n, H)] if mixes(n) else [])
    )
    v = ca.SX.sym("inp", inp.size)
    a = inp.symbols(v)
    # model error: process noise proportional to the commanded speeds
    rel_w = a["rel"] * a["omega"]
    qw = a["qw"] + rel_w * rel_w
    outs: dict[str, list[ca.SX]] = {k: [] for k in ["Xp", "Pp", "Xu", "Pu", "E", "S", "NIS", "LL"]}
    act = []
    cal = (a["kcal"], a["bcal"], _sym(ca.reshape(a["Pcal"], n + 1, n + 1)))
    for h in range(H):
        x = a["X"][:, h]
        P = ca.reshape(a["P"][:, h], NX, NX)
        xn, Pn, _F, _Q, ah = _predict_sym(
            kin, n, x, P, a["omega"], a["G"][:, h], a["O"][:, h], a["Sel"][:, h], qw,
            a["qfloor"], a["qth"][:, h], a["dt"], cal, _mix_of(a, n, h),
        )
        xu, Pu, e, S, nis, ll = _update_sym(xn, Pn, a["z"], a["r2"])
        for key, val in zip(
            ["Xp", "Pp", "Xu", "Pu", "E", "S", "NIS", "LL"],
            [xn, ca.vec(Pn), xu, ca.vec(Pu), e, ca.vec(S), nis, ll],
            strict=True,
        ):
            outs[key].append(val)
        act.append(ah)
    sep, lsep = _separations_sym(kin, n, H, a, act, outs["S"])
    blocks = [
        ("Xp", NX, H),
        ("Pp", NX * NX, H),
        ("Xu", NX, H),
        ("Pu", NX * NX, H),
        ("E", 3, H),
        ("S", 9, H),
        ("NIS", 1, H),
        ("LL", 1, H),
        ("SEP", 1, H),
        ("LSEP", 1, H),
    ]
    out = Layout.of(blocks)
    vals = [ca.vec(ca.horzcat(*outs[k])) for k, _, _ in blocks[:-2]]
    vals += [ca.vertcat(*sep), ca.vertcat(*lsep)]
    fun = ca.Function(f"ekf_bank_{H}", [v], [ca.densify(ca.vertcat(*vals))], ["inp"], ["out"])
    return Compiled(fun, inp, out)


@lru_cache(maxsize=32)
def predict_function(params: RobotParams) -> Compiled:
    """Prediction of one filter; outputs ``x (5), P (25), F (25), Q (25), a (n)``."""
    n = params.n_wheels
    kin = casadi_kinematics(params).calibrated_jacobians
    inp = Layout.of(_common_inputs(n, 1))
    v = ca.SX.sym("inp", inp.size)
    a = inp.symbols(v)
    P = ca.reshape(a["P"], NX, NX)
    xn, Pn, F, Q, act = _predict_sym(
        kin, n, a["X"], P, a["omega"], a["G"], a["O"], a["Sel"], a["qw"], a["qfloor"], a["qth"],
        a["dt"], _nominal_calibration(n),
    )
    out = Layout.of([("x", NX, 1), ("P", NX * NX, 1), ("F", NX * NX, 1), ("Q", NX * NX, 1),
                     ("a", n, 1)])
    vals = [xn, ca.vec(Pn), ca.vec(F), ca.vec(Q), act]
    fun = ca.Function("ekf_predict", [v], [ca.densify(ca.vertcat(*vals))], ["inp"], ["out"])
    return Compiled(fun, inp, out)


@lru_cache(maxsize=32)
def update_function() -> Compiled:
    """Joseph-form update of one filter; outputs ``x, P, e (3), S (9), nis, ll``."""
    inp = Layout.of([("x", NX, 1), ("P", NX * NX, 1), ("z", 3, 1), ("r2", 3, 1)])
    v = ca.SX.sym("inp", inp.size)
    a = inp.symbols(v)
    xu, Pu, e, S, nis, ll = _update_sym(a["x"], ca.reshape(a["P"], NX, NX), a["z"], a["r2"])
    out = Layout.of([("x", NX, 1), ("P", NX * NX, 1), ("e", 3, 1), ("S", 9, 1), ("nis", 1, 1),
                     ("ll", 1, 1)])
    vals = [xu, ca.vec(Pu), e, ca.vec(S), nis, ll]
    fun = ca.Function("ekf_update", [v], [ca.densify(ca.vertcat(*vals))], ["inp"], ["out"])
    return Compiled(fun, inp, out)



@lru_cache(maxsize=32)
def calibration_function(params: RobotParams) -> Compiled:
    """One predict + update step of the calibration filter (:mod:`.calibration`).

    State ``[x, y, phi, k_1..k_n, b]``: the pose, each wheel's true over nominal radius ``k_i``
    and the yaw scale ``b`` (nominal over true body radius), driven by the decided model's
    actual wheel speeds ``G * omega + O``. Packed inputs: ``X (3+n+1)``, ``P``, ``omega, G, O,
    qw (n)``, ``qfloor (3)``, ``qcal (n+1)`` random-walk variances of the parameters per
    sample, ``dt``, ``z (3)``, ``r2 (3)``, ``learn (n+1)``: 1 where a parameter may learn from
    this sample, 0 where its row of the gain is zeroed (the Joseph form keeps ``P`` right for
    that gain). Outputs: predicted ``Xp, Pp``, updated ``Xu, Pu``, ``NIS``, ``LL``.
    """
    n = params.n_wheels
    m = 3 + n + 1
    kin = casadi_kinematics(params).calibrated_jacobians
    inp = Layout.of(
        [("X", m, 1), ("P", m * m, 1), ("omega", n, 1), ("G", n, 1), ("O", n, 1), ("qw", n, 1),
         ("qfloor", 3, 1), ("qcal", n + 1, 1), ("dt", 1, 1), ("z", 3, 1), ("r2", 3, 1),
         ("learn", n + 1, 1)]
        + ([("Mix", n * n, 1)] if mixes(n) else [])
    )
    v = ca.SX.sym("inp", inp.size)
    a = inp.symbols(v)
    x, P = a["X"], ca.reshape(a["P"], m, m)
    act = a["G"] * a["omega"] + a["O"]
    mix = _mix_of(a, n, 0)
    if mix is not None:
        act = ca.mtimes(mix, act)
    qn, Jq, Ja, C = kin(x[0:3], act, x[3 : 3 + n], x[3 + n], a["dt"])
    if mix is not None:
        Ja = ca.mtimes(Ja, mix)
    xn = ca.vertcat(qn, x[3:])
    F = ca.vertcat(ca.horzcat(Jq, C), ca.horzcat(ca.DM.zeros(n + 1, 3), ca.DM.eye(n + 1)))
    Q = ca.diagcat(
        ca.mtimes([Ja, ca.diag(a["qw"]), Ja.T]) + ca.diag(a["qfloor"]), ca.diag(a["qcal"])
    )
    Pn = _sym(ca.mtimes([F, P, F.T]) + Q)
    e = a["z"] - xn[0:3]
    e = ca.vertcat(e[0], e[1], ca.atan2(ca.sin(e[2]), ca.cos(e[2])))
    R = ca.diag(a["r2"])
    S = _sym(Pn[0:3, 0:3] + R)
    Sinv, logdet = chol3_inv(S)
    K = ca.mtimes(ca.diag(ca.vertcat(ca.DM.ones(3), a["learn"])), ca.mtimes(Pn[:, 0:3], Sinv))
    Hm = ca.horzcat(ca.DM.eye(3), ca.DM.zeros(3, n + 1))
    IKH = ca.DM.eye(m) - ca.mtimes(K, Hm)
    Pu = _sym(ca.mtimes([IKH, Pn, IKH.T]) + ca.mtimes([K, R, K.T]))
    xu = xn + ca.mtimes(K, e)
    nis = ca.mtimes([e.T, Sinv, e])
    ll = -0.5 * (nis + logdet + 3 * LOG_2PI)
    out = Layout.of([("Xp", m, 1), ("Pp", m * m, 1), ("Xu", m, 1), ("Pu", m * m, 1),
                     ("NIS", 1, 1), ("LL", 1, 1)])
    vals = [xn, ca.vec(Pn), xu, ca.vec(Pu), nis, ll]
    fun = ca.Function("calibration_step", [v], [ca.densify(ca.vertcat(*vals))], ["inp"], ["out"])
    return Compiled(fun, inp, out)


@lru_cache(maxsize=32)
def lag_bank_function(params: RobotParams, rows: int, L: int) -> Compiled:
    """One step of the motor-lag models (:mod:`omnifault.estimation.lag`): ``rows`` hypotheses
    times ``L`` actuator models, filter ``m = h L + l``.

    Each actuator model ``l`` turns the command ``w (n)`` into the step's mean wheel speeds
    ``mean_l = w + (s_l - w) f_l`` and moves its speeds to ``w + (s_l - w) a_l`` (``s (n, L)``,
    ``a, f (L)``: a first-order lag; ``a = f = 0``: none), with wheel-speed variances ``base +
    c2_l d^2 + rel2 mean_l^2`` (``d (n)`` the allowance's decayed command changes). Filter ``m``
    is a filter of :func:`bank_function` (state ``X (5, M)``, ``P (25, M)``) on hypothesis
    ``h``'s model ``G, O, Sel (n, rows)``, ``qth (2, rows)`` (and ``Mix (n^2, rows)`` on more
    than three wheels) driven by ``mean_l``; ``qfloor``, ``dt``, ``z``, ``r2`` and the
    calibration ``kcal, bcal, Pcal`` are shared. The scores ``S (L, rows)`` learn the sample:
    each filter's log-likelihood at most ``cap`` below its row's best, each row normalised to
    its best, no model more than ``mem`` below it, nor a row's best more than ``mem`` below the
    best row's.

    Outputs: predicted ``Xp, Pp``, updated ``Xu, Pu``, ``LL (1, M)``, ``mean``, ``snext (n,
    L)``, the scores after the sample ``Snew (L, rows)`` and each row's best before its
    normalisation against the best row, ``top (rows)``.
    """
    n = params.n_wheels
    M = rows * L
    kin = casadi_kinematics(params).calibrated_jacobians
    inp = Layout.of(
        [("X", NX, M), ("P", NX * NX, M), ("s", n, L), ("w", n, 1), ("d", n, 1), ("a", L, 1),
         ("f", L, 1), ("c2", L, 1), ("base", 1, 1), ("rel2", 1, 1), ("G", n, rows),
         ("O", n, rows), ("Sel", n, rows), ("qth", 2, rows), ("qfloor", 3, 1), ("dt", 1, 1),
         ("z", 3, 1), ("r2", 3, 1), ("kcal", n, 1), ("bcal", 1, 1), ("Pcal", (n + 1) ** 2, 1),
         ("S", L, rows), ("cap", 1, 1), ("mem", 1, 1)]
        + ([("Mix", n * n, rows)] if mixes(n) else [])
    )
    v = ca.SX.sym("inp", inp.size)
    a = inp.symbols(v)
    cal = (a["kcal"], a["bcal"], _sym(ca.reshape(a["Pcal"], n + 1, n + 1)))
    w, d = a["w"], a["d"]
    means, snext, qws = [], [], []
    for l in range(L):
        gap = a["s"][:, l] - w
        m = w + gap * a["f"][l]
        means.append(m)
        snext.append(w + gap * a["a"][l])
        qws.append(a["base"] + a["c2"][l] * d * d + a["rel2"] * m * m)
    outs: dict[str, list[ca.SX]] = {k: [] for k in ["Xp", "Pp", "Xu", "Pu", "LL"]}
    for h in range(rows):
        mix = _mix_of(a, n, h)
        for l in range(L):
            k = h * L + l
            xn, Pn, _F, _Q, _a = _predict_sym(
                kin, n, a["X"][:, k], ca.reshape(a["P"][:, k], NX, NX), means[l], a["G"][:, h],
                a["O"][:, h], a["Sel"][:, h], qws[l], a["qfloor"], a["qth"][:, h], a["dt"], cal,
                mix,
            )
            xu, Pu, _e, _S, _nis, ll = _update_sym(xn, Pn, a["z"], a["r2"])
            for key, val in zip(["Xp", "Pp", "Xu", "Pu", "LL"],
                                [xn, ca.vec(Pn), xu, ca.vec(Pu), ll], strict=True):  # fmt: skip
                outs[key].append(val)
    LL = ca.vertcat(*outs["LL"])
    cols, tops = [], []
    for h in range(rows):
        llr = LL[h * L : (h + 1) * L]
        sc = a["S"][:, h] + ca.fmax(llr, ca.mmax(llr) - a["cap"])
        top = ca.mmax(sc)
        cols.append(ca.fmax(sc - top, -a["mem"]))
        tops.append(top)
    best = ca.mmax(ca.vertcat(*tops))
    Snew = [c + ca.fmax(t - best, -a["mem"]) for c, t in zip(cols, tops, strict=True)]
    blocks = [("Xp", NX, M), ("Pp", NX * NX, M), ("Xu", NX, M), ("Pu", NX * NX, M),
              ("LL", 1, M), ("mean", n, L), ("snext", n, L), ("Snew", L, rows),
              ("top", rows, 1)]
    out = Layout.of(blocks)
    vals = [ca.vec(ca.horzcat(*outs[k])) for k in ["Xp", "Pp", "Xu", "Pu", "LL"]]
    vals += [ca.vec(ca.horzcat(*means)), ca.vec(ca.horzcat(*snext)),
             ca.vec(ca.horzcat(*Snew)), ca.vertcat(*tops)]
    fun = ca.Function(f"lag_bank_{rows}x{L}", [v], [ca.densify(ca.vertcat(*vals))], ["inp"],
                      ["out"])  # fmt: skip
    return Compiled(fun, inp, out)
