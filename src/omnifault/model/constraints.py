"""The rolling constraints of failed wheels: which body twists a faulty base can have, and how
it resolves wheel speeds that do not agree.

A base with N wheels and ``omega = J xi`` (:attr:`RobotParams.J`) under a set of faults:

* a **locked** wheel ``j`` cannot turn, so its contact cannot move along the direction it
  drives: ``J_j xi = 0``, exactly (its rollers still roll);
* a **free** (free-spinning) wheel drives nothing and, as long as the other wheels determine
  the twist, imposes nothing;
* every other wheel (healthy, partial, stuck) turns at its actual speed ``omega_i`` and pushes
  the base towards ``J_i xi = omega_i``.

When these pushes disagree (N > 3, or commands that do not fit the constraints) the base moves
like a real one: lexicographic least squares, (1) the locked constraints hold exactly, (2) among
those twists the contact-velocity mismatch ``sum_i (J_i xi - omega_i)^2`` over the working
wheels is least, (3) a direction the working wheels leave undetermined is set by the free
wheels' drag (their spin ``|J_F xi|`` least). Because ``J`` has rank 3, the three steps always
fix one twist: ``xi = M omega`` with the constant 3 x N matrix of :func:`twist_map` (zero
columns for locked and free wheels). For three wheels with one locked wheel the two working
wheels and the constraint form a square system, and ``M`` is the columns of ``J^-1`` of the
paper's model; one free wheel of three is held by its drag, as if locked.

:func:`twist_map` is written once on a small linear-algebra interface: NumPy here, SymPy in
:mod:`omnifault.analysis.lie` (exact fields of the Lie analysis).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import lru_cache
from itertools import combinations
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from omnifault.model.faults import Fault, FaultKind
from omnifault.model.kinematics import RobotParams

FloatArray = NDArray[np.float64]

#: Relative singular value below which a direction counts as unconstrained.
RANK_TOL = 1e-9


class LinearAlgebra(Protocol):
    """The matrix operations :func:`twist_map` needs (NumPy or SymPy matrices)."""

    def rows(self, A: Any, idx: Sequence[int]) -> Any: ...

    def pinv(self, A: Any) -> Any: ...

    def null(self, A: Any) -> Any: ...

    def eye(self, n: int) -> Any: ...

    def zeros(self, m: int, n: int) -> Any: ...

    def set_columns(self, M: Any, idx: Sequence[int], block: Any) -> Any: ...


class NumpyAlgebra:
    """:class:`LinearAlgebra` on float arrays (SVD null spaces, orthonormal)."""

    def rows(self, A: Any, idx: Sequence[int]) -> Any:
        return np.asarray(A)[list(idx), :]

    def pinv(self, A: Any) -> Any:
        return np.linalg.pinv(A, rcond=RANK_TOL)

    def null(self, A: Any) -> Any:
        _, sv, vt = np.linalg.svd(A)
        rank = int(np.sum(sv > RANK_TOL * max(float(sv[0]) if sv.size else 0.0, 1e-300)))
        return vt[rank:].T.copy()

    def eye(self, n: int) -> Any:
        return np.eye(n)

    def zeros(self, m: int, n: int) -> Any:
        return np.zeros((m, n))

    def set_columns(self, M: Any, idx: Sequence[int], block: Any) -> Any:
        M[:, list(idx)] = block
        return M


NUMPY = NumpyAlgebra()


def twist_map(
    J: Any, locked: Sequence[int] = (), free: Sequence[int] = (), la: LinearAlgebra = NUMPY
) -> Any:
    """``M`` (3 x N) with ``xi = M omega``: the twist of a base whose wheels turn at ``omega``.

    Parameters
    ----------
    J : (N, 3) matrix
        ``omega = J xi`` of the healthy base.
    locked, free : sequence of int
        0-based indices of the locked and of the free-spinning wheels.
    la : LinearAlgebra
        NumPy (default) or SymPy operations.
    """
    n = J.shape[0]
    working = [i for i in range(n) if i not in locked and i not in free]
    NL = la.null(la.rows(J, locked)) if locked else la.eye(3)
    M = la.zeros(3, n)
    if NL.shape[1] == 0 or not working:
        return M
    A = la.rows(J, working) @ NL
    Z = la.pinv(A)  # z = Z omega_W, xi = NL z
    NA = la.null(A)
    if NA.shape[1] and free:  # the working wheels leave a direction open: the free wheels' drag
        JF = la.rows(J, free) @ NL
        Z = Z - NA @ la.pinv(JF @ NA) @ (JF @ Z)
    return la.set_columns(M, working, NL @ Z)


def held_twist_map(J: FloatArray, held: Sequence[int] = (), free: Sequence[int] = ()) -> FloatArray:
    """``M`` (3 x N) with ``xi = M a``: the twist of a base whose failed wheels hold their speeds.

    The model a controller and a detector use for failed wheels of any kind (NumPy, 0-based
    indices): the speeds ``a_h`` of the ``held`` wheels hold exactly (``J_H xi = a_H``, least
    squares among them if they disagree), the working wheels share the remaining mismatch by
    least squares, and a direction they leave open is set by the ``free`` wheels' drag, as in
    :func:`twist_map`. A locked wheel is a held wheel at ``a_h = 0``: the columns of the working
    wheels are :func:`twist_map`'s with the held wheels locked, and its own columns then multiply
    zero. A partial or stuck wheel is held at its actual speed (its motor is stiffer than the
    slip of the others, the assumption of the locked case carried over); the kinematic plant
    instead lets a partial or stuck wheel slip like a working one (least squares), so the two
    differ by design for N > 3 and the difference is an off-model test. For three wheels with one
    held wheel the system is square and ``M`` is ``J^-1``: the paper's model.
    """
    J = np.asarray(J, dtype=float)
    n = J.shape[0]
    hd = [i for i in held]
    working = [i for i in range(n) if i not in hd and i not in free]
    M = np.zeros((3, n))
    if hd:
        JH = J[hd, :]
        Xp = np.linalg.pinv(JH, rcond=RANK_TOL)  # particular twist of the held speeds
        NE = NUMPY.null(JH)
    else:
        Xp = np.zeros((3, 0))
        NE = np.eye(3)
    if NE.shape[1] == 0 or not working:
        M[:, hd] = Xp
        return M
    JW = J[working, :]
    A = JW @ NE
    G = NE @ np.linalg.pinv(A, rcond=RANK_TOL)  # xi = Xp a_H + G (a_W - J_W Xp a_H)
    NA = NUMPY.null(A)
    Pd = np.eye(3)
    if NA.shape[1] and free:  # the free wheels' drag picks the open direction
        JF = J[list(free), :]
        D = NE @ NA
        Pd = Pd - D @ np.linalg.pinv(JF @ D, rcond=RANK_TOL) @ JF
    M[:, working] = Pd @ G
    if hd:
        M[:, hd] = Pd @ (np.eye(3) - G @ JW) @ Xp
    return M


@lru_cache(maxsize=256)
def _wheel_mix(params: RobotParams, held: tuple[int, ...], free: tuple[int, ...]) -> FloatArray:
    out = params.J @ held_twist_map(params.J, held, free)
    out.setflags(write=False)
    return out


def wheel_mix(
    params: RobotParams, held: Iterable[int] = (), free: Iterable[int] = ()
) -> FloatArray | None:
    """``P`` (N x N, read-only) with ``held_twist_map(J, held, free) = pinv(J) P``: the wheel
    speeds that the least-squares model of :func:`omnifault.model.body_twist` turns into the
    twist of the failed-wheel model (``P = J M``, exact because ``pinv(J) J = I``). ``held`` and
    ``free`` are 1-based. None when no mixing is needed: three wheels, whose failed-wheel model
    is the least-squares one with the failed speeds (square system), or no failed wheel.
    """
    hd, fr = _indices(params, held, "held"), _indices(params, free, "free")
    if set(hd) & set(fr):
        raise ValueError(f"a wheel cannot be held and free at once: {sorted(set(hd) & set(fr))}")
    if params.n_wheels <= 3 or not (hd or fr):
        return None
    return _wheel_mix(params, hd, fr)


def failed_wheel_mix(
    params: RobotParams, gamma: FloatArray, offset: FloatArray, free: Iterable[int] = ()
) -> FloatArray | None:
    """:func:`wheel_mix` of a fault model: every wheel off its command (``gamma != 1`` or
    ``offset != 0``) held at its speed, the ``free`` ones (1-based) left out. None for three
    wheels and for the healthy model."""
    if params.n_wheels <= 3:
        return None
    fr = tuple(sorted({int(w) for w in free}))
    held = tuple(
        i + 1 for i in range(params.n_wheels)
        if (gamma[i] != 1.0 or offset[i] != 0.0) and i + 1 not in fr
    )  # fmt: skip
    return wheel_mix(params, held, fr)


def controllable(
    params: RobotParams, locked: Iterable[int] = (), free: Iterable[int] = ()
) -> bool:
    """The base with these failed wheels (1-based) can still reach every pose: the Lie algebra
    of its input fields has rank 3 (numerically; :mod:`omnifault.analysis.lie` gives the exact
    analysis, and the tests hold the two together).

    The fields are ``R(phi) m_i`` with ``m_i`` the columns of :func:`fault_twist_map`; in the
    body frame the bracket of two is ``S (m_a[2] m_b - m_b[2] m_a)`` with ``S`` the rotation by
    90 degrees of the translation part, independent of the heading, so two layers of brackets
    decide the rank.
    """
    M = fault_twist_map(params, locked, free)
    cols = [M[:, i] for i in range(M.shape[1]) if np.linalg.norm(M[:, i]) > 0.0]
    S = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])

    def rank(vs: list[FloatArray]) -> int:
        if not vs:
            return 0
        A = np.column_stack(vs)
        sv = np.linalg.svd(A, compute_uv=False)
        return int(np.sum(sv > RANK_TOL * max(float(sv[0]), 1e-300)))

    fields = list(cols)
    for _ in range(2):
        if rank(fields) == 3:
            return True
        fields = fields + [S @ (a[2] * b - b[2] * a) for a, b in combinations(fields, 2)]
    return rank(fields) == 3


def _indices(params: RobotParams, wheels: Iterable[int], label: str) -> tuple[int, ...]:
    out = []
    n = params.n_wheels
    for w in wheels:
        if isinstance(w, bool) or not isinstance(w, int | np.integer) or not 1 <= w <= n:
            raise ValueError(
                f"{label} must hold wheel numbers 1..{params.n_wheels} (1-based), got {w!r}"
            )
        out.append(int(w) - 1)
    return tuple(sorted(set(out)))


def fault_twist_map(
    params: RobotParams, locked: Iterable[int] = (), free: Iterable[int] = ()
) -> FloatArray:
    """:func:`twist_map` of a geometry for 1-based ``locked`` and ``free`` wheels (3 x N)."""
    lk, fr = _indices(params, locked, "locked"), _indices(params, free, "free")
    if set(lk) & set(fr):
        raise ValueError(f"a wheel cannot be locked and free at once: {sorted(set(lk) & set(fr))}")
    return np.asarray(twist_map(params.J, lk, fr), dtype=float)


def feasible_twists(params: RobotParams, locked: Iterable[int] = ()) -> FloatArray:
    """Orthonormal basis (3 x k) of the body twists the locked wheels allow: ``J_L xi = 0``.

    ``k = 3 - rank(J_L)``: 2 with one locked wheel, 1 with two (a fixed centre of rotation, or a
    fixed direction of translation when their constraint lines are parallel).
    """
    lk = _indices(params, locked, "locked")
    return np.asarray(NUMPY.null(NUMPY.rows(params.J, lk)) if lk else np.eye(3), dtype=float)


def constraint_projection(params: RobotParams, locked: Iterable[int] = ()) -> FloatArray:
    """Orthogonal projection (3 x 3) of body twists onto :func:`feasible_twists`."""
    B = feasible_twists(params, locked)
    return np.asarray(B @ B.T, dtype=float)


def fault_sets(faults: Iterable[Fault]) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """1-based ``(locked, free)`` wheels of a set of active faults (stuck and partial wheels
    still drive)."""
    fs = list(faults)
    locked = tuple(sorted(f.wheel for f in fs if f.kind is FaultKind.LOCKED))
    free = tuple(sorted(f.wheel for f in fs if f.kind is FaultKind.FREE))
    return locked, free
