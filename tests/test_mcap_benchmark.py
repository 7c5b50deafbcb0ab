"""The MCAP overhead benchmark (``benchmarks/mcap_overhead.py``): the 60 s mission without a
log, with the observer and with write_result after it; what the candidate libraries cost."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from omnifault.cli import BENCHMARKS


def test_mcap_benchmark_reports_both_ratios(benchmark_module, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    bench = benchmark_module("mcap_overhead")
    out = tmp_path / "mcap.json"
    assert bench.main(["--repeats", "1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "observer" in text and "write-after" in text and f"wrote {out}" in text
    r = json.loads(out.read_text())
    assert r["steps"] == 600 and r["file_bytes"] > 100_000
    m, t = r["median_s"], r["times_s"]
    assert r["ratio"]["observer"] == pytest.approx(m["observer"] / m["plain"])
    assert r["ratio"]["write-after"] == pytest.approx(
        (t["run before write"][0] + t["write"][0]) / t["run before write"][0])
    assert BENCHMARKS["mcap"][0] == "mcap_overhead.py"


def test_library_candidates_are_timed_on_the_same_messages(benchmark_module) -> None:
    from _logs import short_mission

    from omnifault.sim import Simulator

    bench = benchmark_module("mcap_overhead")
    res = Simulator().run(short_mission(duration=3.0, faults=[]))
    r = bench.libraries(res)
    assert set(r) == {"encode rosbags serialize_cdr", "encode mcap-ros2-support",
                      "write mcap Writer (zstd)", "write foxglove-sdk (zstd)",
                      "omnifault.logs templates + foxglove-sdk"}
    assert all(v > 0 for v in r.values())
