"""C build of the structured SQP: code generation and compilation into a verified cache.

The stage functions of :mod:`omnifault.control.problem` are turned into C by CasADi and
compiled together with the hand-written solver ``csrc/omf_sqp.c`` (and its interface
``csrc/omf_sqp.h``) by the machine's C compiler (``$CC``, default ``gcc``). The shared
library is cached under a directory keyed by the SHA-256 of all sources and flags, so a
geometry is compiled once per machine (about two seconds); later processes load it directly.

Beside the library a record ``libomf_sqp.so.sha256`` holds the SHA-256 of the library as
built. A cached library is used only if it matches its record; a missing record or a
mismatch (a truncated or overwritten file) is rebuilt with a :class:`RuntimeWarning` naming
the path. All writes are atomic (temporary file + rename), so concurrent workers may build
the same key safely.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from omnifault.control.problem import OCPFunctions

CSRC = Path(__file__).with_name("csrc")
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=c99", "-fno-math-errno")
#: hand-written sources compiled with the generated model
SOURCES = ("omf_sqp.c", "omf_sqp.h")
LIBRARY = "libomf_sqp.so"
#: suffix of the checksum record beside the library
RECORD_SUFFIX = ".sha256"


class CompilerUnavailable(RuntimeError):
    """No working C compiler, or the native solver cannot be built or loaded."""


def default_cache_dir() -> Path:
    """``$OMNIFAULT_CACHE_DIR/nmpc``, else ``$XDG_CACHE_HOME/omnifault/nmpc`` or
    ``~/.cache/omnifault/nmpc``."""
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


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


def record_path(lib: Path) -> Path:
    """The checksum record of a library: ``<lib>.sha256``."""
    return lib.with_name(lib.name + RECORD_SUFFIX)


def verify_library(lib: Path) -> str | None:
    """``None`` if ``lib`` matches its checksum record, else why not (missing, mismatch)."""
    rec = record_path(lib)
    try:
        expected = rec.read_text().strip()
    except OSError:
        return f"no checksum record {rec.name}"
    try:
        actual = file_sha256(lib)
    except OSError as exc:
        return f"unreadable ({exc})"
    if actual != expected:
        return f"SHA-256 {actual[:12]}... does not match the record {expected[:12]}..."
    return None


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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


def _cache_key(files: dict[str, str], defines: tuple[str, ...], cc: str) -> str:
    h = hashlib.sha256()
    parts = [files[name] for name in sorted(files)]
    for part in (*parts, " ".join(CFLAGS + defines), os.path.basename(cc)):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:20]


def _library_path(root: Path, key: str, explicit_root: bool) -> Path:
    """``root/key/libomf_sqp.so``; a read-only default cache falls back to the temp dir."""
    lib = root / key / LIBRARY
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
    except OSError:
        if explicit_root:
            raise
        lib = Path(tempfile.gettempdir()) / f"omnifault-nmpc-{os.getuid()}" / key / LIBRARY
        lib.parent.mkdir(parents=True, exist_ok=True)
    return lib


def _compile(files: dict[str, str], defines: tuple[str, ...], cc: str, lib: Path) -> None:
    """Compile into a temporary directory beside ``lib``, then move the library and its
    checksum record into place (atomically, library first)."""
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        for name, text in files.items():
            Path(tmp, name).write_text(text)
        out = Path(tmp, LIBRARY)
        cmd = [cc, *CFLAGS, *defines, "-o", str(out), "omf_sqp.c", "omf_model.c", "-lm"]
        try:
            proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise CompilerUnavailable(f"compiling the NMPC solver failed: {exc}") from exc
        if proc.returncode != 0:
            raise CompilerUnavailable(
                f"compiling the NMPC solver failed ({' '.join(cmd)}):\n{proc.stderr[-2000:]}"
            )
        digest = file_sha256(out)
        os.replace(out, lib)  # atomic: concurrent builders of the same key are harmless
        _write_atomic(record_path(lib), digest + "\n")
        for name in files:
            dst = lib.parent / name
            if not dst.exists():
                shutil.copyfile(Path(tmp, name), dst)


def build_library(fns: OCPFunctions, cache_dir: str | os.PathLike[str] | None = None) -> BuildInfo:
    """Generate, compile (unless cached and verified) and return the path of the library.

    Raises
    ------
    CompilerUnavailable
        No C compiler, the sources are missing, or compilation failed.
    """
    model_c, model_h = generate_model_source(fns)
    files = {"omf_model.c": model_c, "omf_model.h": model_h, **_read_sources()}
    cc = _compiler()
    defines = (f"-DOMF_NU={fns.nu}", f"-DOMF_M={fns.max_obstacles}")
    key = _cache_key(files, defines, cc)
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    lib = _library_path(root, key, explicit_root=cache_dir is not None)
    if lib.exists():
        problem = verify_library(lib)
        if problem is None:
            return BuildInfo(path=lib, key=key, compiled=False, compile_time_s=0.0)
        warnings.warn(
            f"cached NMPC solver {lib} is not usable ({problem}); rebuilding it",
            RuntimeWarning,
            stacklevel=2,
        )
    t0 = time.perf_counter()
    _compile(files, defines, cc, lib)
    return BuildInfo(path=lib, key=key, compiled=True, compile_time_s=time.perf_counter() - t0)
