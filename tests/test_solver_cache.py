"""The compiled-solver cache verifies its libraries before loading them.

Every test works in its own temporary cache directory (a copy of one pristine build), never
in the user's cache, and corrupts the library before this process has loaded it.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest

from omnifault.control import NMPC, NMPCSettings
from omnifault.control.build import (
    LIBRARY,
    CompilerUnavailable,
    build_library,
    record_path,
    verify_library,
)
from omnifault.control.native import load_library
from omnifault.control.problem import ocp_functions
from omnifault.model import RobotParams, mode_gamma

P = RobotParams()
SLOTS = 0  # the smallest model: quickest to compile


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A cache directory holding one freshly built library (never loaded)."""
    root = tmp_path_factory.mktemp("pristine")
    info = build_library(ocp_functions(P, SLOTS), root)
    assert info.compiled
    return root


@pytest.fixture()
def cache(pristine: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "cache"
    shutil.copytree(pristine, dst)
    return dst


def _lib(cache: Path) -> Path:
    (lib,) = cache.glob(f"*/{LIBRARY}")
    return lib


def _settings(cache: Path) -> NMPCSettings:
    return NMPCSettings(horizon=6, max_obstacles=SLOTS, solver={"cache_dir": str(cache)})


def test_the_build_records_the_checksum(cache: Path) -> None:
    lib = _lib(cache)
    digest = hashlib.sha256(lib.read_bytes()).hexdigest()
    assert record_path(lib).read_text().strip() == digest
    assert verify_library(lib) is None
    info = build_library(ocp_functions(P, SLOTS), cache)  # verified: used as it is
    assert info.compiled is False and info.path == lib


def _truncate(lib: Path) -> None:
    data = lib.read_bytes()
    lib.write_bytes(data[: len(data) // 3])


def _empty(lib: Path) -> None:
    lib.write_bytes(b"")


def _garbage(lib: Path) -> None:
    lib.write_bytes(np.random.default_rng(0).bytes(lib.stat().st_size))


def _no_record(lib: Path) -> None:
    record_path(lib).unlink()


@pytest.mark.parametrize("damage", [_truncate, _empty, _garbage, _no_record])
def test_a_damaged_library_is_rebuilt(cache: Path, damage) -> None:  # type: ignore[no-untyped-def]
    lib = _lib(cache)
    damage(lib)
    assert verify_library(lib) is not None
    with pytest.warns(RuntimeWarning, match=f"{lib}.*rebuilding"):
        mpc = NMPC(P, _settings(cache))
    assert mpc.solver_name == "sqp"
    assert mpc.backend.build.compiled is True  # type: ignore[attr-defined]
    assert verify_library(lib) is None
    u, info = mpc.make_step(np.zeros(3), np.array([0.3, 0.1, 0.0]), mode_gamma(0))
    assert info.status == "converged"
    assert np.hypot(*info.predicted[-1, :2]) > 0.05  # it plans a move towards the reference


def test_a_library_that_does_not_load_is_an_error_naming_it(cache: Path) -> None:
    """Bytes that match their record but are no shared library: a clear error, and the
    controller falls back to Ipopt."""
    lib = _lib(cache)
    lib.write_bytes(b"not a shared library")
    record_path(lib).write_text(hashlib.sha256(lib.read_bytes()).hexdigest() + "\n")
    with pytest.raises(CompilerUnavailable, match=str(lib)):
        load_library(lib)
    with pytest.warns(RuntimeWarning, match="falling back to solver.method='ipopt'"):
        mpc = NMPC(P, _settings(cache))
    assert mpc.solver_name == "ipopt"
    assert str(lib) in mpc.build_message
