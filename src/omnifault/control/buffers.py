"""The parameter and solution arrays of one NMPC problem, shared by every back-end.

The controller writes the parameters of a step into them, the back-end solves in place on
``X`` and ``U`` and writes its statistics to ``info`` (indexed by
:class:`omnifault.control.codes.Info`). The arrays are allocated once, C-contiguous, and
never rebound (the compiled solver keeps pointers to them): assign into them
(``buffers.ref[:] = r``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from omnifault.control.codes import Info

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int32]


@dataclass(frozen=True, eq=False)
class SolverBuffers:
    """Arrays of one horizon ``N`` with ``nx`` states, ``nu`` wheels and ``M`` obstacle slots.

    Attributes
    ----------
    x0 : ndarray, shape (nx,)
        Initial state: pose and previous command [m, m, rad, rad/s...].
    ref, qw : ndarray, shape (N+1, 3)
        Reference poses and diagonal tracking weights per stage (last row: terminal).
    gamma, offset : ndarray, shape (nu,)
        Wheel effectiveness and stuck-wheel speeds [rad/s] of the model.
    mix : ndarray, shape (n_mix,)
        The wheel mix of the failed-wheel model (column-major ``nu x nu``; empty for three
        wheels, see :func:`omnifault.control.problem.mix_size`).
    wheel : ndarray, shape (nu + n_mix,)
        ``offset`` and ``mix`` in one array (they are views of it): the solver's input.
    obs : ndarray, shape (N+1, max(M, 1), 3)
        Obstacle slots ``[x, y, inflated radius]`` [m] of each stage ``k = 0..N`` (where a
        moving obstacle is predicted at ``t + k dt``; a static one the same at every stage);
        ``obs_on`` (int32, per slot) enables a slot at every stage.
    fixed : ndarray of int32, shape (nu,)
        1 for a failed wheel (its command is fixed to zero).
    term : ndarray, shape (3,)
        Terminal set centre and radius [m].
    X, U : ndarray, shapes (N+1, nx), (N, nu)
        Trajectory: initial guess in, solution out.
    info : ndarray, shape (len(Info),)
        Statistics of the last solve.
    """

    N: int
    nx: int
    nu: int
    M: int
    x0: FloatArray
    ref: FloatArray
    qw: FloatArray
    gamma: FloatArray
    offset: FloatArray
    mix: FloatArray
    wheel: FloatArray
    obs: FloatArray
    obs_on: IntArray
    fixed: IntArray
    term: FloatArray
    X: FloatArray
    U: FloatArray
    info: FloatArray

    @classmethod
    def zeros(cls, N: int, nx: int, nu: int, M: int, n_mix: int = 0) -> SolverBuffers:
        """Fresh arrays (``gamma`` ones, the mix the identity, everything else zero)."""
        wheel = np.zeros(nu + n_mix)
        if n_mix:
            wheel[nu:] = np.eye(nu).ravel(order="F")
        return cls(
            N=N, nx=nx, nu=nu, M=M,
            x0=np.zeros(nx),
            ref=np.zeros((N + 1, 3)),
            qw=np.zeros((N + 1, 3)),
            gamma=np.ones(nu),
            offset=wheel[:nu],
            mix=wheel[nu:],
            wheel=wheel,
            obs=np.zeros((N + 1, max(M, 1), 3)),
            obs_on=np.zeros(max(M, 1), dtype=np.int32),
            fixed=np.zeros(nu, dtype=np.int32),
            term=np.zeros(3),
            X=np.zeros((N + 1, nx)),
            U=np.zeros((N, nu)),
            info=np.zeros(len(Info)),
        )  # fmt: skip

    def like(self) -> SolverBuffers:
        """A new set of arrays with the same dimensions and a copy of the parameters."""
        out = SolverBuffers.zeros(self.N, self.nx, self.nu, self.M, self.mix.size)
        for name in ("x0", "ref", "qw", "gamma", "wheel", "obs", "obs_on", "fixed", "term"):
            getattr(out, name)[:] = getattr(self, name)
        return out
