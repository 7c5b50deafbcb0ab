"""Native code: compiling generated C into shared libraries kept in a verified cache.

The NMPC's structured SQP (:mod:`omnifault.control.build`) and the detector's filter bank
(:mod:`omnifault.estimation`) are CasADi expressions turned into C and compiled by the
machine's C compiler once per machine; :mod:`.cache` keeps the libraries, :mod:`.functions`
loads a compiled CasADi function.
"""

from omnifault.codegen.cache import (
    BuildInfo,
    CompilerUnavailable,
    build_cached,
    default_cache_dir,
    file_sha256,
    record_path,
    verify_library,
)
from omnifault.codegen.functions import compiled_function

__all__ = [
    "BuildInfo",
    "CompilerUnavailable",
    "build_cached",
    "compiled_function",
    "default_cache_dir",
    "file_sha256",
    "record_path",
    "verify_library",
]
