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
