"""Campaign execution with the synthetic run function: determinism across executors, resuming,
error rows, lost workers, replay, Dask on a LocalCluster, the CLI's error paths."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from synthetic_campaign import Interrupt, campaign, run, start_in_a_process, wait_for_rows

from omnifault.campaign import (
    CampaignError,
    DaskExecutor,
    InlineExecutor,
    LocalExecutor,
    build_report,
    campaign_from_dict,
    compare_results,
    read_results,
    replay,
    row_metrics,
)
from omnifault.campaign.results import JOURNAL, Journal
from omnifault.campaign.synthetic import synthetic_run


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The campaign run in this process, one row after the other."""
    out = tmp_path_factory.mktemp("ref")
    res = run(campaign(), out, workers=0)
    return out, res


def test_rows_columns_and_files(reference):
    out, res = reference
    df = res.results
    assert len(df) == 16 and res.new_rows == 16 and res.resumed_rows == 0
    assert list(df["run"]) == [i // 2 for i in range(16)]
    assert list(df["controller"][:2]) == ["fault-aware", "unaware"]
    for col in ("seed", "redraws", "status", "param.faults[0].wheel", "param.faults[0].time",
                "param.start[2]", "param.obstacles[1].x", "detection_delay_s",
                "detection_bound_s", "solver_median_ms", "solver_fallbacks", "tracking_rmse_m",
                "fault_wheel", "metrics_json", "path_xy", "layout_json", "wall_time_s"):
        assert col in df.columns, col
    # both controllers of a run share the seed and the sampled parameters
    pair = df[df["run"] == 3]
    assert pair["seed"].nunique() == 1 and pair["param.faults[0].time"].nunique() == 1
    # sampled parameters are the scenario the run saw
    m = json.loads(df.loc[0, "metrics_json"])
    assert m["faults"][0]["wheel"] == df.loc[0, "param.faults[0].wheel"]
    assert m["faults"][0]["time_s"] == df.loc[0, "param.faults[0].time"]
    for name in ("results.parquet", "results.csv", "journal.jsonl", "campaign.json",
                 "summary.json", "report.md"):
        assert (out / name).is_file(), name
    assert compare_results(read_results(out / "results.parquet"), df) == []
    assert len(read_results(out / "results.csv")) == 16


def test_same_results_whatever_the_executor(reference, tmp_path):
    _, ref = reference
    for name, kw in [("one", {"workers": 1}), ("two", {"workers": 2}),
                     ("three", {"executor": LocalExecutor(3, run_fn=synthetic_run)})]:
        res = run(campaign(), tmp_path / name, **kw)
        assert compare_results(res.results, ref.results) == [], name
        assert compare_results(read_results(tmp_path / name), ref.results) == [], name
    # the check can fail: the measured wall time differs, a computed value must not
    df = ref.results.copy()
    assert not df["wall_time_s"].equals(res.results["wall_time_s"])
    df.loc[5, "tracking_rmse_m"] += 1e-9
    assert any("tracking_rmse_m" in d for d in compare_results(df, ref.results))


def test_dask_local_cluster_gives_the_same_results(reference, tmp_path):
    _, ref = reference
    ex = DaskExecutor(local_workers=2, run_fn=synthetic_run, processes=False)
    res = run(campaign(), tmp_path / "dask", executor=ex)
    assert res.executor.startswith("Dask LocalCluster")
    assert compare_results(res.results, ref.results) == []


def test_interrupt_keeps_finished_rows_and_resume_completes(reference, tmp_path):
    _, ref = reference
    out = tmp_path / "c"
    fn = Interrupt(after=5)
    with pytest.raises(KeyboardInterrupt):
        run(campaign(), out, workers=0, run_fn=fn)
    assert len(Journal(out / JOURNAL).load()) == 5
    assert len(read_results(out / "results.parquet")) == 5
    assert not (out / "summary.json").exists()
    counting = Interrupt(after=10**6)
    res = run(campaign(), out, workers=0, run_fn=counting)
    assert (res.resumed_rows, res.new_rows, counting.calls) == (5, 11, 11)
    assert compare_results(res.results, ref.results) == []
    again = Interrupt(after=10**6)
    res = run(campaign(), out, workers=0, run_fn=again)
    assert (res.new_rows, again.calls) == (0, 0)


def test_torn_journal_line_is_dropped(reference, tmp_path):
    _, ref = reference
    out = tmp_path / "torn"
    with pytest.raises(KeyboardInterrupt):
        run(campaign(), out, workers=0, run_fn=Interrupt(after=3))
    with open(out / JOURNAL, "a") as fh:
        fh.write('{"run": 7, "controller": "unaw')  # killed mid-write
    assert len(Journal(out / JOURNAL).load()) == 3
    assert (out / JOURNAL).read_bytes().endswith(b"\n")
    res = run(campaign(), out, workers=0)
    assert res.resumed_rows == 3
    assert compare_results(res.results, ref.results) == []


def test_ctrl_c_in_a_real_process_then_resume(reference, tmp_path):
    """SIGINT to a campaign with two worker processes: finished rows stay, re-running ends."""
    _, ref = reference
    out = tmp_path / "sig"
    proc = start_in_a_process(tmp_path, out, 0.25, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE)
    try:
        if not wait_for_rows(out / JOURNAL, 4):
            pytest.fail("the campaign wrote no rows: " + proc.stderr.read().decode()[-2000:])
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode != 0 and b"KeyboardInterrupt" in err
    kept = Journal(out / JOURNAL).load()
    assert 4 <= len(kept) < 16
    assert len(read_results(out / "results.parquet")) == len(kept)
    res = run(campaign(), out, workers=0)
    assert res.resumed_rows == len(kept) and res.new_rows == 16 - len(kept)
    assert compare_results(res.results, ref.results) == []


def test_a_run_that_raises_becomes_an_error_row(reference, tmp_path):
    _, ref = reference
    out = tmp_path / "err"
    res = run(campaign(), out, workers=2, run_fn=functools.partial(synthetic_run, fail_wheel=2))
    df = res.results
    bad = df["param.faults[0].wheel"] == 2
    assert bad.any() and (~bad).any()
    assert (df.loc[bad, "status"] == "error").all()
    assert df.loc[bad, "error"].str.contains("RuntimeError: synthetic failure").all()
    assert df.loc[bad, "error_detail"].str.contains("Traceback").all()
    assert df.loc[bad, "metrics_json"].isna().all()
    assert (df.loc[~bad, "status"] != "error").all()
    ok_ref = ref.results[~bad.to_numpy()].reset_index(drop=True)
    assert compare_results(df[~bad].reset_index(drop=True), ok_ref) == []
    for c in ("fault-aware", "unaware"):
        s = res.summary["per_controller"][c]
        n_bad = int((bad & (df["controller"] == c)).sum())
        assert s["errors"] == n_bad and s["finished"] == 8 - n_bad
    # the errors are finished rows: a plain re-run keeps them, --retry-errors runs them again
    assert run(campaign(), out, workers=0).new_rows == 0
    res = run(campaign(), out, workers=0, retry_errors=True)
    assert res.new_rows == int(bad.sum())
    assert compare_results(res.results, ref.results) == []


def test_lost_worker_is_replaced_and_its_task_retried(reference, tmp_path):
    _, ref = reference
    marks = tmp_path / "marks"
    marks.mkdir()
    ex = LocalExecutor(2, run_fn=functools.partial(synthetic_run, crash_once_dir=str(marks)))
    res = run(campaign(runs=2), tmp_path / "once", executor=ex)
    assert ex.restarts == 4  # every task killed its worker once
    assert (res.results["status"] != "error").all()
    assert compare_results(res.results, ref.results[ref.results["run"] < 2]) == []


def test_a_task_that_always_kills_its_worker_becomes_an_error_row(reference, tmp_path):
    _, ref = reference
    ex = LocalExecutor(2, run_fn=functools.partial(synthetic_run, crash_wheel=3))
    res = run(campaign(runs=4), tmp_path / "crash", executor=ex)
    df = res.results
    bad = df["param.faults[0].wheel"] == 3
    assert bad.any() and len(df) == 8
    assert (df.loc[bad, "status"] == "error").all()
    assert df.loc[bad, "error"].str.contains("WorkerDied: .* code 7", regex=True).all()
    assert ex.restarts == 2 * int(bad.sum())
    first = ref.results[ref.results["run"] < 4].reset_index(drop=True)
    ok_ref = first[~bad.to_numpy()].reset_index(drop=True)
    assert compare_results(df[~bad].reset_index(drop=True), ok_ref) == []


def test_sampling_failure_rows(tmp_path):
    c = campaign_from_dict({
        "name": "hopeless", "scenario": "paper", "runs": 2, "seed": 1, "max_redraws": 3,
        "controllers": ["fault-aware", "oracle"],
        "set": {"obstacles": [{"x": 0.7, "y": 0.0, "radius": 0.1}]},
        "vary": {"start[0]": {"uniform": [0.55, 0.65]}},
    })
    res = run(c, tmp_path / "h", workers=0)
    assert len(res.results) == 4 and (res.results["status"] == "error").all()
    assert res.results["error"].str.contains("no valid scenario in 4 draws").all()
    assert (res.results["redraws"] == 3).all()
    assert res.summary["per_controller"]["oracle"]["errors"] == 2


def test_runs_override_extends_and_resumes(reference, tmp_path):
    _, ref = reference
    out = tmp_path / "grow"
    run(campaign(), out, workers=0, runs=3)
    res = run(campaign(), out, workers=0, runs=8)
    assert (res.resumed_rows, res.new_rows) == (6, 10)
    assert compare_results(res.results, ref.results) == []
    # a smaller number shows only those runs; the journal keeps the rest
    res = run(campaign(), out, workers=0, runs=2)
    assert len(res.results) == 4 and len(Journal(out / JOURNAL).load()) == 16


def test_another_campaign_in_the_same_directory_is_refused(reference, tmp_path):
    out = tmp_path / "same"
    run(campaign(runs=1), out, workers=0)
    with pytest.raises(CampaignError, match="holds another version of campaign .synthetic."):
        run(campaign(runs=1, seed=5), out, workers=0)


def test_replay_gives_the_campaign_row(reference, tmp_path):
    out, ref = reference
    res = replay(campaign(), "3:unaware", tmp_path / "r", run_fn=synthetic_run,
                 compare_with=out)
    (r,) = res
    assert r.differences == [] and r.out_dir == tmp_path / "r"
    written = json.loads((tmp_path / "r" / "metrics.json").read_text())
    recorded = row_metrics(ref.results, 3, "unaware")
    assert {k: v for k, v in written.items() if k != "wall_time_s"} == {
        k: v for k, v in recorded.items() if k != "wall_time_s"}
    info = json.loads((tmp_path / "r" / "replay.json").read_text())
    assert info["seed"] == int(ref.results.loc[7, "seed"]) and info["run"] == 3
    both = replay(campaign(), 5, tmp_path / "both", run_fn=synthetic_run, compare_with=out)
    assert [b.controller for b in both] == ["fault-aware", "unaware"]
    assert all(b.differences == [] for b in both)
    assert (tmp_path / "both" / "unaware" / "metrics.json").is_file()
    # a row of another seed is not identical: the check can fail
    other = replay(campaign(), "4:unaware", tmp_path / "o", run_fn=synthetic_run,
                   compare_with=ref.results.assign(run=ref.results["run"].replace({4: 3, 3: 4})))
    assert other[0].differences
    for bad, msg in [("8", "run 8 does not exist"), ("2:oracle", "not in this campaign"),
                     ("x", "RUN or RUN:CONTROLLER"), ("-1", ">= 0")]:
        with pytest.raises(CampaignError, match=msg):
            replay(campaign(), bad, tmp_path / "bad", run_fn=synthetic_run)


def test_report_rebuilds_from_the_results_file_alone(reference, tmp_path):
    out, ref = reference
    only = tmp_path / "only"
    only.mkdir()
    (only / "results.parquet").write_bytes((out / "results.parquet").read_bytes())
    summary, files = build_report(only)
    assert summary == json.loads((out / "summary.json").read_text())
    names = {f.name for f in files}
    assert {"summary.json", "report.md", "delay_ecdf.png", "success_grid.png",
            "trajectories.png", "delay_vs_bound.png"} <= names
    for f in files:
        assert f.stat().st_size > 0
    csv_only = tmp_path / "csv"
    csv_only.mkdir()
    (csv_only / "results.csv").write_bytes((out / "results.csv").read_bytes())
    s_csv, _ = build_report(csv_only, figures=False)
    assert s_csv == summary


def test_executor_choice(tmp_path):
    from omnifault.campaign import make_executor

    c = campaign()
    assert isinstance(make_executor(c, workers=0), InlineExecutor)
    assert make_executor(c, workers=3).workers == 3
    assert make_executor(c, dask_local=2).local_workers == 2
    assert make_executor(c, scheduler="tcp://10.0.0.1:8786").address == "tcp://10.0.0.1:8786"
    d = campaign(executor="dask", scheduler="tcp://h:1")
    assert make_executor(d).address == "tcp://h:1"
    with pytest.raises(CampaignError, match="no scheduler address"):
        make_executor(campaign(executor="dask"))
    # the arguments come before the file: --workers runs a dask campaign file locally
    assert make_executor(d, workers=2).workers == 2
    for kw in ({"scheduler": "tcp://h:1", "dask_local": 1}, {"workers": 2, "dask_local": 1},
               {"workers": 0, "scheduler": "tcp://h:1"}):
        with pytest.raises(CampaignError, match="only one of workers, scheduler and dask_local"):
            make_executor(c, **kw)
    for kw, msg in (({"dask_local": 0}, "dask_local must be an integer >= 1"),
                    ({"workers": True}, "workers must be an integer >= 0"),
                    ({"connect_timeout_s": -1.0}, "connect_timeout_s must be a number of "
                     "seconds > 0"), ({"scheduler": "tcp://"}, "tcp://HOST:PORT")):
        with pytest.raises(CampaignError, match=msg):
            make_executor(c, **kw)
    with pytest.raises(CampaignError, match="tcp://HOST:PORT"):
        make_executor(c, scheduler="h:1")
    with pytest.raises(CampaignError, match="workers"):
        make_executor(c, workers=-1)
    with pytest.raises(ValueError, match="workers"):
        LocalExecutor(0)


def _cli(*args, cwd=None):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    exe = str(Path(sys.executable).parent / "omnifault")
    return subprocess.run([exe, *args], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=120)


def test_cli_refuses_bad_input_and_rebuilds_reports(reference, tmp_path):
    out, _ = reference
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: b\nscenario: paper\nruns: 3\nvary:\n  faults[0].wheels: {choice: [1]}\n")
    r = _cli("campaign", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert "faults[0].wheels" in r.stderr and "Traceback" not in r.stderr
    r = _cli("campaign", str(bad), "--out", str(tmp_path / "o"), "--format", "bmp")
    assert r.returncode == 2 and "--format" in r.stderr
    r = _cli("report", str(tmp_path / "empty"))
    assert r.returncode == 2 and "does not exist" in r.stderr
    copy_dir = tmp_path / "copy"
    copy_dir.mkdir()
    (copy_dir / "results.parquet").write_bytes((out / "results.parquet").read_bytes())
    r = _cli("report", str(copy_dir), "--no-plots")
    assert r.returncode == 0, r.stderr
    assert "fault-aware" in r.stdout and (copy_dir / "report.md").is_file()
    assert json.loads((copy_dir / "summary.json").read_text()) == json.loads(
        (out / "summary.json").read_text())


def test_results_table_types(reference):
    _, ref = reference
    df = read_results(reference[0])
    assert pd.api.types.is_integer_dtype(df["run"])
    assert pd.api.types.is_float_dtype(df["detection_delay_s"])
    assert set(df["status"]) <= {"completed", "timeout", "uncontrollable", "collision"}
    path = json.loads(df.loc[0, "path_xy"])
    assert 2 <= len(path) <= 150 and len(path[0]) == 2


def _plain_data_only(scenario, controller, seed):
    # what reaches a worker is plain data that survives JSON unchanged
    assert type(scenario) is dict and json.loads(json.dumps(scenario)) == scenario
    assert type(controller) is str and type(seed) is int and 0 <= seed < 2**32
    return synthetic_run(scenario, controller, seed)


def test_only_plain_data_travels_to_workers(reference, tmp_path):
    _, ref = reference
    res = run(campaign(runs=2), tmp_path / "plain", workers=0, run_fn=_plain_data_only)
    assert (res.results["status"] != "error").all()
    assert compare_results(res.results, ref.results[ref.results["run"] < 2]) == []


def test_checkpoints_rewrite_the_tables_while_running(tmp_path):
    out = tmp_path / "ckpt"
    seen = []

    def watching(scenario, controller, seed):
        p = out / "results.parquet"
        seen.append(len(pd.read_parquet(p)) if p.is_file() else 0)
        return synthetic_run(scenario, controller, seed)

    run(campaign(runs=3), out, workers=0, run_fn=watching, checkpoint_s=0.0)
    assert seen == [0, 1, 2, 3, 4, 5]
