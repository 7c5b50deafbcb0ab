"""The active-diagnosis benchmark (``benchmarks/active_diagnosis.py``) in its quick mode: what
it computes, not how fast."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from omnifault.cli import BENCHMARKS


def test_quick_mode_scores_the_self_test_and_the_blind_start(
    benchmark_module, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ad = benchmark_module("active_diagnosis")
    out = tmp_path / "ad.json"
    r = ad.main(["--quick", "--profiles", "default", "--out", str(out)])
    text = capsys.readouterr().out
    assert "self-test, profile default" in text and "blind start" in text
    assert json.loads(out.read_text())["seeds"] == 3
    grid = r["profiles"]["default"]
    assert set(grid) == {f"{c}/{label}" for c in ("nominal", "lag")
                         for label, _ in ad.fault_cases()}  # fmt: skip
    for s in grid.values():
        rows = s["rows"]
        assert s["runs"] == len(rows) == 3
        assert s["correct"] == pytest.approx(sum(x["correct"] for x in rows) / 3)
        assert sum(s["verdicts"].values()) == 3
        assert s["displacement_max_m"] == max(x["displacement_m"] for x in rows)
    # the healthy robot is healthy and a locked wheel is found, on and off the model
    for cell in ("nominal", "lag"):
        assert grid[f"{cell}/healthy"]["correct"] == 1.0
        for j in (1, 2, 3):
            assert grid[f"{cell}/wheel {j} locked"]["correct"] == 1.0
            assert grid[f"{cell}/wheel {j} locked"]["displacement_max_m"] <= 0.03
    assert ad.correct("wheel 2 stuck", type("R", (), {"verdict": "fault", "wheel": 2,
                                                      "kind": "partial"})()) == (True, False)
    b = r["blind_start"]
    assert b["runs"] == 2 and b["detected_right"] == 2 and b["self_test_right"] == 2
    # blind along the first leg: the passive delay is at least the blind time counted
    assert b["blind_median_s"] >= 5.0 and b["delay_median_s"] >= b["blind_median_s"]
    # probing inside the mission: a blind-start locked wheel found well before the turn
    pb = r["probing_blind_start"]["default"]
    assert pb["runs"] == 9 and len(pb["rows"]) == 18
    for j in (1, 2, 3):
        case = pb["by_case"][f"wheel {j} locked"]
        assert case["auto"]["delay_median_s"] < case["off"]["delay_median_s"] / 2
        assert case["auto"]["right_kind"] == case["off"]["right_kind"] == 1.0
    assert pb["off"]["probing_median_s"] == 0.0 and pb["auto"]["excursion_max_m"] <= 0.03
    ow = r["probing_other_wheel"]
    assert ow["runs"] == 16 and ow["off"]["excess_max_s"] == 0.0
    for name in ("off", *ad.PROBE_VARIANTS):
        assert ow[name]["missed"] == 0  # a visible wheel's fault is decided with or without
    pc = r["probing_cost"]
    assert pc["missions"] == 4 and pc["false_alarms"] == [0, 0] and pc["collisions"] == [0, 0]
    assert pc["arrival_ratio_max"] <= 1.03 and pc["probing_median_s"] > 0
    cost = r["blindness_cost"]
    every = cost["default_every"]
    assert cost["forecast_us"] > 0 and set(cost["step_ms"]) == {"1", str(every), "1000"}


def test_probing_blind_start_on_another_plant_alone(
    benchmark_module, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ad = benchmark_module("active_diagnosis")
    out = tmp_path / "ad.json"
    r = ad.main(["--seeds", "0", "--blind-seeds", "0", "--other-seeds", "0", "--probe-runs", "9",
                 "--probe-plants",
                 "lag", "--probe-variants", "default,wheel-5", "--profiles", "default",
                 "--healthy-seeds", "0", "--skip-cost", "--out", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert "self-test" not in text and "healthy missions" not in text
    assert r["profiles"] == {} and r["probing_cost"]["missions"] == 0
    assert r["probing_other_wheel"]["runs"] == 0
    assert set(r["probing_blind_start"]) == {"default/lag", "default/lag/wheel-5"}
    pb = r["probing_blind_start"]["default/lag"]
    old = r["probing_blind_start"]["default/lag/wheel-5"]
    assert len(pb["rows"]) == len(old["rows"]) == 18
    # the passive runs are the same runs; the corner wave finds a locked wheel sooner
    assert pb["off"] == old["off"]
    assert pb["auto"]["delay_median_s"] < old["auto"]["delay_median_s"]
    # a motor lag of 80-150 ms: a blind locked wheel still found well before the turn
    for j in (1, 2, 3):
        case = pb["by_case"][f"wheel {j} locked"]
        assert case["auto"]["delay_median_s"] < case["off"]["delay_median_s"] / 2
        assert case["auto"]["right_kind"] == 1.0
    with pytest.raises(SystemExit):
        ad.main(["--probe-plants", "ice"])
    assert "--probe-plants: 'ice' is not one of" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ad.main(["--probe-variants", "loud"])
    assert "--probe-variants: 'loud' is not one of" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ad.main(["--cost-variant", "loud"])
    assert "--cost-variant: 'loud' is not one of" in capsys.readouterr().err


def test_registered_with_the_bench_launcher() -> None:
    assert BENCHMARKS["active-diagnosis"][0] == "active_diagnosis.py"
