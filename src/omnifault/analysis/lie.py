"""Lie-algebra controllability of every fault mode (paper sec. III-B, done symbolically).

Model
-----
With wheel ``j`` failed (``gamma_j = 0``) the kinematics (paper eq. 8-12) are the drift-free
system ``qdot = sum_{i working} X_i(q) omega_i`` with ``q = [x, y, phi]`` and the input fields

    X_i(q) = r S(phi)^+ e_i = R_phi^T (r S_b^+ e_i),

the columns of :func:`omnifault.model.forward_kinematics` (``S_b^+`` the inverse for three wheels,
the least-squares pseudo-inverse for more). The fields are built with SymPy from the wheel matrix
template ``S_b`` (row ``i``: ``[-sin theta_i, cos theta_i, L]``) in the symbols ``r, L, phi``
and ``theta_i``; for a given geometry the angles are substituted exactly (rational multiples of
pi whose sine and cosine are radicals) or as rationals within 1e-16 of their floating-point
sines and cosines.

That is the three-wheel radial base. On any other geometry (N > 3, or a wheel list such as
the ``mecanum4`` preset) and for either kind of failure the fields are those of the rolling
constraints (:func:`constrained_fields`, :mod:`omnifault.model.constraints`): a locked wheel
``j`` restricts the twist to ``J_j xi = 0``, a free wheel drives nothing, and
``X_i = R_phi^T M e_i`` with the constant ``M`` of :func:`omnifault.model.twist_map`,
computed exactly (positions as rationals, angles as radicals, ``r`` symbolic). Two locked
wheels with independent constraints leave one twist (rank 1); one locked wheel leaves a plane
that one bracket completes; free wheels only remove inputs (for three wheels a free wheel is
held by its drag: the locked mode's fields).

Rank condition
--------------
The accessibility distribution is grown layer by layer: the working fields, then the brackets
``[X_a, X_b] = (dX_b/dq) X_a - (dX_a/dq) X_b`` (``a < b``), then ``[Y, X_i]`` for each ``Y`` of
the previous layer, until its rank stops growing or reaches 3. Linear independence is decided on
Gram determinants ``det(M^T M)``, which are invariant under the rotation ``R_phi``; every
determinant is brought to a canonical form modulo ``sin(phi)^2 + cos(phi)^2 = 1``, so a result
free of ``phi`` is a proof that it holds for every heading.

For a three-wheel base with one locked wheel the derivation gives, for every geometry,
``det[X_a, X_b, [X_a, X_b]] = r^4 / det(S_b)^2`` (``4 r^4 / (27 L^2)`` for wheels 120 deg apart);
the bracket of mode 3 is ``(2 r^2 / (9 L)) [cos(phi) - cos(phi + theta_2),
sin(phi) - sin(phi + theta_2), 0]^T``, not the ``-r/(3L)`` printed in the paper's eq. 13.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from functools import lru_cache
from itertools import combinations, product
from typing import Any

import numpy as np
import sympy as sp
from numpy.typing import ArrayLike, NDArray

from omnifault.model import (
    RobotParams,
    Wheel,
    body_to_world,
    fault_twist_map,
    forward_kinematics,
    twist_map,
    wheel_row,
)

FloatArray = NDArray[np.float64]

__all__ = [
    "SYMBOLS",
    "ModeResult",
    "NumericCheck",
    "SymbolicFields",
    "SymbolicMode",
    "Symbols",
    "analyse_modes",
    "constrained_fields",
    "controllability",
    "lie_bracket",
    "mode_label",
    "numeric_check",
    "symbolic_fields",
    "symbolic_mode",
    "theta_symbols",
]

#: Deepest bracket layer explored (the rank is decided long before on any real geometry).
MAX_DEPTH = 4
#: Largest denominator q of an angle p*pi/q that is taken as exact.
_MAX_ANGLE_DENOMINATOR = 60
#: Denominator bound of the rationals that stand for float sines and cosines.
_MAX_TRIG_DENOMINATOR = 10**16
#: For geometries only known in floating point: relative Gram determinant below which a field
#: counts as dependent (the square of the sine of the angle it makes with the span).
_REL_GRAM_TOL = 1e-20


@dataclass(frozen=True)
class Symbols:
    """The SymPy symbols of the model: wheel radius ``r``, body radius ``L``, pose ``x, y, phi``."""

    r: sp.Symbol
    L: sp.Symbol
    x: sp.Symbol
    y: sp.Symbol
    phi: sp.Symbol

    @property
    def q(self) -> sp.Matrix:
        """The state ``[x, y, phi]`` as a column."""
        return sp.Matrix([self.x, self.y, self.phi])


SYMBOLS = Symbols(
    r=sp.Symbol("r", positive=True),
    L=sp.Symbol("L", positive=True),
    x=sp.Symbol("x", real=True),
    y=sp.Symbol("y", real=True),
    phi=sp.Symbol("phi", real=True),
)
#: Stands for the (constant) determinant that the inverse of the wheel matrix divides by, when
#: the wheel angles are left symbolic.
_DELTA = sp.Symbol("Delta", nonzero=True)


def theta_symbols(n_wheels: int) -> tuple[sp.Symbol, ...]:
    """Wheel mounting angle symbols ``theta_1 .. theta_N`` [rad]."""
    return tuple(sp.Symbol(f"theta_{i}", real=True) for i in range(1, n_wheels + 1))


def lie_bracket(Xa: sp.Matrix, Xb: sp.Matrix, q: sp.Matrix | None = None) -> sp.Matrix:
    """Lie bracket ``[X_a, X_b] = (dX_b/dq) X_a - (dX_a/dq) X_b`` of two 3x1 fields.

    Parameters
    ----------
    Xa, Xb : sympy.Matrix, shape (3, 1)
        Vector fields in the state ``q``.
    q : sympy.Matrix, optional
        State column; default ``[x, y, phi]`` of :data:`SYMBOLS`.
    """
    q = SYMBOLS.q if q is None else q
    return (Xb.jacobian(q) * Xa - Xa.jacobian(q) * Xb).applyfunc(sp.expand)


def mode_label(failed_wheels: Sequence[int], free: Sequence[int] = ()) -> int | str:
    """``0`` healthy, ``j`` for wheel ``j`` alone, ``"1+2"`` for several failed wheels; a free
    (free-spinning) wheel is marked ``f``: ``"2f"``, ``"1+3f"``."""
    if len(failed_wheels) == 0:
        return 0
    if len(failed_wheels) == 1 and not free:
        return int(failed_wheels[0])
    return "+".join(f"{w}f" if w in free else str(w) for w in failed_wheels)


# --------------------------------------------------------------------------------------------
# Exact geometry


def _exact_trig(angle: float) -> tuple[sp.Expr, sp.Expr, bool]:
    """``(sin, cos, exact)`` of an angle [rad] as SymPy numbers.

    Rational multiples of pi whose sine and cosine SymPy writes in radicals are exact; any other
    angle is represented by rationals within 1e-16 of ``math.sin`` / ``math.cos``.
    """
    frac = Fraction(angle / math.pi).limit_denominator(_MAX_ANGLE_DENOMINATOR)
    if abs(float(frac) * math.pi - angle) < 1e-12:
        a = sp.Rational(frac.numerator, frac.denominator) * sp.pi
        s, c = sp.sin(a), sp.cos(a)
        if not (s.has(sp.sin, sp.cos) or c.has(sp.sin, sp.cos)):
            return s, c, True
    # bounded denominators (exact for |value| >= 1/4, else within 1e-16): numbers stay small
    s, c = (
        Fraction(v).limit_denominator(_MAX_TRIG_DENOMINATOR)
        for v in (math.sin(angle), math.cos(angle))
    )
    return sp.Rational(s.numerator, s.denominator), sp.Rational(c.numerator, c.denominator), False


def _reduce_pythagoras(num: sp.Expr, s: sp.Expr, c: sp.Expr) -> sp.Expr:
    """Canonical form of a polynomial modulo ``s^2 + c^2 - 1`` (degree <= 1 in ``s``)."""
    d = sp.Dummy("s")
    e = sp.expand(num.subs(s, d))
    if not e.has(d):
        return e
    poly = sp.Poly(e, d)
    out = sp.Integer(0)
    for (k,), coeff in poly.terms():
        out += coeff * d ** (k % 2) * (1 - c**2) ** (k // 2)
    return sp.expand(out.subs(d, s))


@dataclass(frozen=True)
class SymbolicFields:
    """The input fields ``X_i(q)`` of one geometry (all wheels working).

    Attributes
    ----------
    n_wheels : int
    angles : tuple of float or None
        Wheel angles [rad]; ``None`` when left symbolic (``theta_i``).
    exact : bool
        True when every angle was substituted exactly (or left symbolic).
    fields : tuple of sympy.Matrix
        ``X_1 .. X_N`` (3x1) in ``r, L, phi`` (and ``theta_i``, ``Delta`` when symbolic).
    delta : sympy.Expr or None
        When the angles are symbolic: the expression that ``Delta`` stands for (``det S_b`` for
        three wheels, ``det(S_b^T S_b)`` for more).
    trig_pairs : tuple
        ``(sin, cos)`` atom pairs whose squares sum to one (heading, and symbolic angles).
    """

    n_wheels: int
    angles: tuple[float, ...] | None
    exact: bool
    fields: tuple[sp.Matrix, ...]
    delta: sp.Expr | None
    trig_pairs: tuple[tuple[sp.Expr, sp.Expr], ...]

    def canonical(self, expr: sp.Expr) -> sp.Expr:
        """Canonical form of a scalar expression: numerator reduced modulo ``sin^2+cos^2 = 1``."""
        num, den = sp.fraction(sp.together(sp.expand(expr)))
        num = sp.expand(num)
        for s, c in self.trig_pairs:
            num = _reduce_pythagoras(num, s, c)
        return num / den


def _radial_matrix(n_wheels: int, angles: tuple[float, ...] | None) -> tuple[sp.Matrix, bool]:
    """The paper's ``S_b`` (eq. 6 at phi = 0: row i = ``[-sin theta_i, cos theta_i, L]``) with
    the angles substituted (exactly when they allow it), or symbolic; and whether exact."""
    th = theta_symbols(n_wheels)
    template = sp.Matrix([[-sp.sin(t), sp.cos(t), SYMBOLS.L] for t in th])
    if angles is None:
        return template, True
    subs: dict[sp.Expr, sp.Expr] = {}
    exact = True
    for t, a in zip(th, angles, strict=True):
        s, c, ok = _exact_trig(float(a))
        subs[sp.sin(t)] = s
        subs[sp.cos(t)] = c
        exact = exact and ok
    return template.xreplace(subs), exact


class _ExactTrig:
    """``sin`` / ``cos`` of float angles as exact SymPy numbers (for :func:`wheel_row`)."""

    def __init__(self) -> None:
        self.exact = True

    def sin(self, a: Any) -> sp.Expr:
        s, _, ok = _exact_trig(float(a))
        self.exact = self.exact and ok
        return s

    def cos(self, a: Any) -> sp.Expr:
        _, c, ok = _exact_trig(float(a))
        self.exact = self.exact and ok
        return c


def _exact_number(v: float) -> tuple[sp.Expr, bool]:
    """A float as a short rational when it is one (0.2 -> 1/5), else its nearest rational."""
    f = Fraction(v).limit_denominator(10**6)
    if abs(float(f) - v) <= 1e-15 * max(1.0, abs(v)):
        return sp.Rational(f.numerator, f.denominator), True
    g = Fraction(v).limit_denominator(_MAX_TRIG_DENOMINATOR)
    return sp.Rational(g.numerator, g.denominator), False


def _general_matrix(wheels: tuple[Wheel, ...]) -> tuple[sp.Matrix, bool]:
    """``J`` (``omega = J xi``) of a wheel list, exact, in the symbol ``r`` (each wheel's radius
    is ``r`` times its ratio to the mean radius, as in :class:`omnifault.model.RobotParams`)."""
    trig = _ExactTrig()
    mean = float(np.mean([w.radius for w in wheels]))
    rows, exact = [], True
    for w in wheels:
        (x, okx), (y, oky), (k, okk) = (_exact_number(v) for v in (w.x, w.y, w.radius / mean))
        exact = exact and okx and oky and okk
        rows.append(wheel_row(x, y, w.drive_angle, w.roller_angle, SYMBOLS.r * k, lib=trig))
    return sp.Matrix(rows).applyfunc(sp.radsimp), exact and trig.exact


class _SympyAlgebra:
    """:class:`omnifault.model.constraints.LinearAlgebra` on exact SymPy matrices."""

    def rows(self, A: Any, idx: Sequence[int]) -> Any:
        return A.extract(list(idx), list(range(A.cols)))

    def pinv(self, A: Any) -> Any:
        return A.pinv().applyfunc(lambda e: sp.radsimp(sp.cancel(e)))

    def null(self, A: Any) -> Any:
        vs = A.nullspace()
        return sp.Matrix.hstack(*vs) if vs else sp.zeros(A.cols, 0)

    def eye(self, n: int) -> Any:
        return sp.eye(n)

    def zeros(self, m: int, n: int) -> Any:
        return sp.zeros(m, n)

    def set_columns(self, M: Any, idx: Sequence[int], block: Any) -> Any:
        for k, i in enumerate(idx):
            M[:, i] = block[:, k]
        return M


@lru_cache(maxsize=256)
def constrained_fields(
    params: RobotParams, locked: tuple[int, ...] = (), free: tuple[int, ...] = ()
) -> SymbolicFields:
    """Input fields ``X_i = R_phi^T M e_i`` of a base with locked and free wheels (cached).

    ``M`` is :func:`omnifault.model.twist_map` evaluated exactly with SymPy: the locked wheels'
    rolling constraints hold, the free wheels drive nothing (their drag settles only what the
    others leave open). Columns of failed wheels are zero. In ``r`` and ``L`` for the radial
    form, in ``r`` alone for a wheel list (positions substituted).

    Parameters
    ----------
    params : RobotParams
    locked, free : tuple of int
        1-based, sorted, disjoint.
    """
    if params.wheels is None:
        S_b, exact = _radial_matrix(params.n_wheels, tuple(params.wheel_angles))
        J = S_b / SYMBOLS.r
    else:
        J, exact = _general_matrix(params.wheels)
    M = twist_map(J, [w - 1 for w in locked], [w - 1 for w in free], la=_SympyAlgebra())
    phi = SYMBOLS.phi
    Rt = sp.Matrix([[sp.cos(phi), -sp.sin(phi), 0], [sp.sin(phi), sp.cos(phi), 0], [0, 0, 1]])
    fields = tuple(
        (Rt * M[:, i]).applyfunc(lambda e: sp.expand(sp.radsimp(e))) for i in range(M.cols)
    )
    return SymbolicFields(
        n_wheels=params.n_wheels,
        angles=tuple(float(a) for a in params.wheel_angles),
        exact=exact,
        fields=fields,
        delta=None,
        trig_pairs=((sp.sin(phi), sp.cos(phi)),),
    )


def _uses_inverse(params: RobotParams) -> bool:
    """The three-wheel radial base: the fields are columns of ``r S_b^-1`` (the constraint
    model gives the same ones, a free wheel being held by its drag)."""
    return params.wheels is None and params.n_wheels == 3


@lru_cache(maxsize=64)
def symbolic_fields(n_wheels: int, angles: tuple[float, ...] | None = None) -> SymbolicFields:
    """Build ``X_i = R_phi^T (r S_b^+ e_i)`` symbolically (cached per geometry).

    Parameters
    ----------
    n_wheels : int
        Number of wheels N >= 3.
    angles : tuple of float, optional
        Wheel mounting angles [rad]; ``None`` keeps the symbols ``theta_i``.
    """
    if n_wheels < 3:
        raise ValueError(f"n_wheels must be >= 3, got {n_wheels}")
    if angles is not None and (
        len(angles) != n_wheels or not all(math.isfinite(float(a)) for a in angles)
    ):
        raise ValueError(f"angles must list {n_wheels} finite wheel angles [rad], got {angles!r}")
    r, phi = SYMBOLS.r, SYMBOLS.phi
    th = theta_symbols(n_wheels)
    pairs: list[tuple[sp.Expr, sp.Expr]] = [(sp.sin(phi), sp.cos(phi))]
    S_b, exact = _radial_matrix(n_wheels, angles)
    if angles is None:
        pairs += [(sp.sin(t), sp.cos(t)) for t in th]
    if n_wheels == 3:
        adj, det = S_b.adjugate(), sp.expand(S_b.det())
    else:  # least-squares pseudo-inverse (S_b^T S_b)^-1 S_b^T
        gram = S_b.T * S_b
        adj, det = gram.adjugate() * S_b.T, sp.expand(gram.det())
    if angles is None:
        inv, delta = adj / _DELTA, det
    else:
        inv, delta = adj / sp.factor(det), None
    Rt = sp.Matrix(
        [[sp.cos(phi), -sp.sin(phi), 0], [sp.sin(phi), sp.cos(phi), 0], [0, 0, 1]]
    )  # R_phi^T: body -> world
    fields = tuple((Rt * (r * inv[:, i])).applyfunc(sp.expand) for i in range(n_wheels))
    return SymbolicFields(
        n_wheels=n_wheels,
        angles=None if angles is None else tuple(float(a) for a in angles),
        exact=exact,
        fields=fields,
        delta=delta,
        trig_pairs=tuple(pairs),
    )


# --------------------------------------------------------------------------------------------
# Accessibility distribution


@dataclass(frozen=True)
class SymbolicMode:
    """Symbolic accessibility analysis of one fault mode.

    Attributes
    ----------
    failed_wheels, working_wheels : tuple of int
        1-based.
    vectors : dict
        Every field computed, by name (``"X1"``, ``"[X1,X2]"``, ``"[[X1,X2],X1]"`` ...).
    depth : dict
        Bracket depth of each named field (0 for an input field).
    basis : tuple of str
        Greedily chosen independent fields (lowest depth first); ``len(basis) == rank``.
    det : sympy.Expr
        ``det[basis]`` in canonical form when ``rank == 3``, else 0.
    gram : sympy.Expr
        Gram determinant ``det(M^T M)`` of the basis (rotation invariant).
    depth_explored : int
        Deepest bracket layer computed.
    """

    fields: SymbolicFields
    failed_wheels: tuple[int, ...]
    working_wheels: tuple[int, ...]
    vectors: dict[str, sp.Matrix]
    depth: dict[str, int]
    basis: tuple[str, ...]
    rank: int
    det: sp.Expr
    gram: sp.Expr
    phi_independent: bool
    depth_explored: int

    @property
    def brackets_needed(self) -> int:
        return max((self.depth[n] for n in self.basis), default=0)


def _is_zero(sf: SymbolicFields, expr: sp.Expr, scale: sp.Expr) -> bool:
    """Whether a canonical expression vanishes identically.

    Exact geometries: exact test (with a simplification fallback for nested radicals).
    Float-approximated geometries: ``|expr| / scale`` below a tolerance, at two headings.
    """
    if expr == 0:
        return True
    point = {SYMBOLS.r: 1, SYMBOLS.L: 1}
    syms = expr.free_symbols - {SYMBOLS.phi, SYMBOLS.r, SYMBOLS.L}
    if syms:  # symbolic angles: exact canonical form only
        return False
    vals = [abs(complex(sp.N(expr.subs(point | {SYMBOLS.phi: p})))) for p in (0.3, 1.9)]
    ref = abs(complex(sp.N(scale.subs(point | {SYMBOLS.phi: 0.3}))))
    if sf.exact:
        if max(vals) > 1e-9 * max(ref, 1e-300):
            return False
        return bool(sp.simplify(expr) == 0)
    return max(vals) <= _REL_GRAM_TOL * ref


class _Dots:
    """Canonical inner products ``v_a . v_b`` of named fields (rotation invariant, cached)."""

    def __init__(self, sf: SymbolicFields, vectors: dict[str, sp.Matrix]) -> None:
        self.sf, self.vectors = sf, vectors
        self._cache: dict[tuple[str, str], sp.Expr] = {}

    def __call__(self, a: str, b: str) -> sp.Expr:
        key = (a, b) if a <= b else (b, a)
        if key not in self._cache:
            va, vb = self.vectors[a], self.vectors[b]
            self._cache[key] = self.sf.canonical(sum(va[i] * vb[i] for i in range(3)))
        return self._cache[key]

    def gram(self, names: Sequence[str]) -> sp.Expr:
        """``det(M^T M)`` of the fields ``names``."""
        G = sp.Matrix(len(names), len(names), lambda i, j: self(names[i], names[j]))
        return self.sf.canonical(G.det(method="berkowitz"))

    def norm_product(self, names: Sequence[str]) -> sp.Expr:
        out = sp.Integer(1)
        for n in names:
            out *= self(n, n)
        return out


@lru_cache(maxsize=256)
def symbolic_mode(
    n_wheels: int,
    failed_wheels: tuple[int, ...],
    angles: tuple[float, ...] | None = None,
    free: tuple[int, ...] = (),
    params: RobotParams | None = None,
) -> SymbolicMode:
    """Grow the accessibility distribution of one fault mode and decide its rank (cached).

    The returned object is shared by the cache: treat it, and its ``vectors``, as read-only.
    Symbolic angles (``angles=None``) take a few seconds for three wheels and are impractical
    for more.

    Parameters
    ----------
    n_wheels : int
        Number of wheels N >= 3.
    failed_wheels : tuple of int
        Sorted, unique, 1-based wheels with ``gamma_j = 0``.
    angles : tuple of float, optional
        Wheel angles [rad]; ``None`` keeps them symbolic.
    free : tuple of int
        The failed wheels that spin freely (the others are locked).
    params : RobotParams, optional
        The geometry; when given (and not a three-wheel radial base), the fields are those of
        :func:`constrained_fields` and ``angles`` is ignored.
    """
    if (
        not isinstance(failed_wheels, tuple)
        or list(failed_wheels) != sorted(set(failed_wheels))
        or any(not isinstance(w, int) or not 1 <= w <= n_wheels for w in failed_wheels)
    ):
        raise ValueError(
            f"failed_wheels must be a sorted tuple of distinct wheel numbers 1..{n_wheels}, "
            f"got {failed_wheels!r}"
        )
    if not set(free) <= set(failed_wheels):
        raise ValueError(f"free wheels {free!r} must be among the failed wheels {failed_wheels!r}")
    if params is not None and not _uses_inverse(params):
        locked = tuple(w for w in failed_wheels if w not in free)
        sf = constrained_fields(params, locked, tuple(sorted(free)))
    else:
        sf = symbolic_fields(n_wheels, angles)
    working = tuple(i for i in range(1, n_wheels + 1) if i not in failed_wheels)
    vectors: dict[str, sp.Matrix] = {f"X{i}": sf.fields[i - 1] for i in working}
    depth = {name: 0 for name in vectors}
    base = list(vectors)

    basis: list[str] = []
    gram = sp.Integer(1)
    det = sp.Integer(0)
    dots = _Dots(sf, vectors)

    def absorb(names: Iterable[str]) -> None:
        nonlocal gram, det
        for name in names:
            if len(basis) == 3:
                return
            trial = [*basis, name]
            if len(trial) == 3:  # square: det(M)^2 is the Gram determinant, at a third the degree
                d = sf.canonical(sp.Matrix.hstack(*[vectors[n] for n in trial]).det("berkowitz"))
                g = d**2
            else:
                d, g = sp.Integer(0), dots.gram(trial)
            if not _is_zero(sf, g, dots.norm_product(trial)):
                basis.append(name)
                gram, det = g, d

    absorb(base)
    layer = base
    explored = 0
    for d in range(1, MAX_DEPTH + 1):
        if len(basis) == 3 or not layer:
            break
        if d == 1:
            pairs = list(combinations(base, 2))
        else:
            pairs = [(a, b) for a in layer for b in base]
        new: list[str] = []
        for a, b in pairs:
            name = f"[{a},{b}]"
            vectors[name] = lie_bracket(vectors[a], vectors[b]).applyfunc(sf.canonical)
            if _is_zero(sf, dots(name, name), dots.norm_product([a, b])):
                del vectors[name]
                continue
            depth[name] = d
            new.append(name)
        explored = d
        rank_before = len(basis)
        absorb(new)
        layer = new
        if len(basis) == rank_before:
            break  # the distribution stopped growing: deeper brackets add nothing

    rank = len(basis)
    generic = sf.angles is None
    if rank == 3:
        det = det if generic else sp.factor(det)
        phi_free = not det.has(SYMBOLS.phi)
    else:
        det = sp.Integer(0)
        phi_free = not gram.has(SYMBOLS.phi)
    return SymbolicMode(
        fields=sf,
        failed_wheels=failed_wheels,
        working_wheels=working,
        vectors=vectors,
        depth=depth,
        basis=tuple(basis),
        rank=rank,
        det=det,
        gram=gram if generic or rank == 0 else sp.factor(gram),
        phi_independent=phi_free,
        depth_explored=explored,
    )


# --------------------------------------------------------------------------------------------
# Public results


@dataclass(frozen=True)
class ModeResult:
    """Lie algebra rank condition of one fault mode at one geometry.

    Attributes
    ----------
    mode : int or str
        ``0`` healthy, ``j`` wheel ``j`` locked, ``"1+2"`` for several failed wheels.
    failed_wheels, working_wheels : tuple of int
        1-based.
    kinds : tuple of str
        ``locked`` or ``free`` for each failed wheel.
    fields : tuple of str
        The working input fields, ``"X1 = [..., ..., ...]"`` in ``r, L, phi``.
    brackets : tuple of str
        Names of the brackets in the basis, e.g. ``("[X1,X2]",)``.
    bracket_fields : tuple of str
        Their expressions.
    basis : tuple of str
        Fields spanning the accessibility distribution (``len == rank``).
    rank : int
        Rank of the accessibility distribution (the same for every ``phi`` when
        ``phi_independent``).
    det_expr : str
        ``det[basis]`` in ``r, L`` (and ``phi`` if it did not cancel); ``"0"`` when rank < 3.
    det_value : float
        ``det_expr`` at the geometry's ``r`` [m] and ``L`` [m] (and ``phi = 0`` if it depended
        on ``phi``).
    brackets_needed : int
        Deepest bracket in the basis (0: the inputs span on their own).
    controllable : bool
        Rank 3 with a determinant that is non-zero for every heading (LARC holds everywhere).
    phi_independent : bool
        The determinant (Gram determinant when rank < 3) is free of ``phi``.
    exact_geometry : bool
        Angles substituted exactly (else via rationals within 1e-16 of their float sine/cosine).
    """

    mode: int | str
    n_wheels: int
    failed_wheels: tuple[int, ...]
    working_wheels: tuple[int, ...]
    kinds: tuple[str, ...]
    fields: tuple[str, ...]
    brackets: tuple[str, ...]
    bracket_fields: tuple[str, ...]
    basis: tuple[str, ...]
    rank: int
    det_expr: str
    det_value: float
    brackets_needed: int
    controllable: bool
    phi_independent: bool
    exact_geometry: bool
    wheel_radius: float
    body_radius: float
    wheel_angles: tuple[float, ...]
    symbolic: SymbolicMode = field(repr=False, compare=False)

    @property
    def free_wheels(self) -> tuple[int, ...]:
        """The failed wheels that spin freely."""
        return tuple(w for w, k in zip(self.failed_wheels, self.kinds, strict=True) if k == "free")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (lists for tuples, no SymPy objects)."""
        return {
            "mode": self.mode,
            "n_wheels": self.n_wheels,
            "failed_wheels": list(self.failed_wheels),
            "working_wheels": list(self.working_wheels),
            "kinds": list(self.kinds),
            "fields": list(self.fields),
            "brackets": list(self.brackets),
            "bracket_fields": list(self.bracket_fields),
            "basis": list(self.basis),
            "rank": self.rank,
            "det_expr": self.det_expr,
            "det_value": self.det_value,
            "brackets_needed": self.brackets_needed,
            "controllable": self.controllable,
            "phi_independent": self.phi_independent,
            "exact_geometry": self.exact_geometry,
            "wheel_radius": self.wheel_radius,
            "body_radius": self.body_radius,
            "wheel_angles": list(self.wheel_angles),
        }


def _check_failed(params: RobotParams, failed_wheels: Iterable[int]) -> tuple[int, ...]:
    try:
        wheels = list(failed_wheels)
    except TypeError:
        raise ValueError(
            f"failed_wheels must be a sequence of 1-based wheel numbers, got {failed_wheels!r}"
        ) from None
    n = params.n_wheels
    for w in wheels:
        if isinstance(w, bool) or not isinstance(w, int | np.integer) or not 1 <= w <= n:
            raise ValueError(
                f"failed_wheels must hold wheel numbers 1..{n} (1-based), got {w!r} in {wheels}"
            )
    if len(set(wheels)) != len(wheels):
        raise ValueError(f"failed_wheels must not repeat a wheel, got {wheels}")
    return tuple(sorted(int(w) for w in wheels))


def _check_free(
    params: RobotParams, failed: tuple[int, ...], free: Iterable[int]
) -> tuple[int, ...]:
    out = _check_failed(params, free)
    if not set(out) <= set(failed):
        raise ValueError(f"free wheels {list(out)} must be among the failed wheels {list(failed)}")
    return out


def _display(expr: sp.Expr, exact: bool) -> str:
    if not exact:
        return str(sp.N(sp.expand(expr), 6))
    return str(sp.factor(expr))


def _nice_angle(alpha: float, exact: bool) -> sp.Expr:
    frac = Fraction(alpha / math.pi).limit_denominator(_MAX_ANGLE_DENOMINATOR)
    if exact and abs(float(frac) * math.pi - alpha) < 1e-12:
        return sp.Rational(frac.numerator, frac.denominator) * sp.pi
    return sp.Float(alpha, 6)


def _vector_str(v: sp.Matrix, exact: bool) -> str:
    return _vector_str_cached(sp.ImmutableMatrix(v), exact)


@lru_cache(maxsize=512)
def _vector_str_cached(v: sp.ImmutableMatrix, exact: bool) -> str:
    """``[-rho sin(phi + a), rho cos(phi + a), w]`` (paper eq. 9 form) when ``v = R_phi^T v(0)``."""
    phi = SYMBOLS.phi
    a, b, w = (sp.expand(e.subs(phi, 0)) for e in v)
    rotated = (a * sp.cos(phi) - b * sp.sin(phi), a * sp.sin(phi) + b * sp.cos(phi))
    plain = "[" + ", ".join(_display(e, exact) for e in v) + "]"
    if w.has(phi) or any(sp.expand(v[i] - rotated[i]) != 0 for i in range(2)):
        return plain
    rho = sp.sqrt(sp.factor(a**2 + b**2))
    unit = {SYMBOLS.r: 1.0, SYMBOLS.L: 1.0}
    a1, b1 = float(a.subs(unit)), float(b.subs(unit))
    if math.hypot(a1, b1) == 0.0:
        return plain
    alpha_f = math.atan2(-a1, b1)
    if abs(alpha_f) < 1e-12:
        alpha_f = 0.0
    alpha = _nice_angle(alpha_f, exact)
    # the rewrite must reproduce the field (guards the angle recognition)
    rho1 = float(rho.subs(unit))
    for p_ in (0.3, 2.2):
        a_ = float(alpha) if exact else alpha_f
        ref = (-rho1 * math.sin(p_ + a_), rho1 * math.cos(p_ + a_))
        for i in range(2):
            val = float(v[i].subs(unit | {phi: p_}))
            if abs(val - ref[i]) > 1e-9 * max(1.0, abs(val)):
                return plain
    if not exact:
        rho = sp.N(rho, 6)
    shifted = sp.Add(phi, alpha, evaluate=False) if alpha_f != 0.0 else phi
    parts = [-rho * sp.sin(shifted, evaluate=False), rho * sp.cos(shifted, evaluate=False)]
    return "[" + ", ".join([str(parts[0]), str(parts[1]), _display(w, exact)]) + "]"


def controllability(
    params: RobotParams, failed_wheels: Iterable[int] = (), free: Iterable[int] = ()
) -> ModeResult:
    """Decide the Lie algebra rank condition for one set of failed wheels.

    Parameters
    ----------
    params : RobotParams
        Geometry (radial or a wheel list).
    failed_wheels : iterable of int
        1-based failed wheels; empty for the healthy mode.
    free : iterable of int
        Those of ``failed_wheels`` that spin freely; the others are locked (a rolling
        constraint, :mod:`omnifault.model.constraints`).

    Returns
    -------
    ModeResult

    Examples
    --------
    >>> res = controllability(RobotParams(), [3])
    >>> res.rank, res.det_expr, res.brackets
    (3, '4*r**4/(27*L**2)', ('[X1,X2]',))
    """
    if not isinstance(params, RobotParams):
        raise ValueError(f"params must be a RobotParams, got {type(params).__name__}")
    failed = _check_failed(params, failed_wheels)
    free_set = _check_free(params, failed, free)
    sm = symbolic_mode(params.n_wheels, failed, tuple(params.wheel_angles), free_set, params)
    exact = sm.fields.exact
    point = {SYMBOLS.r: params.wheel_radius, SYMBOLS.L: params.body_radius}
    det_value = float(sm.det.subs(point | {SYMBOLS.phi: 0.0}))
    brackets = tuple(b for b in sm.basis if sm.depth[b] > 0)
    return ModeResult(
        mode=mode_label(failed, free_set),
        n_wheels=params.n_wheels,
        failed_wheels=failed,
        working_wheels=sm.working_wheels,
        kinds=tuple("free" if w in free_set else "locked" for w in failed),
        fields=tuple(
            f"X{i} = {_vector_str(sm.vectors[f'X{i}'], exact)}" for i in sm.working_wheels
        ),
        brackets=brackets,
        bracket_fields=tuple(f"{b} = {_vector_str(sm.vectors[b], exact)}" for b in brackets),
        basis=sm.basis,
        rank=sm.rank,
        det_expr=_display(sm.det, exact),
        det_value=det_value,
        brackets_needed=sm.brackets_needed,
        controllable=sm.rank == 3 and sm.phi_independent and det_value != 0.0,
        phi_independent=sm.phi_independent,
        exact_geometry=exact,
        wheel_radius=params.wheel_radius,
        body_radius=params.body_radius,
        wheel_angles=tuple(params.wheel_angles),
        symbolic=sm,
    )


def analyse_modes(
    params: RobotParams,
    include_double: bool = True,
    max_failed: int | None = None,
    kinds: Sequence[str] = ("locked",),
) -> list[ModeResult]:
    """Controllability of the healthy mode, every single and (optionally) multiple failure.

    Parameters
    ----------
    params : RobotParams
    include_double : bool
        Also analyse every pair of failed wheels.
    max_failed : int, optional
        Analyse every set of up to this many failed wheels (overrides ``include_double``).
    kinds : sequence of {"locked", "free"}
        Every failed wheel takes each of these kinds in turn (every combination).

    Returns
    -------
    list of ModeResult
        Mode 0, modes 1..N, then the multiple failures in lexicographic order; with several
        kinds, each set of wheels with its kinds in order (all locked first).
    """
    allowed = ("locked", "free")
    kinds = tuple(kinds)
    if not kinds or any(k not in allowed for k in kinds) or len(set(kinds)) != len(kinds):
        raise ValueError(f"kinds must be distinct values of {', '.join(allowed)}; got {kinds!r}")
    n = params.n_wheels
    if max_failed is None:
        max_failed = 2 if include_double else 1
    if isinstance(max_failed, bool) or not isinstance(max_failed, int) or not 0 <= max_failed <= n:
        raise ValueError(f"max_failed must be an integer in 0..{n}, got {max_failed!r}")
    sets: list[tuple[int, ...]] = [()]
    for k in range(1, max_failed + 1):
        sets += list(combinations(range(1, n + 1), k))
    out = []
    for s in sets:
        for assign in product(kinds, repeat=len(s)):
            free = [w for w, kind in zip(s, assign, strict=True) if kind == "free"]
            out.append(controllability(params, s, free))
    return out


# --------------------------------------------------------------------------------------------
# Numerical cross-check (CasADi algorithmic derivatives of omnifault.model.forward_kinematics)


@dataclass(frozen=True)
class NumericCheck:
    """Numerical cross-check of one mode on a grid of headings.

    Attributes
    ----------
    phis : ndarray, shape (K,)
        Headings [rad].
    ranks : ndarray of int, shape (K,)
        SVD rank of the numerically grown accessibility distribution at each heading.
    dets : ndarray, shape (K,)
        ``det`` of the symbolic basis fields recomputed numerically (0 when rank < 3).
    field_error : float
        Max abs difference between the SymPy fields and ``forward_kinematics(p, phi, e_i)``.
    bracket_error : float
        Max abs difference between the SymPy brackets and the numerical ones.
    symbolic_rank : int
    det_value : float
        The symbolic determinant at this geometry.
    """

    phis: FloatArray
    ranks: NDArray[np.int64]
    dets: FloatArray
    field_error: float
    bracket_error: float
    symbolic_rank: int
    det_value: float

    @property
    def agrees(self) -> bool:
        """Ranks equal everywhere, determinants and fields equal to ~1e-9 relative."""
        scale = max(abs(self.det_value), 1e-300)
        det_ok = bool(np.all(np.abs(self.dets - self.det_value) <= 1e-9 * scale + 1e-15))
        return bool(
            np.all(self.ranks == self.symbolic_rank)
            and det_ok
            and self.field_error < 1e-12
            and self.bracket_error < 1e-12
        )


def numeric_check(
    params: RobotParams,
    failed_wheels: Iterable[int] = (),
    phis: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
    free: Iterable[int] = (),
) -> NumericCheck:
    """Re-derive the accessibility distribution numerically and compare with the SymPy one.

    The input fields are ``forward_kinematics(params, phi, e_i)`` (the model itself, evaluated
    as CasADi expressions) and the brackets use CasADi's exact algorithmic Jacobians; the same
    layers are grown and the rank is taken by SVD at each heading.

    Parameters
    ----------
    params : RobotParams
    failed_wheels : iterable of int
        1-based.
    phis : array_like, optional
        Headings [rad]; default 73 points on [-pi, pi].
    rng : numpy.random.Generator, optional
        Draws the positions ``x, y`` [m] (the fields must not depend on them); zero without it.
    free : iterable of int
        Those of ``failed_wheels`` that spin freely. Beyond the three-wheel radial base the
        fields are ``R_phi^T M e_i`` with ``M`` from :func:`omnifault.model.fault_twist_map`
        (SVD null spaces, floats), against the exact SymPy ``M``.
    """
    import casadi as ca

    failed = _check_failed(params, failed_wheels)
    free_set = _check_free(params, failed, free)
    res = controllability(params, failed, free_set)
    sm = res.symbolic
    grid = np.linspace(-np.pi, np.pi, 73) if phis is None else np.asarray(phis, dtype=float)
    if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)):
        raise ValueError(f"phis must be a non-empty 1-D array of finite angles, got {phis!r}")
    xy = (
        rng.uniform(-5.0, 5.0, size=(grid.size, 2)) if rng is not None else np.zeros((grid.size, 2))
    )

    q = ca.SX.sym("q", 3)
    n = params.n_wheels
    num: dict[str, Any] = {}
    locked = [w for w in failed if w not in free_set]
    M = None if _uses_inverse(params) else fault_twist_map(params, locked, free_set)
    for i in sm.working_wheels:
        e = np.zeros(n)
        e[i - 1] = 1.0
        num[f"X{i}"] = (
            forward_kinematics(params, q[2], e) if M is None else body_to_world(q[2], M @ e)
        )
    # the same bracket layers, grown and ranked numerically, independently of the symbolic basis
    base = list(num)
    layer = base
    order = list(base)
    for d in range(1, max(sm.depth_explored, 0) + 1):
        pairs = list(combinations(base, 2)) if d == 1 else [(a, b) for a in layer for b in base]
        layer = []
        for a, b in pairs:
            name = f"[{a},{b}]"
            Xa, Xb = num[a], num[b]
            num[name] = ca.mtimes(ca.jacobian(Xb, q), Xa) - ca.mtimes(ca.jacobian(Xa, q), Xb)
            layer.append(name)
            order.append(name)
    f = ca.Function(
        "lie_fields", [q], [ca.horzcat(*[num[k] for k in order])] if order else [ca.DM.zeros(3, 0)]
    )

    sym_names = [k for k in order if k in sm.vectors]
    r_, L_, phi_ = SYMBOLS.r, SYMBOLS.L, SYMBOLS.phi
    point = {r_: params.wheel_radius, L_: params.body_radius}
    lam = (
        sp.lambdify(
            phi_, sp.Matrix.hstack(*[sm.vectors[k] for k in sym_names]).subs(point), "numpy"
        )
        if sym_names
        else None
    )

    ranks = np.zeros(grid.size, dtype=np.int64)
    dets = np.zeros(grid.size)
    field_err = 0.0
    bracket_err = 0.0
    for k, ph in enumerate(grid):
        M = np.array(f(np.array([xy[k, 0], xy[k, 1], ph])), dtype=float).reshape(3, len(order))
        if M.size:
            sv = np.linalg.svd(M, compute_uv=False)
            ranks[k] = int(np.sum(sv > 1e-10 * sv[0])) if sv[0] > 0 else 0
        cols = {name: M[:, j] for j, name in enumerate(order)}
        if lam is not None:
            S = np.array(lam(ph), dtype=float).reshape(3, len(sym_names))
            for j, name in enumerate(sym_names):
                err = float(np.max(np.abs(S[:, j] - cols[name])))
                if sm.depth[name] == 0:
                    field_err = max(field_err, err)
                else:
                    bracket_err = max(bracket_err, err)
        if sm.rank == 3:
            dets[k] = float(np.linalg.det(np.column_stack([cols[b] for b in sm.basis])))
    return NumericCheck(
        phis=grid,
        ranks=ranks,
        dets=dets,
        field_error=field_err,
        bracket_error=bracket_err,
        symbolic_rank=sm.rank,
        det_value=res.det_value,
    )
