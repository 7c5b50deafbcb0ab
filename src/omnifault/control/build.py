"""C build of the structured SQP: code generation, then compilation into the verified cache.

The stage functions of :mod:`omnifault.control.problem` are turned into C by CasADi and
compiled together with the hand-written solver ``csrc/omf_sqp.c`` (and its interface
``csrc/omf_sqp.h``) by the machine's C compiler (``$CC``, default ``gcc``) into
:mod:`omnifault.codegen.cache` (kind ``nmpc``): keyed by the SHA-256 of all sources and flags, so a
geometry is compiled once per machine (about two seconds) and later processes load it
directly; a cached library is used only if it matches its checksum record (a truncated or
overwritten file is rebuilt with a :class:`RuntimeWarning` naming the path).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import casadi as ca

from omnifault.codegen.cache import (
    BuildInfo,
    CompilerUnavailable,
    build_cached,
    default_cache_dir,
    file_sha256,
    record_path,
    verify_library,
)
from omnifault.control.problem import OCPFunctions

__all__ = [
    "CFLAGS",
    "CSRC",
    "LIBRARY",
    "BuildInfo",
    "CompilerUnavailable",
    "build_library",
    "default_cache_dir",
    "file_sha256",
    "generate_model_source",
    "record_path",
    "verify_library",
]

CSRC = Path(__file__).with_name("csrc")
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=c99", "-fno-math-errno")
#: hand-written sources compiled with the generated model
SOURCES = ("omf_sqp.c", "omf_sqp.h")
LIBRARY = "libomf_sqp.so"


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


def _read_sources() -> dict[str, str]:
    out = {}
    for name in SOURCES:
        try:
            out[name] = (CSRC / name).read_text()
        except OSError as exc:
            raise CompilerUnavailable(
                f"the solver source {CSRC / name} is missing from the installation "
                "(package data 'control/csrc/*.c', 'control/csrc/*.h')"
            ) from exc
    return out


def build_library(fns: OCPFunctions, cache_dir: str | os.PathLike[str] | None = None) -> BuildInfo:
    """Generate, compile (unless cached and verified) and return the path of the library.

    Raises
    ------
    CompilerUnavailable
        No C compiler, the sources are missing, or compilation failed.
    """
    model_c, model_h = generate_model_source(fns)
    files = {"omf_model.c": model_c, "omf_model.h": model_h, **_read_sources()}
    defines = (f"-DOMF_NU={fns.nu}", f"-DOMF_M={fns.max_obstacles}")
    return build_cached(
        "nmpc", LIBRARY, files, ["omf_sqp.c", "omf_model.c"], (*CFLAGS, *defines),
        what="NMPC solver", cache_dir=cache_dir,
        compiler_hint=", or use solver.method='ipopt'",
    )
