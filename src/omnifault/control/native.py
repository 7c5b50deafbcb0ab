"""ctypes binding of the compiled structured SQP (``csrc/omf_sqp.h``).

:func:`load_library` loads a library built by :func:`omnifault.control.build.build_library`
and declares the signatures of its entry points; :class:`NativeSQP` keeps the option,
dual and workspace arrays of one horizon next to a :class:`SolverBuffers` and calls
``omf_solve`` on them without allocating.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from omnifault.control.buffers import SolverBuffers
from omnifault.control.build import CompilerUnavailable
from omnifault.control.codes import IntOption, RealOption, SolverStatus

_LIBS: dict[str, ctypes.CDLL] = {}

_VP = ctypes.c_void_p
_I = ctypes.c_int
_D = ctypes.c_double
#: (argument types) of every entry point, all returning int
_SIGNATURES: dict[str, list[Any]] = {
    "omf_solve": [_VP] * 18,
    "omf_evaluate": [_VP] * 14,
    "omf_work_size": [_I, _I, _I, ctypes.POINTER(ctypes.c_longlong),
                      ctypes.POINTER(ctypes.c_longlong)],
    "omf_test_riccati": [_I] + [_VP] * 9,
    "omf_test_ipm_iteration": [_I, _VP, _D] + [_VP] * 18,
    "omf_test_rows": [_VP] * 18,
}  # fmt: skip


def load_library(path: Path) -> ctypes.CDLL:
    """Load (once per process) a verified solver library.

    Raises
    ------
    CompilerUnavailable
        The file cannot be loaded as a shared library (the path is named).
    """
    key = str(path)
    if key not in _LIBS:
        try:
            lib = ctypes.CDLL(key)
        except OSError as exc:
            raise CompilerUnavailable(f"cannot load the NMPC solver library {key}: {exc}") from exc
        for name, argtypes in _SIGNATURES.items():
            fn = getattr(lib, name)
            fn.argtypes = argtypes
            fn.restype = ctypes.c_int
        _LIBS[key] = lib
    return _LIBS[key]


def work_size(lib: ctypes.CDLL, N: int, nu: int, M: int) -> tuple[int, int]:
    """Workspace sizes (doubles, ints) of ``omf_solve`` for these dimensions.

    Raises
    ------
    ValueError
        The library was compiled for other dimensions, or ``N`` is out of range.
    """
    nd, ni = ctypes.c_longlong(), ctypes.c_longlong()
    code = lib.omf_work_size(N, nu, M, ctypes.byref(nd), ctypes.byref(ni))
    if code != 0:
        raise ValueError(
            f"{SolverStatus(code).name}: N={N}, n_wheels={nu}, max_obstacles={M} do not match "
            "the compiled solver (or N is out of range)"
        )
    return int(nd.value), int(ni.value)


class NativeSQP:
    """Persistent arrays around ``omf_solve`` for one horizon (no allocation per step).

    The caller writes the parameters into ``buffers``; :meth:`solve` runs the compiled SQP
    in place on ``buffers.X``, ``buffers.U`` and the duals ``lam``, ``pi`` with the options
    ``iopt`` (:class:`IntOption`) and ``dopt`` (:class:`RealOption`).
    """

    def __init__(self, lib: ctypes.CDLL, buffers: SolverBuffers, n_rows: int) -> None:
        b = buffers
        self.lib = lib
        self.buffers = b
        nd, ni = work_size(lib, b.N, b.nu, b.M)
        self.iopt = np.zeros(len(IntOption), dtype=np.int32)
        self.dopt = np.zeros(len(RealOption))
        self.lam = np.zeros(n_rows)
        self.pi = np.zeros((b.N + 1, b.nx))
        self.work = np.zeros(nd)
        self.iwork = np.zeros(ni, dtype=np.int32)
        self._eval_work = (np.zeros(nd), np.zeros(ni, dtype=np.int32))
        self.iopt[IntOption.N], self.iopt[IntOption.NU], self.iopt[IntOption.M] = b.N, b.nu, b.M
        arrays = (
            self.iopt, self.dopt, b.x0, b.ref, b.qw, b.gamma, b.wheel, b.obs, b.obs_on,
            b.fixed, b.term, b.X, b.U, self.lam, self.pi, self.work, self.iwork, b.info,
        )  # fmt: skip
        self._ptrs = [a.ctypes.data for a in arrays]

    def solve(self) -> SolverStatus:
        """Run ``omf_solve`` (initial guess: ``iopt[IntOption.WARM]``)."""
        return SolverStatus(self.lib.omf_solve(*self._ptrs))

    def evaluate(self, buf: SolverBuffers) -> SolverStatus:
        """Cost, worst violation and gap of ``buf.X``, ``buf.U`` with ``buf``'s parameters,
        written to ``buf.info`` (a separate workspace: the warm start is untouched)."""
        b = self.buffers
        if (buf.N, buf.nx, buf.nu, buf.M) != (b.N, b.nx, b.nu, b.M):
            raise ValueError(
                f"buffers of (N, nx, nu, M) = {(buf.N, buf.nx, buf.nu, buf.M)} given to a "
                f"solver of {(b.N, b.nx, b.nu, b.M)}"
            )
        work, iwork = self._eval_work
        arrays = (
            self.iopt, self.dopt, buf.ref, buf.qw, buf.gamma, buf.wheel, buf.obs, buf.obs_on,
            buf.term, buf.X, buf.U, work, iwork, buf.info,
        )  # fmt: skip
        return SolverStatus(self.lib.omf_evaluate(*(a.ctypes.data for a in arrays)))
