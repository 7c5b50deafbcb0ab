"""Campaign statistics checked on a hand-made results table (numbers worked out by hand)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from omnifault.campaign import summarize, wilson_interval, write_report
from omnifault.campaign.summary import confusion_matrix, ecdf, render_report
from omnifault.viz.campaign import (
    plot_delay_ecdf,
    plot_success_grid,
    plot_trajectories,
    save_campaign_figures,
    success_table,
)

NAN = float("nan")


def test_wilson_interval_by_hand():
    # 8/10: p = 0.8, z^2 = 3.8415; centre (0.8 + 0.19207) / 1.38415 = 0.71673,
    # half 1.95996 / 1.38415 * sqrt(0.016 + 0.0096037) = 0.22658
    lo, hi = wilson_interval(8, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.4902, 0.9433)
    # 0/10: centre = half = 0.19207 / 1.38415 = 0.13877 -> [0, 0.2775]
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and round(hi, 4) == 0.2775
    lo, hi = wilson_interval(10, 10)
    assert round(lo, 4) == 0.7225 and hi == pytest.approx(1.0)
    # 3/5: centre (0.6 + 0.38415) / 1.76829 = 0.55655, half 1.10839 * 0.29396 = 0.32583
    lo, hi = wilson_interval(3, 5)
    assert (round(lo, 4), round(hi, 4)) == (0.2307, 0.8824)
    assert wilson_interval(0, 0) is None
    for k, n in ((3, 2), (-1, 4), (1, -1)):
        with pytest.raises(ValueError, match="0 <= k <= n"):
            wilson_interval(k, n)


def _row(run, ctrl, status, **kw):
    base = {
        "run": run, "controller": ctrl, "seed": 100 + run, "redraws": 0, "status": status,
        "error": None, "scenario": "hand", "campaign": "hand-made", "n_wheels": 3, "dt": 0.1,
        "collisions": 0, "waypoints_reached": 5, "waypoints_total": 5, "time_to_goal_s": NAN,
        "fault_wheel": NAN, "fault_time_s": NAN, "detection_detected": False,
        "detection_wheel": NAN, "detection_delay_s": NAN, "detection_bound_s": NAN,
        "detection_false_alarms": 0, "tracking_rmse_m": NAN, "min_clearance_m": NAN,
        "solver_steps": 0, "solver_median_ms": NAN, "solver_p95_ms": NAN, "solver_max_ms": NAN,
        "solver_failures": 0, "solver_fallbacks": 0, "wall_time_s": 1.0, "path_xy": None,
        "layout_json": None,
    }
    base.update(kw)
    return base


def hand_table() -> pd.DataFrame:
    fa, un = "fault-aware", "unaware"
    rows = [
        # detected, right wheel, delay 2 s = 2 x bound
        _row(0, fa, "completed", time_to_goal_s=40.0, solver_steps=400, fault_wheel=1,
             fault_time_s=10.0, detection_detected=True, detection_wheel=1,
             detection_delay_s=2.0, detection_bound_s=1.0, tracking_rmse_m=0.02,
             min_clearance_m=0.5, solver_median_ms=5.0, solver_p95_ms=9.0, solver_max_ms=20.0,
             solver_fallbacks=1),
        # detected, wrong wheel (3 for 2), one false alarm before the onset
        _row(1, fa, "completed", time_to_goal_s=50.0, solver_steps=500, fault_wheel=2,
             fault_time_s=20.0, detection_detected=True, detection_wheel=3,
             detection_delay_s=4.0, detection_bound_s=2.0, detection_false_alarms=1,
             tracking_rmse_m=0.04, min_clearance_m=0.3, solver_median_ms=6.0,
             solver_p95_ms=10.0, solver_max_ms=30.0, solver_failures=1),
        # missed, timed out
        _row(2, fa, "timeout", solver_steps=600, waypoints_reached=2, fault_wheel=3,
             fault_time_s=15.0, detection_bound_s=1.5, tracking_rmse_m=0.10,
             min_clearance_m=0.2, solver_median_ms=7.0, solver_p95_ms=12.0, solver_max_ms=50.0),
        # collided at 25 s, before its fault (onset 30 s): the fault never happened
        _row(3, fa, "collision", collisions=3, solver_steps=250, waypoints_reached=1,
             fault_wheel=1, fault_time_s=30.0, detection_false_alarms=2, tracking_rmse_m=0.30,
             min_clearance_m=-0.05, solver_median_ms=8.0, solver_p95_ms=11.0,
             solver_max_ms=15.0),
        # the run raised
        {"run": 4, "controller": fa, "seed": 104, "redraws": 2, "status": "error",
         "error": "RuntimeError: boom", "n_wheels": 3, "dt": 0.1},
        # no fault; a false alarm naming wheel 2
        _row(5, fa, "completed", time_to_goal_s=36.0, solver_steps=360,
             detection_false_alarms=1, detection_wheel=2, tracking_rmse_m=0.03,
             min_clearance_m=0.4, solver_median_ms=4.0, solver_p95_ms=8.0, solver_max_ms=9.0),
        _row(0, un, "completed", time_to_goal_s=45.0, solver_steps=450, fault_wheel=1,
             fault_time_s=10.0, detection_detected=True, detection_wheel=1,
             detection_delay_s=3.0, detection_bound_s=1.0, tracking_rmse_m=0.05),
        _row(1, un, "completed", time_to_goal_s=55.0, solver_steps=550, fault_wheel=2,
             fault_time_s=20.0, detection_detected=True, detection_wheel=2,
             detection_delay_s=1.0, detection_bound_s=2.0, tracking_rmse_m=0.07),
    ]
    return pd.DataFrame(rows)


def test_summary_of_a_hand_made_table():
    s = summarize(hand_table())
    assert s["rows"] == 8 and s["runs"] == 6 and s["controllers"] == ["fault-aware", "unaware"]
    assert s["n_wheels"] == 3 and s["campaign"] == "hand-made"
    assert s["redraws"] == {"total": 2, "max": 2, "runs_with_redraws": 1}
    a = s["per_controller"]["fault-aware"]
    assert (a["rows"], a["errors"], a["finished"]) == (6, 1, 5)
    assert a["status_counts"] == {"collision": 1, "completed": 3, "timeout": 1}
    assert (a["success"]["k"], a["success"]["n"], a["success"]["rate"]) == (3, 5, 0.6)
    assert [round(x, 4) for x in a["success"]["ci95"]] == [0.2307, 0.8824]
    assert (a["collisions"]["k"], a["collisions"]["total_steps"]) == (1, 3)
    assert a["waypoints_reached_fraction"] == pytest.approx((1 + 1 + 0.4 + 0.2 + 1) / 5)
    assert a["time_to_goal_s"]["median"] == 40.0
    d = a["detection"]
    assert (d["faulted_rows"], d["inactive_fault_rows"]) == (3, 1)
    assert (d["detected_k"], d["detected_n"]) == (2, 3)
    assert d["delay_s"]["median"] == 3.0
    assert d["delay_s"]["p95"] == pytest.approx(2.0 + 0.95 * 2.0)  # linear interpolation
    assert d["ecdf"] == {"x": [2.0, 4.0], "F": [0.5, 1.0]}
    assert d["vs_bound"]["ratio"]["median"] == 2.0
    assert d["vs_bound"]["excess_s"]["median"] == 1.5
    assert d["vs_bound"]["faster_than_bound"] == 0.0
    iso = a["isolation"]
    assert iso["labels"] == ["none", "wheel 1", "wheel 2", "wheel 3"]
    assert iso["matrix"] == [
        [0, 0, 1, 0],   # no fault: the false alarm named wheel 2
        [0, 1, 0, 0],   # wheel 1 (run 3's fault never happened and is left out)
        [0, 0, 0, 1],   # wheel 2 taken for wheel 3
        [1, 0, 0, 0],   # wheel 3 missed
    ]
    assert (iso["correct"]["k"], iso["correct"]["n"]) == (1, 3)
    fa = a["false_alarms"]
    # fault-free driving: 10 + 20 + 15 (until each onset) + 25 (run 3 ends before its fault)
    # + 36 (no fault) = 106 s
    assert fa["total"] == 4 and fa["rows_with_false_alarm"] == 3
    assert fa["fault_free_hours"] == pytest.approx(106 / 3600)
    assert fa["per_hour"] == pytest.approx(135.849, abs=1e-3)
    assert a["tracking_rmse_m"]["median"] == 0.04
    sv = a["solver"]
    assert (sv["steps"], sv["failures"], sv["fallbacks"]) == (2110, 1, 1)
    assert sv["median_ms"]["median"] == 6.0 and sv["max_ms"] == 50.0
    assert (sv["rows_with_failure"], sv["rows_with_fallback"]) == (1, 1)
    b = s["per_controller"]["unaware"]
    assert (b["success"]["k"], b["success"]["n"]) == (2, 2)
    assert round(b["success"]["ci95"][0], 4) == 0.3424
    assert b["isolation"]["matrix"][1][1] == 1 and b["isolation"]["matrix"][2][2] == 1
    assert b["detection"]["vs_bound"]["faster_than_bound"] == 0.5  # 1 s against a 2 s bound
    assert b["false_alarms"]["per_hour"] == 0.0
    json.dumps(s, allow_nan=False)  # summary.json holds no NaN


def test_confusion_matrix_and_ecdf_edge_cases():
    m = confusion_matrix(hand_table().iloc[[6, 7]], 3)
    assert m.sum() == 2 and np.trace(m) == 2
    # a row that reports no detection outcome (no detector) is left out of detection figures
    df = hand_table()
    df["detection_detected"] = df["detection_detected"].astype(object)
    df.loc[6, "detection_detected"] = None
    assert confusion_matrix(df.iloc[[6, 7]], 3).sum() == 1
    d = summarize(df)["per_controller"]["unaware"]["detection"]
    assert (d["faulted_rows"], d["detected_k"], d["delay_s"]["median"]) == (1, 1, 1.0)
    assert ecdf([]) == {"x": [], "F": []}
    assert ecdf([3.0, None, NAN, 1.0]) == {"x": [1.0, 3.0], "F": [0.5, 1.0]}


def test_summary_of_nothing():
    s = summarize(pd.DataFrame())
    assert s["rows"] == 0 and s["per_controller"] == {}


def test_report_and_figures(tmp_path):
    df = hand_table()
    df["path_xy"] = df["path_xy"].astype(object)
    df["layout_json"] = df["layout_json"].astype(object)
    df.loc[0, "path_xy"] = json.dumps([[0, 0], [1, 0], [2, 1]])
    df.loc[0, "layout_json"] = json.dumps({
        "start": [0, 0, 0], "waypoints": [[2, 0], [2, 2]],
        "obstacles": [{"x": 1.0, "y": 1.0, "radius": 0.2}], "footprint_radius": 0.25})
    summary, files = write_report(df, tmp_path)
    text = (tmp_path / "report.md").read_text()
    assert "60.0 % [23.1, 88.2] (3/5)" in text
    assert "| wheel 2 | 0 | 0 | 0 | 1 |" in text
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    import matplotlib.image as mpimg

    for f in files[2:]:
        img = mpimg.imread(f)
        assert img.shape[0] > 100 and img.shape[1] > 100
        assert float(np.std(img[..., :3])) > 0.01  # not a blank canvas
    assert render_report(summary).count("## Isolation confusion matrix") == 2


def test_success_table_counts():
    wheels, edges, succ, tot = success_table(hand_table(), edges=np.array([0.0, 15.0, 30.0]))
    assert wheels == [1, 2, 3]
    # wheel 1: onset 10 completed (fault-aware) + 10 completed (unaware); onset 30 collision
    assert tot.tolist() == [[2, 1], [0, 2], [0, 1]]
    assert succ.tolist() == [[2, 0], [0, 2], [0, 0]]


def test_plot_functions_take_axes_and_refuse_bad_input():
    from matplotlib.figure import Figure

    df = hand_table()
    fig = Figure()
    ax = fig.subplots()
    assert plot_delay_ecdf(df, ax) is ax
    assert plot_success_grid(df, "fault-aware", fig.subplots()) is not None
    assert plot_trajectories(df, None, Figure().subplots()) is not None
    with pytest.raises(ValueError, match="no column"):
        plot_delay_ecdf(pd.DataFrame({"x": [1]}), ax)
    with pytest.raises(ValueError, match="DataFrame"):
        plot_trajectories([1, 2])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fmt"):
        save_campaign_figures(df, "/tmp", fmt="bmp")
    assert math.isfinite(float(np.nanmax(df["detection_delay_s"])))


def _two_faults(second_s: float) -> str:
    return json.dumps([{"wheel": 3, "time_s": 8.0, "kind": "locked"},
                       {"wheel": 1, "time_s": second_s, "kind": "locked"}])


def test_second_faults_are_counted_and_said(tmp_path):
    one = json.dumps([{"wheel": 3, "time_s": 8.0, "kind": "locked"}])
    df = pd.DataFrame({
        "run": [0, 1, 2, 3, 4], "controller": ["fault-aware"] * 5,
        "status": ["uncontrollable", "timeout", "completed", "uncontrollable", "error"],
        "n_faults": [2, 2, 2, 1, 2],
        "faults_json": [_two_faults(16.0), _two_faults(30.0), _two_faults(16.0), one,
                        _two_faults(16.0)],
        "fault_wheel": [3] * 5, "fault_time_s": [8.0] * 5,
        "time_to_goal_s": [NAN, NAN, 40.0, NAN, NAN],
        "solver_steps": [200, 200, 400, 100, 0], "dt": [0.1] * 5,
        "detection_detected": [True] * 4 + [None],
    })
    d = summarize(df)["per_controller"]["fault-aware"]["detection"]
    # run 1's second fault (30 s) comes after its end (20 s); run 4 is an error row
    assert (d["second_fault_rows"], d["second_fault_uncontrollable"]) == (2, 1)
    summary, _ = write_report(df, tmp_path, figures=False)
    text = (tmp_path / "report.md").read_text()
    assert "| rows with a second fault (stopped uncontrollable) | 2 (1) |" in text
    assert "2 rows had a second fault. Detection, delays and isolation are of each row's first " \
           "fault only" in text
    from omnifault.cli import _campaign_lines

    assert "second fault in 2 rows (1 stopped uncontrollable" in _campaign_lines(summary)[0]
    # a campaign with one fault per row says nothing of second faults
    plain = summarize(hand_table())
    assert plain["per_controller"]["unaware"]["detection"]["second_fault_rows"] == 0
    assert "second fault" not in render_report(plain)
    assert "second fault" not in "".join(_campaign_lines(plain))


def test_second_faults_of_a_double_fault_campaign(tmp_path):
    from omnifault.campaign import campaign_from_dict, run_campaign
    from omnifault.campaign.synthetic import synthetic_run

    c = campaign_from_dict({"name": "two", "scenario": "double-fault", "runs": 6, "seed": 2,
                            "controllers": ["fault-aware", "oracle"],
                            "vary": {"faults[0].time": {"uniform": [5.0, 10.0]}}})
    res = run_campaign(c, tmp_path, workers=0, run_fn=synthetic_run, progress=False,
                       figures=False)
    for ctrl, s in res.summary["per_controller"].items():
        rows = res.results[res.results["controller"] == ctrl]
        # synthetic runs last at least 24 s: the second fault (16 s) always strikes
        assert s["detection"]["second_fault_rows"] == len(rows)
        assert s["detection"]["second_fault_uncontrollable"] == int(
            (rows["status"] == "uncontrollable").sum())
