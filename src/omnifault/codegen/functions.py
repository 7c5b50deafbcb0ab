"""CasADi functions compiled to C: the same function, evaluated natively.

:func:`compiled_function` generates C for a CasADi :class:`~casadi.Function` (CasADi's code
generator: the function's own algorithm, operation for operation), compiles it into the
verified cache of :mod:`.cache` (kind ``casadi``) and loads it with :func:`casadi.external`.
Floating-point contraction is off (``-ffp-contract=off``), so the compiled function performs the
same IEEE operations as CasADi's virtual machine and gives the same numbers; it is about ten
times faster for the filter bank of the detector (2 µs against 22 µs per evaluation). Without a
working C compiler the function is returned as it is, with one :class:`RuntimeWarning`.
"""

from __future__ import annotations

import os
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca

from omnifault.codegen.cache import CompilerUnavailable, build_cached

#: Compiler flags of generated functions.
FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-fno-math-errno", "-ffp-contract=off")

_LOADED: dict[str, ca.Function] = {}
_LOCK = threading.Lock()
_WARNED: list[bool] = []


def generate_source(fun: ca.Function) -> str:
    """C source of ``fun`` (deterministic text)."""
    with tempfile.TemporaryDirectory() as tmp:
        # generate() writes into the given prefix directory; the working directory is never
        # changed (threads of a Dask worker share it)
        cg = ca.CodeGenerator(f"{fun.name()}.c")
        cg.add(fun)
        cg.generate(tmp + os.sep)
        return Path(tmp, f"{fun.name()}.c").read_text()


def compiled_function(
    fun: ca.Function, cache_dir: str | os.PathLike[str] | None = None
) -> ca.Function:
    """``fun`` compiled to C and loaded (cached per machine and per process); ``fun`` itself
    when no C compiler works (or ``$OMNIFAULT_NO_CODEGEN`` is set)."""
    if os.environ.get("OMNIFAULT_NO_CODEGEN"):
        return fun
    name = fun.name()
    source = generate_source(fun)
    try:
        info = build_cached(
            "casadi", f"lib{name}.so", {f"{name}.c": source}, [f"{name}.c"], FLAGS,
            what=f"compiled function {name}", cache_dir=cache_dir,
        )
    except CompilerUnavailable as exc:
        if not _WARNED:
            _WARNED.append(True)
            warnings.warn(f"{exc}; evaluating CasADi functions without compiling them "
                          "(slower)", RuntimeWarning, stacklevel=2)  # fmt: skip
        return fun
    key = str(info.path)
    with _LOCK:
        loaded = _LOADED.get(key)
        if loaded is None:
            try:
                loaded = ca.external(name, key)
            except RuntimeError as exc:
                raise CompilerUnavailable(f"loading {key} failed: {exc}") from exc
            _LOADED[key] = loaded
    return loaded
