"""The codes that cross the C boundary: Python enums against ``csrc/omf_sqp.h``, options
written from the settings, and the solver's dimension checks (``BADDIMS``)."""

from __future__ import annotations

import ctypes
import re
from enum import IntEnum
from pathlib import Path

import numpy as np
import pytest

from omnifault.control import NMPC, NMPCSettings, SolverSettings, codes
from omnifault.control.build import CSRC
from omnifault.control.codes import (
    Info,
    IntOption,
    IpmStat,
    RealOption,
    SolverStatus,
    WarmStart,
)
from omnifault.control.sqp_backend import int_options, real_options
from omnifault.model import RobotParams, mode_gamma

HEADER = (CSRC / "omf_sqp.h").read_text()
SOURCE = (CSRC / "omf_sqp.c").read_text()

#: C enumeration -> (Python enum, prefix of the C names)
MIRRORS: dict[str, tuple[type[IntEnum], str]] = {
    "omf_status": (SolverStatus, "OMF_"),
    "omf_warm": (WarmStart, "OMF_WARM_"),
    "omf_int_option": (IntOption, "IO_"),
    "omf_real_option": (RealOption, "DO_"),
    "omf_info": (Info, "INF_"),
    "omf_ipm_stat": (IpmStat, "IPS_"),
}
#: enumerations of array indices (they end with a *_LEN entry)
ARRAYS = {"omf_int_option", "omf_real_option", "omf_info", "omf_ipm_stat"}


def _strip_comments(text: str) -> str:
    return re.sub(r"/\*.*?\*/", "", text, flags=re.S)


def parse_enums(text: str) -> dict[str, dict[str, int]]:
    """``enum name { A = 0, B, ... };`` blocks as name -> {member: value} (C semantics: a
    member without a value is the previous one plus one)."""
    out: dict[str, dict[str, int]] = {}
    for name, body in re.findall(r"enum\s+(\w+)\s*\{(.*?)\}", _strip_comments(text), re.S):
        members: dict[str, int] = {}
        value = -1
        for item in (i.strip() for i in body.split(",")):
            if not item:
                continue
            m = re.fullmatch(r"(\w+)(?:\s*=\s*(-?\d+))?", item)
            assert m, f"cannot parse enumerator {item!r} of enum {name}"
            value = int(m.group(2)) if m.group(2) is not None else value + 1
            members[m.group(1)] = value
        out[name] = members
    return out


def test_parser_follows_c_semantics() -> None:
    parsed = parse_enums("enum e { A = 3, B, /* note, with a comma */ C = 7, D };")
    assert parsed == {"e": {"A": 3, "B": 4, "C": 7, "D": 8}}


@pytest.mark.parametrize("c_name", sorted(MIRRORS))
def test_python_enum_mirrors_the_header(c_name: str) -> None:
    enums = parse_enums(HEADER)
    assert c_name in enums, f"enum {c_name} missing from omf_sqp.h"
    py, prefix = MIRRORS[c_name]
    c_members = dict(enums[c_name])
    length = c_members.pop(f"{prefix}LEN", None)
    if c_name in ARRAYS:  # indices into an array: the *_LEN entry is its size
        assert length == len(py), f"{prefix}LEN = {length}, Python has {len(py)} members"
    else:
        assert length is None
    expected = {f"{prefix}{m.name}": int(m) for m in py}
    assert c_members == expected


def test_every_header_enum_is_mirrored() -> None:
    assert set(parse_enums(HEADER)) == set(MIRRORS)


def test_limits_mirror_the_header() -> None:
    defines = dict(re.findall(r"#define\s+(OMF_MAX_\w+)\s+(\d+)", HEADER))
    assert int(defines["OMF_MAX_N"]) == codes.MAX_HORIZON
    assert int(defines["OMF_MAX_M"]) == codes.MAX_OBSTACLE_SLOTS


def test_the_source_defines_no_codes_of_its_own() -> None:
    """One place for the codes: the .c file includes the header and defines none again."""
    src = _strip_comments(SOURCE)
    assert '#include "omf_sqp.h"' in src
    assert parse_enums(src) == {}
    assert not re.search(r"enum\s*\{", src)
    assert not re.search(r"#define\s+(OMF_(CONVERGED|MAXITER|BADDIMS)|IO_|DO_|INF_)", src)


def test_no_bare_tuning_numbers_in_the_algorithm() -> None:
    """The line search, fraction to the boundary and interior-point tolerances come from the
    options; the remaining safeguards are named constants."""
    after = SOURCE.split("#define OMF_LS_TINY_DECREASE", 1)[1].split("\n", 1)[1]
    body = _strip_comments(after)
    for literal in ("1e-4", "0.995", "1e-8", "1e-14", "1e-10", "1.2", "0.9", "1e-12"):
        assert not re.search(rf"(?<![\w.]){re.escape(literal)}(?![\w.])", body), literal
    assert re.search(r"alpha \*= o->backtrack", body)


# --- options from the settings ----------------------------------------------------------------


def test_every_option_is_written_from_the_settings() -> None:
    s = NMPCSettings()
    from omnifault.control.problem import ocp_functions

    fns = ocp_functions(RobotParams(), s.max_obstacles)
    assert set(real_options(fns, s)) == set(RealOption)
    set_by_solver = {IntOption.N, IntOption.NU, IntOption.M, IntOption.WARM}
    assert set(int_options(fns, s)) | set_by_solver == set(IntOption)
    assert not set(int_options(fns, s)) & set_by_solver


def test_tuning_options_reach_the_compiled_solver() -> None:
    so = {
        "line_search_armijo": 1e-3,
        "line_search_backtrack": 0.7,
        "fraction_to_boundary": 0.99,
        "qp_tol_primal": 1e-9,
        "qp_tol_dual": 1e-7,
    }
    m = NMPC(RobotParams(), NMPCSettings(horizon=8, solver=so))
    dopt = m.backend.core.dopt  # type: ignore[attr-defined]
    assert dopt[RealOption.ARMIJO] == 1e-3
    assert dopt[RealOption.LS_BACKTRACK] == 0.7
    assert dopt[RealOption.FRAC_BOUNDARY] == 0.99
    assert dopt[RealOption.TOL_QP_PRIMAL] == 1e-9
    assert dopt[RealOption.TOL_QP_DUAL] == 1e-7
    u, info = m.make_step(np.zeros(3), np.array([0.5, 0.2, 0.0]), mode_gamma(0))
    assert info.status == "converged"


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("line_search_armijo", 0.0),
        ("line_search_armijo", 0.5),
        ("line_search_backtrack", 1.0),
        ("line_search_backtrack", 0.0),
        ("fraction_to_boundary", 1.0),
        ("fraction_to_boundary", 0.2),
        ("qp_tol_primal", 0.0),
        ("qp_tol_primal", 1.0),
        ("qp_tol_dual", -1e-6),
    ],
)
def test_tuning_options_are_range_checked(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        SolverSettings(**{field: value})


def test_every_solver_field_is_documented() -> None:
    for name, f in SolverSettings.model_fields.items():
        assert f.description, f"SolverSettings.{name} has no description"


# --- dimension checks ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sqp() -> NMPC:
    return NMPC(RobotParams(), NMPCSettings(horizon=5, max_obstacles=2))


def test_consistent_dimensions_solve(sqp: NMPC) -> None:
    u, info = sqp.make_step(np.zeros(3), np.array([0.3, 0.0, 0.0]), mode_gamma(0))
    assert info.status == "converged"


@pytest.mark.parametrize(
    ("index", "value"),
    [
        (IntOption.NU, 4),  # a four-wheel problem given to the three-wheel library
        (IntOption.NU, 0),
        (IntOption.M, 3),  # more obstacle slots than compiled
        (IntOption.M, -1),
        (IntOption.N, 0),
        (IntOption.N, codes.MAX_HORIZON + 1),
    ],
)
def test_bad_dimensions_return_baddims(sqp: NMPC, index: IntOption, value: int) -> None:
    core = sqp.backend.core  # type: ignore[attr-defined]
    b = sqp.backend.buffers
    X0 = b.X.copy()
    saved = int(core.iopt[index])
    core.iopt[index] = value
    try:
        b.info[:] = -1.0
        assert core.solve() == SolverStatus.BADDIMS
        assert b.info[Info.STATUS] == SolverStatus.BADDIMS
        assert b.info[Info.SQP_ITER] == 0
        np.testing.assert_array_equal(b.X, X0)  # nothing else touched
    finally:
        core.iopt[index] = saved
    assert core.solve() != SolverStatus.BADDIMS


@pytest.mark.parametrize(
    ("N", "nu", "M"),
    [(5, 4, 2), (5, 3, 1), (0, 3, 2), (codes.MAX_HORIZON + 1, 3, 2), (-3, 3, 2)],
)
def test_work_size_refuses_other_dimensions(sqp: NMPC, N: int, nu: int, M: int) -> None:
    from omnifault.control.native import work_size

    lib = sqp.backend.core.lib  # type: ignore[attr-defined]
    nd, ni = ctypes.c_longlong(-1), ctypes.c_longlong(-1)
    code = lib.omf_work_size(N, nu, M, ctypes.byref(nd), ctypes.byref(ni))
    assert code == SolverStatus.BADDIMS
    assert nd.value == -1  # not written
    with pytest.raises(ValueError, match="BADDIMS"):
        work_size(lib, N, nu, M)


def test_header_is_package_data() -> None:
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert '"control/csrc/*.h"' in text
