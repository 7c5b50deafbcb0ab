"""The NMPC benchmark (``benchmarks/nmpc.py``): its closed loop is the simulator's, its figures
are those of the loop it replaced, and ``omnifault bench nmpc`` launches it. Timings are
printed, never asserted."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from omnifault.control import NMPC, NMPCSettings, WaypointReference
from omnifault.model import RobotParams, clearance, mode_gamma, step_exact
from omnifault.sim import Simulator

P3 = RobotParams()

#: Closed-loop costs of the quick run (60 steps, lock after 20) of the benchmark's former own
#: loop (exact plant stepped by hand), per mode 0-3.
QUICK_COSTS = {
    "sqp": [5.718547932871015, 10.218628166684557, 6.248707053600812, 8.032195223307477],
    "ipopt": [5.7185391340767335, 15.554860213132851, 6.248702838099029, 8.032185437052789],
}


@pytest.fixture(scope="module")
def nmpc(benchmark_module) -> ModuleType:
    return benchmark_module("nmpc")


@pytest.fixture(scope="module")
def drivers(benchmark_module) -> ModuleType:
    return benchmark_module("drivers")


def test_quick_benchmark_reproduces_the_former_loop(nmpc, tmp_path: Path) -> None:
    out = tmp_path / "nmpc.json"
    lines: list[str] = []
    res = nmpc.run_nmpc_benchmark(
        quick=True, solvers=("sqp", "ipopt"), horizons=(10,), out=out, log=lines.append
    )
    data = json.loads(out.read_text())
    assert data["quick"] is True
    assert [(r["solver"], r["mode"]) for r in data["per_mode"]] == [
        (s, m) for s in ("sqp", "ipopt") for m in range(4)
    ]
    for row in data["per_mode"]:
        assert row["closed_loop_cost"] == pytest.approx(
            QUICK_COSTS[row["solver"]][row["mode"]], rel=1e-6)
        assert row["steps"] == 60 and row["statuses"] == {"converged": 60}
    for name in ("sqp", "ipopt"):
        s = data["solvers"][name]
        assert s["steps"] == 4 * 60
        assert s["failures"] == 0 and s["collisions"] == 0
        assert s["min_clearance_m"] > 0.0
        assert 0 < s["median_ms"] <= s["p95_ms"] <= s["p99_ms"] <= s["max_ms"]
    # after the fault the structured SQP keeps the better local optimum in mode 1
    assert res["ratios"]["cost_sqp_vs_ipopt_per_mode"][1] == pytest.approx(-0.3431, abs=1e-3)
    assert data["scaling"][0]["N"] == 10 and data["scaling"][0]["steps"] == 240
    assert any("ipopt (warm) / sqp median" in line for line in lines)
    assert any("targets (structured SQP" in line for line in lines)


def test_closed_loop_equals_the_exact_plant_stepped_by_hand(nmpc, drivers) -> None:
    """The simulator's loop with perfect state and the true fault is the loop the benchmark
    used to run itself: same commands, same poses, same cost."""
    s = NMPCSettings(horizon=10)
    steps, fault_step, mode = 30, 12, 2
    planner = drivers.RecordingPlanner(drivers.make_planner("sqp", P3, s, nmpc.FOOTPRINT))
    loop = nmpc.closed_loop(Simulator(), planner, "sqp", mode, steps, fault_step)

    mpc = NMPC(P3, s, nmpc.FOOTPRINT)
    mpc.set_obstacles(list(nmpc.OBSTACLES))
    x = np.zeros(3)
    ref = WaypointReference(np.asarray(nmpc.WAYPOINTS), x, s, tolerance=0.10)
    cost, u_prev, clear = 0.0, np.zeros(3), []
    for t in range(steps):
        gamma = mode_gamma(mode if t >= fault_step else 0)
        u, info = mpc.make_step(x, ref.update(x), gamma)
        x = step_exact(P3, x, u, s.dt, gamma)
        qw, _ = drivers.heading_weights(s, gamma)
        cost += nmpc._stage_cost(x, info.reference[1], qw, u, u_prev, s)
        c = clearance(x, list(nmpc.OBSTACLES), nmpc.FOOTPRINT)
        cost += s.slack_weight * float(np.maximum(0.0, s.obstacle_margin - c).sum())
        clear.append(float(c.min()))
        u_prev = u
    assert loop.cost == cost
    assert loop.min_clearance_m == min(clear)
    assert len(loop.times_ms) == len(loop.iterations) == steps
    assert loop.failures == 0 and loop.waypoints == 3


def test_heading_weights_follow_the_fault(drivers) -> None:
    s = NMPCSettings()
    sw, tw = drivers.heading_weights(s, np.ones(3))
    assert sw.tolist() == list(s.state_weight) and tw.tolist() == list(s.terminal_weight)
    sw, tw = drivers.heading_weights(s, np.array([1.0, 0.0, 1.0]))
    assert sw[2] == s.state_weight[2] * s.fault_heading_scale
    assert tw[2] == s.terminal_weight[2] * s.fault_heading_scale
    sw, _ = drivers.heading_weights(s, np.ones(3), offset=np.array([0.0, 0.0, 2.0]))
    assert sw[2] == s.state_weight[2] * s.fault_heading_scale


def test_dompc_planner_solves_the_same_problem(nmpc, drivers) -> None:
    pytest.importorskip("do_mpc")
    s = NMPCSettings()
    sim = Simulator()
    dompc = drivers.RecordingPlanner(drivers.make_planner("do-mpc", P3, s, nmpc.FOOTPRINT))
    sqp = drivers.RecordingPlanner(drivers.make_planner("sqp", P3, s, nmpc.FOOTPRINT))
    healthy = nmpc.closed_loop(sim, dompc, "do-mpc", 0, 25, 10)
    # the same problem: without a fault, the same closed loop to within the solvers' tolerances
    ref = nmpc.closed_loop(sim, sqp, "sqp", 0, 25, 10)
    assert healthy.cost == pytest.approx(ref.cost, rel=1e-5)
    assert healthy.min_clearance_m == pytest.approx(ref.min_clearance_m, abs=1e-6)
    r = nmpc.closed_loop(sim, dompc, "do-mpc", 2, 25, 10)
    assert r.failures == 0 and r.collisions == 0
    assert r.statuses == {"converged": 25}
    assert len(r.times_ms) == 25 and min(r.iterations) > 0
    # after the lock do-mpc may still command the dead wheel (the NMPC holds it at 0): its loop
    # differs, within a few per cent
    assert r.cost == pytest.approx(nmpc.closed_loop(sim, sqp, "sqp", 2, 25, 10).cost, rel=0.1)


def _omnifault(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "omnifault.cli", *args], capture_output=True,
                          text=True, timeout=300, check=False)


def test_cli_bench_nmpc_launches_the_script(tmp_path: Path) -> None:
    out = tmp_path / "cli.json"
    res = _omnifault("bench", "nmpc", "--quick", "--solvers", "sqp", "--horizons", "10",
                     "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "solve time vs horizon" in res.stdout and f"wrote {out}" in res.stdout
    data = json.loads(out.read_text())
    s = data["solvers"]["sqp"]
    assert s["steps"] == 240 and s["failures"] == 0 and s["waypoints_total"] == 12
    assert s["closed_loop_cost"] == pytest.approx(sum(QUICK_COSTS["sqp"]), rel=1e-6)
    bad = _omnifault("bench", "nmpc", "--solvers", "acados")
    assert bad.returncode == 2
    assert "allowed are sqp, ipopt, do-mpc" in bad.stderr


def test_benchmark_with_the_rate_limit(nmpc, tmp_path: Path) -> None:
    """``--max-wheel-accel``: the same closed loops with the NMPC's hard rate limit and the
    motors limited alike; do-mpc (which does not model it) is refused."""
    out = tmp_path / "limited.json"
    res = nmpc.main(["--quick", "--solvers", "sqp", "--horizons", "10", "--out", str(out),
                     "--max-wheel-accel", "25"])  # fmt: skip
    assert res["problem"]["max_wheel_accel"] == 25.0
    assert res["solvers"]["sqp"]["failures"] == 0
    assert res["solvers"]["sqp"]["collisions"] == 0
    with pytest.raises(SystemExit):
        nmpc.main(["--quick", "--solvers", "sqp,do-mpc", "--max-wheel-accel", "25"])
    with pytest.raises(ValueError, match="do-mpc"):
        nmpc.run_nmpc_benchmark(quick=True, solvers=("do-mpc",), max_wheel_accel=25.0, log=None)
