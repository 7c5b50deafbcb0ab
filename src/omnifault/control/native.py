"""C build of the structured SQP: code generation, compilation (cached) and the ctypes binding.

The stage functions of :mod:`omnifault.control.problem` are turned into C by CasADi and
compiled together with the hand-written solver ``csrc/omf_sqp.c`` by the machine's C
compiler (``$CC``, default ``gcc``). The shared library is cached under a directory keyed by
the SHA-256 of all sources and flags, so a geometry is compiled once per machine (about a
second); later processes load it directly. Writes are atomic (temporary file + rename), so
concurrent workers may build the same key safely.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from omnifault.control.problem import OCPFunctions

CSRC = Path(__file__).with_name("csrc")
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=c99", "-fno-math-errno")

#: integer options (see ``omf_sqp.c``)
IO_N, IO_NU, IO_M, IO_MAXSQP, IO_MAXIPM, IO_WARM, IO_TERM_ON, IO_MAXLS, IO_CURV, IO_LEN = range(10)
#: real options
(
    DO_TOL_DU,
    DO_TOL_DX,
    DO_TOL_EQ,
    DO_TOL_MU,
    DO_RHO,
    DO_DT,
    DO_RW,
    DO_RDW,
    DO_UMAX,
    DO_DUAL_FLOOR,
    DO_LEN,
) = range(11)
#: info fields
(
    INF_STATUS,
    INF_SQP_ITER,
    INF_IPM_ITER,
    INF_COST,
    INF_MAX_VIOL,
    INF_GAP,
    INF_STEP,
    INF_MERIT,
    INF_IPM_FAIL,
    INF_LS_STEPS,
    INF_TERM_VIOL,
    INF_LEN,
) = range(12)

#: C status codes
CONVERGED, MAXITER, LINESEARCH, QPFAIL, NONFINITE, BADDIMS = range(6)


class CompilerUnavailable(RuntimeError):
    """No working C compiler: the native solver cannot be built."""


def default_cache_dir() -> Path:
    env = os.environ.get("OMNIFAULT_CACHE_DIR")
    if env:
        return Path(env) / "nmpc"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "omnifault" / "nmpc"


def _compiler() -> str:
    cc = os.environ.get("CC", "gcc")
    path = shutil.which(cc)
    if path is None:
        raise CompilerUnavailable(
            f"C compiler {cc!r} not found; install gcc (or set CC), or use solver.method='ipopt'"
        )
    return path


def generate_model_source(fns: OCPFunctions) -> tuple[str, str]:
    """C source and header of the stage and terminal functions (deterministic text)."""
    with tempfile.TemporaryDirectory() as tmp:
        # generate() writes into the given prefix directory; the process's working directory
        # is never changed (threads of a Dask worker share it)
        cg = ca.CodeGenerator("omf_model.c", {"with_header": True})
        cg.add(fns.stage)
        cg.add(fns.terminal)
        cg.generate(tmp + os.sep)
        src = Path(tmp, "omf_model.c").read_text()
        hdr = Path(tmp, "omf_model.h").read_text()
    return src, hdr


@dataclass(frozen=True)
class BuildInfo:
    """Where the library came from and what it cost."""

    path: Path
    key: str
    compiled: bool
    compile_time_s: float


def build_library(fns: OCPFunctions, cache_dir: str | os.PathLike[str] | None = None) -> BuildInfo:
    """Generate, compile (unless cached) and return the path of the solver library."""
    model_c, model_h = generate_model_source(fns)
    try:
        solver_c = (CSRC / "omf_sqp.c").read_text()
    except OSError as exc:
        raise CompilerUnavailable(
            f"the solver source {CSRC / 'omf_sqp.c'} is missing from the installation "
            "(package data 'control/csrc/*.c')"
        ) from exc
    cc = _compiler()
    defines = (f"-DOMF_NU={fns.nu}", f"-DOMF_M={fns.max_obstacles}")
    h = hashlib.sha256()
    for part in (model_c, model_h, solver_c, " ".join(CFLAGS + defines), os.path.basename(cc)):
        h.update(part.encode())
        h.update(b"\0")
    key = h.hexdigest()[:20]
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    lib = root / key / "libomf_sqp.so"
    if lib.exists():
        return BuildInfo(path=lib, key=key, compiled=False, compile_time_s=0.0)
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
    except OSError:
        if cache_dir is not None:
            raise
        # read-only home: build in the temporary directory instead
        lib = Path(tempfile.gettempdir()) / f"omnifault-nmpc-{os.getuid()}" / key / lib.name
        if lib.exists():
            return BuildInfo(path=lib, key=key, compiled=False, compile_time_s=0.0)
        lib.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        Path(tmp, "omf_model.c").write_text(model_c)
        Path(tmp, "omf_model.h").write_text(model_h)
        Path(tmp, "omf_sqp.c").write_text(solver_c)
        out = Path(tmp, "libomf_sqp.so")
        cmd = [cc, *CFLAGS, *defines, "-o", str(out), "omf_sqp.c", "omf_model.c", "-lm"]
        try:
            proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise CompilerUnavailable(f"compiling the NMPC solver failed: {exc}") from exc
        if proc.returncode != 0:
            raise CompilerUnavailable(
                f"compiling the NMPC solver failed ({' '.join(cmd)}):\n{proc.stderr[-2000:]}"
            )
        os.replace(out, lib)  # atomic: concurrent builders of the same key are harmless
        for name in ("omf_model.c", "omf_model.h", "omf_sqp.c"):
            dst = lib.parent / name
            if not dst.exists():
                shutil.copyfile(Path(tmp, name), dst)
    return BuildInfo(path=lib, key=key, compiled=True, compile_time_s=time.perf_counter() - t0)


_LIBS: dict[str, ctypes.CDLL] = {}


def load_library(path: Path) -> ctypes.CDLL:
    key = str(path)
    if key not in _LIBS:
        lib = ctypes.CDLL(key)
        vp = ctypes.c_void_p
        lib.omf_solve.argtypes = [vp] * 18
        lib.omf_solve.restype = ctypes.c_int
        lib.omf_evaluate.argtypes = [vp] * 14
        lib.omf_evaluate.restype = ctypes.c_int
        lib.omf_work_size.argtypes = [
            ctypes.c_int,
            ctypes.c_int,
            ctypes.c_int,
            ctypes.POINTER(ctypes.c_longlong),
            ctypes.POINTER(ctypes.c_longlong),
        ]
        lib.omf_work_size.restype = ctypes.c_int
        _LIBS[key] = lib
    return _LIBS[key]


class SolverBuffers:
    """The parameter and solution buffers every NMPC back-end shares (allocated once)."""

    def _alloc(self, fns: OCPFunctions, N: int) -> None:
        nx, nu, m = fns.nx, fns.nu, fns.max_obstacles
        self.N, self.nx, self.nu, self.M = N, nx, nu, m
        self.x0 = np.zeros(nx)
        self.ref = np.zeros((N + 1, 3))
        self.qw = np.zeros((N + 1, 3))
        self.gamma = np.ones(nu)
        self.offset = np.zeros(nu)
        self.obs = np.zeros((max(m, 1), 3))
        self.obs_on = np.zeros(max(m, 1), dtype=np.int32)
        self.fixed = np.zeros(nu, dtype=np.int32)
        self.term = np.zeros(3)
        self.X = np.zeros((N + 1, nx))
        self.U = np.zeros((N, nu))
        self.info = np.zeros(INF_LEN)


class NativeSQP(SolverBuffers):
    """Persistent buffers around ``omf_solve`` for one horizon (no allocation per step).

    Inputs are copied into the buffers by the caller (attributes below), then
    :meth:`solve` runs the compiled SQP in place on ``X``, ``U``, ``lam``, ``pi``.
    """

    def __init__(self, fns: OCPFunctions, N: int, lib: ctypes.CDLL) -> None:
        self.lib = lib
        self._alloc(fns, N)
        nx, nu, m = self.nx, self.nu, self.M
        nd, ni = ctypes.c_longlong(), ctypes.c_longlong()
        if lib.omf_work_size(N, nu, m, ctypes.byref(nd), ctypes.byref(ni)) != 0:
            raise ValueError(f"invalid dimensions N={N}, n_wheels={nu}, max_obstacles={m}")
        self.n_rows = N * fns.n_stage_rows + fns.n_terminal_rows
        self.iopt = np.zeros(IO_LEN, dtype=np.int32)
        self.dopt = np.zeros(DO_LEN)
        self.lam = np.zeros(self.n_rows)
        self.pi = np.zeros((N + 1, nx))
        self.work = np.zeros(int(nd.value))
        self.iwork = np.zeros(int(ni.value), dtype=np.int32)
        self.iopt[IO_N], self.iopt[IO_NU], self.iopt[IO_M] = N, nu, m
        arrays = (
            self.iopt, self.dopt, self.x0, self.ref, self.qw, self.gamma, self.offset, self.obs,
            self.obs_on, self.fixed, self.term, self.X, self.U, self.lam, self.pi, self.work,
            self.iwork, self.info,
        )  # fmt: skip
        self._ptrs = [a.ctypes.data for a in arrays]
        self._eval_ptrs = [
            self.iopt.ctypes.data, self.dopt.ctypes.data, self.ref.ctypes.data,
            self.qw.ctypes.data, self.gamma.ctypes.data, self.offset.ctypes.data,
            self.obs.ctypes.data, self.obs_on.ctypes.data, self.term.ctypes.data,
            self.X.ctypes.data, self.U.ctypes.data, self.work.ctypes.data,
            self.iwork.ctypes.data, self.info.ctypes.data,
        ]  # fmt: skip

    def solve(self) -> int:
        return int(self.lib.omf_solve(*self._ptrs))

    def evaluate(self) -> int:
        """Cost and worst violation of the trajectory in ``X``, ``U`` (written to ``info``)."""
        return int(self.lib.omf_evaluate(*self._eval_ptrs))
