"""CasADi functions compiled to C: the same numbers as CasADi's virtual machine, a verified cache
and a fallback without a compiler."""

from __future__ import annotations

import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from omnifault.codegen import build_cached, compiled_function, record_path
from omnifault.codegen import functions as cgf
from omnifault.estimation._functions import bank_function
from omnifault.model import RobotParams


def _eval(fun: ca.Function, x: np.ndarray) -> np.ndarray:
    return np.asarray(fun(x)).ravel()


def test_compiled_bank_gives_the_same_numbers(tmp_path: Path) -> None:
    fun = bank_function(RobotParams(), 5).fun
    native = compiled_function(fun, cache_dir=tmp_path)
    assert native is not fun
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = rng.normal(size=fun.nnz_in(0)) * rng.choice([0.01, 1.0, 10.0])
        # the same IEEE operations in the same order: bit for bit
        np.testing.assert_array_equal(_eval(native, x), _eval(fun, x))


def test_damaged_cached_function_is_rebuilt(tmp_path: Path) -> None:
    x = ca.SX.sym("x", 3)
    fun = ca.Function("omf_test_sq", [x], [ca.sin(x) * x])
    # build into the cache without loading it here (a loaded library must not be truncated)
    name = fun.name()
    build_cached("casadi", f"lib{name}.so", {f"{name}.c": cgf.generate_source(fun)},
                 [f"{name}.c"], cgf.FLAGS, what="test", cache_dir=tmp_path)  # fmt: skip
    (lib,) = tmp_path.rglob("libomf_test_sq.so")
    lib.write_bytes(lib.read_bytes()[:100])  # truncated
    with pytest.warns(RuntimeWarning, match="not usable"):
        again = compiled_function(fun, cache_dir=tmp_path)
    assert record_path(lib).exists()
    np.testing.assert_array_equal(_eval(again, np.array([0.5, 1.0, 2.0])),
                                  _eval(fun, np.array([0.5, 1.0, 2.0])))  # fmt: skip


def test_without_a_compiler_the_function_is_evaluated_as_it_is(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    x = ca.SX.sym("x", 2)
    fun = ca.Function("omf_test_nocc", [x], [x * 2])
    monkeypatch.setenv("CC", "no-such-compiler-omf")
    monkeypatch.setattr(cgf, "_WARNED", [])
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        out = compiled_function(fun, cache_dir=tmp_path)
    assert out is fun
    assert any("no-such-compiler-omf" in str(w.message) for w in seen)
    monkeypatch.delenv("CC")
    monkeypatch.setenv("OMNIFAULT_NO_CODEGEN", "1")
    assert compiled_function(fun, cache_dir=tmp_path) is fun
