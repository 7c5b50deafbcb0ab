"""Tiny campaigns with the real closed-loop simulator: the same rows in this process, in two
local worker processes and on a real Dask deployment (scheduler + two workers on loopback);
a row replayed alone gives the campaign's metrics.json; the CLI end to end."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from omnifault.campaign import (
    campaign_from_dict,
    compare_metrics,
    compare_results,
    read_results,
    replay,
    row_metrics,
    run_campaign,
)
from omnifault.campaign.synthetic import synthetic_run

TINY = {
    "name": "tiny",
    "scenario": "paper",
    "runs": 2,
    "seed": 7,
    "controllers": ["fault-aware", "oracle"],
    "set": {"duration": 3.0, "faults[0].time": 1.0},
    "vary": {
        "faults[0].wheel": {"choice": [1, 2, 3]},
        "start": {"jitter": [0.05, 0.05, 0.1]},
    },
}


@pytest.fixture(scope="module")
def inline(tmp_path_factory):
    out = tmp_path_factory.mktemp("inline")
    return out, run_campaign(campaign_from_dict(TINY), out, workers=0, progress=False,
                             figures=False)


def test_real_rows(inline):
    _, res = inline
    df = res.results
    assert len(df) == 4 and (df["status"] != "error").all(), df["error"].tolist()
    assert (df["solver_steps"] > 0).all() and df["seed"].nunique() == 2
    for _, row in df.iterrows():
        m = json.loads(row["metrics_json"])
        assert m["seed"] == row["seed"] and m["controller"] == row["controller"]
        assert m["faults"][0]["wheel"] == row["param.faults[0].wheel"]
        assert m["faults"][0]["time_s"] == 1.0
        assert len(json.loads(row["path_xy"])) >= 2


def test_two_local_worker_processes_give_the_same_rows(inline, tmp_path):
    _, ref = inline
    res = run_campaign(campaign_from_dict(TINY), tmp_path / "two", workers=2, progress=False,
                       figures=False)
    assert res.executor == "2 local worker process(es)"
    assert compare_results(res.results, ref.results) == []
    assert res.results["worker"].nunique() == 2  # both processes did work


def test_replay_gives_the_campaign_metrics(inline, tmp_path):
    out, ref = inline
    (r,) = replay(campaign_from_dict(TINY), "1:oracle", tmp_path / "r", compare_with=out)
    assert r.differences == []
    written = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert compare_metrics(written, row_metrics(ref.results, 1, "oracle")) == []
    assert (tmp_path / "r" / "trajectory.csv").is_file()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def dask_deployment(tmp_path: Path, n_workers: int = 2):
    """``dask scheduler`` and ``n_workers`` ``dask worker`` processes on loopback."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).parent / "dask")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    procs: list[subprocess.Popen] = []
    logs = []
    try:
        cmds = [[dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                 "--no-dashboard"]]
        cmds += [[dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                  "--no-dashboard", "--local-directory", str(tmp_path / f"w{i}")]
                 for i in range(n_workers)]
        for i, cmd in enumerate(cmds):
            log = open(tmp_path / f"dask{i}.log", "wb")  # noqa: SIM115 - closed below
            logs.append(log)
            procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                          cwd=tmp_path))
            if i == 0:
                time.sleep(1.0)
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(n_workers, timeout=90)
        yield address
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
        for log in logs:
            log.close()


@pytest.mark.slow
def test_dask_deployment_gives_the_local_results(inline, tmp_path):
    """A real multi-process Dask deployment reproduces the local executor's results file."""
    inline_dir, ref = inline
    synthetic = campaign_from_dict({**TINY, "name": "tiny-synthetic", "runs": 6})
    local_syn = run_campaign(synthetic, tmp_path / "local-syn", workers=2, run_fn=synthetic_run,
                             progress=False, figures=False)
    with dask_deployment(tmp_path) as address:
        res = run_campaign(campaign_from_dict(TINY), tmp_path / "dask", scheduler=address,
                           progress=False, figures=False)
        syn = run_campaign(synthetic, tmp_path / "dask-syn", scheduler=address,
                           run_fn=synthetic_run, progress=False, figures=False)
    assert res.executor == f"Dask scheduler {address}"
    assert compare_results(read_results(tmp_path / "dask"), read_results(inline_dir)) == []
    assert compare_results(syn.results, local_syn.results) == []
    assert syn.results["worker"].nunique() == 2  # both Dask workers ran rows


def test_cli_campaign_replay_and_report(inline, tmp_path):
    _, ref = inline
    spec = tmp_path / "tiny.yaml"
    spec.write_text(yaml.safe_dump(TINY, sort_keys=False))
    out = tmp_path / "cli"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    exe = str(Path(sys.executable).parent / "omnifault")

    def cli(*args):
        return subprocess.run([exe, *args], capture_output=True, text=True, env=env,
                              timeout=300)

    r = cli("campaign", str(spec), "--out", str(out), "--workers", "1", "--no-plots",
            "--no-progress", "--runs", "1")
    assert r.returncode == 0, r.stderr
    assert "fault-aware" in r.stdout and len(read_results(out)) == 2
    r = cli("campaign", str(spec), "--out", str(out), "--workers", "1", "--no-plots",
            "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "2 new rows, 2 resumed" in r.stdout
    assert compare_results(read_results(out), ref.results) == []
    r = cli("campaign", str(spec), "--replay", "1:fault-aware", "--out", str(tmp_path / "rp"),
            "--compare", str(out), "--no-plots")
    assert r.returncode == 0, r.stderr + r.stdout
    assert "identical to the campaign row" in r.stdout
    r = cli("report", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "trajectories.png").stat().st_size > 0
