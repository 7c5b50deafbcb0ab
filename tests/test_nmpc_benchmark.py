"""Smoke tests of the NMPC benchmark (script, CLI and library function): it runs, writes
its JSON, and the figures it reports are consistent. Timings are printed, never asserted."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from omnifault.cli import app
from omnifault.control.benchmark import (
    OBSTACLES,
    _DoMPCDriver,
    closed_loop,
    run_nmpc_benchmark,
)
from omnifault.control.settings import NMPCSettings
from omnifault.model import RobotParams

ROOT = Path(__file__).resolve().parents[1]


def test_quick_benchmark_sqp_vs_ipopt(tmp_path: Path) -> None:
    out = tmp_path / "nmpc.json"
    lines: list[str] = []
    res = run_nmpc_benchmark(
        quick=True, solvers=("sqp", "ipopt"), horizons=(10,), out=out, log=lines.append
    )
    data = json.loads(out.read_text())
    assert data["quick"] is True
    assert {r["solver"] for r in data["per_mode"]} == {"sqp", "ipopt"}
    assert len(data["per_mode"]) == 8
    for name in ("sqp", "ipopt"):
        s = data["solvers"][name]
        assert s["steps"] == 4 * 60
        assert s["failures"] == 0 and s["collisions"] == 0
        assert s["min_clearance_m"] > 0.0
        assert 0 < s["median_ms"] <= s["p95_ms"] <= s["p99_ms"] <= s["max_ms"]
    # same problem: the structured SQP controls no worse than Ipopt (it may find a better local
    # optimum after the fault, where it also tries a rolled-out and a cold initial guess)
    assert res["ratios"]["cost_sqp_vs_ipopt_total"] < 0.02
    for c in res["ratios"]["cost_sqp_vs_ipopt_per_mode"]:
        assert c < 0.02
    assert data["scaling"][0]["N"] == 10
    assert any("ipopt (warm) / sqp median" in line for line in lines)
    assert any("targets (structured SQP" in line for line in lines)


def test_dompc_driver_solves_the_same_problem() -> None:
    pytest.importorskip("do_mpc")
    params = RobotParams()
    s = NMPCSettings()
    r = closed_loop(_DoMPCDriver(params, s), params, s, mode=2, steps=25, fault_step=10)
    assert r.failures == 0
    assert r.collisions == 0
    assert np.isfinite(r.cost)
    assert len(r.times_ms) == 25
    assert len(OBSTACLES) == 3


def test_cli_bench_nmpc(tmp_path: Path) -> None:
    out = tmp_path / "cli.json"
    runner = CliRunner()
    res = runner.invoke(
        app,
        ["bench", "nmpc", "--quick", "--solvers", "sqp", "--horizons", "10", "--out", str(out)],
    )
    assert res.exit_code == 0, res.output
    assert "solve time vs horizon" in res.output
    assert json.loads(out.read_text())["solvers"]["sqp"]["failures"] == 0
    bad = runner.invoke(app, ["bench", "nmpc", "--solvers", "acados"])
    assert bad.exit_code == 2
    assert "allowed are sqp, ipopt, do-mpc" in bad.output


def test_benchmark_script(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("nmpc_bench", ROOT / "benchmarks" / "nmpc.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "script.json"
    res = mod.main(["--quick", "--solvers", "sqp", "--horizons", "10", "--out", str(out)])
    assert out.exists()
    assert res["solvers"]["sqp"]["waypoints_total"] == 12


def test_benchmark_with_the_rate_limit(tmp_path: Path) -> None:
    """``--max-wheel-accel``: the same closed loops with the NMPC's hard rate limit; do-mpc
    (which does not model it) is refused."""
    spec = importlib.util.spec_from_file_location("nmpc_bench", ROOT / "benchmarks" / "nmpc.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "limited.json"
    res = mod.main(["--quick", "--solvers", "sqp", "--horizons", "10", "--out", str(out),
                    "--max-wheel-accel", "25"])  # fmt: skip
    assert res["problem"]["max_wheel_accel"] == 25.0
    assert res["solvers"]["sqp"]["failures"] == 0
    with pytest.raises(SystemExit):
        mod.main(["--quick", "--solvers", "sqp,do-mpc", "--max-wheel-accel", "25"])
    with pytest.raises(ValueError, match="do-mpc"):
        run_nmpc_benchmark(quick=True, solvers=("do-mpc",), max_wheel_accel=25.0, log=None)
