"""Shared libraries compiled from C sources into a cache keyed by their SHA-256.

A library is built once per machine from its sources, flags and compiler (the key), under
``$OMNIFAULT_CACHE_DIR/<kind>/<key>/`` (default ``~/.cache/omnifault/<kind>``; a read-only
home falls back to the temporary directory). Beside it a record ``<library>.sha256`` holds the
SHA-256 of the library as built: a cached library is used only if it matches its record, and a
missing record or a mismatch (a truncated or overwritten file) is rebuilt with a
:class:`RuntimeWarning` naming the path. All writes are atomic (temporary file + rename), so
concurrent processes and threads may build the same key safely.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

#: suffix of the checksum record beside a library
RECORD_SUFFIX = ".sha256"


class CompilerUnavailable(RuntimeError):
    """No working C compiler, or a native library cannot be built or loaded."""


@dataclass(frozen=True)
class BuildInfo:
    """Where a library came from and what it cost."""

    path: Path
    key: str
    compiled: bool
    compile_time_s: float


def default_cache_dir(kind: str) -> Path:
    """``$OMNIFAULT_CACHE_DIR/<kind>``, else ``$XDG_CACHE_HOME/omnifault/<kind>`` or
    ``~/.cache/omnifault/<kind>``."""
    env = os.environ.get("OMNIFAULT_CACHE_DIR")
    if env:
        return Path(env) / kind
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "omnifault" / kind


def compiler(hint: str = "") -> str:
    """Path of ``$CC`` (default ``gcc``); :class:`CompilerUnavailable` when missing."""
    cc = os.environ.get("CC", "gcc")
    path = shutil.which(cc)
    if path is None:
        raise CompilerUnavailable(
            f"C compiler {cc!r} not found; install gcc (or set CC){hint}"
        )
    return path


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


def _cache_key(files: dict[str, str], flags: Sequence[str], cc: str) -> str:
    h = hashlib.sha256()
    parts = [files[name] for name in sorted(files)]
    for part in (*parts, " ".join(flags), os.path.basename(cc)):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:20]


def _library_path(kind: str, root: Path, key: str, name: str, explicit_root: bool) -> Path:
    """``root/key/name``; a read-only default cache falls back to the temporary directory."""
    lib = root / key / name
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
    except OSError:
        if explicit_root:
            raise
        lib = Path(tempfile.gettempdir()) / f"omnifault-{kind}-{os.getuid()}" / key / name
        lib.parent.mkdir(parents=True, exist_ok=True)
    return lib


def _compile(
    files: dict[str, str], sources: Sequence[str], flags: Sequence[str], cc: str, lib: Path,
    what: str,
) -> None:
    """Compile into a temporary directory beside ``lib``, then move the library and its
    checksum record into place (atomically, library first)."""
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        for fname, text in files.items():
            Path(tmp, fname).write_text(text)
        out = Path(tmp, lib.name)
        cmd = [cc, *flags, "-o", str(out), *sources, "-lm"]
        try:
            proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise CompilerUnavailable(f"compiling the {what} failed: {exc}") from exc
        if proc.returncode != 0:
            raise CompilerUnavailable(
                f"compiling the {what} failed ({' '.join(cmd)}):\n{proc.stderr[-2000:]}"
            )
        digest = file_sha256(out)
        os.replace(out, lib)  # atomic: concurrent builders of the same key are harmless
        _write_atomic(record_path(lib), digest + "\n")
        for fname in files:
            dst = lib.parent / fname
            if not dst.exists():
                shutil.copyfile(Path(tmp, fname), dst)


def build_cached(
    kind: str,
    library: str,
    files: dict[str, str],
    sources: Sequence[str],
    flags: Sequence[str],
    *,
    what: str,
    cache_dir: str | os.PathLike[str] | None = None,
    compiler_hint: str = "",
) -> BuildInfo:
    """Compile ``sources`` (names among ``files``, with their text) into ``library`` unless a
    verified cached copy exists; return where it is.

    Raises
    ------
    CompilerUnavailable
        No C compiler, or compilation failed.
    """
    cc = compiler(compiler_hint)
    key = _cache_key(files, flags, cc)
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir(kind)
    lib = _library_path(kind, root, key, library, explicit_root=cache_dir is not None)
    if lib.exists():
        problem = verify_library(lib)
        if problem is None:
            return BuildInfo(path=lib, key=key, compiled=False, compile_time_s=0.0)
        warnings.warn(
            f"cached {what} {lib} is not usable ({problem}); rebuilding it",
            RuntimeWarning,
            stacklevel=3,
        )
    t0 = time.perf_counter()
    _compile(files, sources, flags, cc, lib, what)
    return BuildInfo(path=lib, key=key, compiled=True, compile_time_s=time.perf_counter() - t0)
