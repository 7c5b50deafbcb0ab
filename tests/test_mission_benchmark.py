"""The mission benchmark (``benchmarks/mission.py``): the 60 s mission in the simulator, the
loop's overhead with and without the information bound."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


def test_mission_benchmark_reports_the_loop_overhead(benchmark_module, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]):
    mission = benchmark_module("mission")
    out = tmp_path / "mission.json"
    assert mission.main(["--repeats", "1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "no bound" in text and "overhead" in text and f"wrote {out}" in text
    r = json.loads(out.read_text())
    assert r["steps"] == r["first_run_steps"] == 600
    v = r["variants"]
    assert set(v) == {"no bound", "bound"}
    for s in v.values():
        run = s["runs"][0]
        assert run["steps"] == 600
        assert 0 < run["solve_sum_s"] < run["wall_s"]
        assert run["overhead"] == pytest.approx(1 - run["solve_sum_s"] / run["wall_s"])
        assert run["step_ms_median"] > run["loop_ms_median"] > 0
        assert run["solver_median_ms"] == pytest.approx(run["solve_ms_median"], rel=0.05)
    # the bound is computed once, after the loop
    assert v["bound"]["after_loop_ms"] > v["no bound"]["after_loop_ms"]


def test_baseline_must_hold_a_package(benchmark_module, tmp_path: Path):
    mission = benchmark_module("mission")
    with pytest.raises(FileNotFoundError, match="no omnifault package"):
        mission.measure_baseline(tmp_path, 1)
