"""Run a campaign (resumable), and replay one of its rows alone."""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from omnifault.campaign.cluster import CONNECT_TIMEOUT_S
from omnifault.campaign.executors import DaskExecutor, InlineExecutor, LocalExecutor
from omnifault.campaign.results import (
    JOURNAL,
    META,
    Journal,
    compare_metrics,
    latest_records,
    make_record,
    records_to_frame,
    row_metrics,
    write_tables,
)
from omnifault.campaign.spec import Campaign, CampaignError, RunSample
from omnifault.campaign.worker import RunFn, execute_task


@dataclass
class CampaignOutcome:
    """What :func:`run_campaign` did.

    Attributes
    ----------
    out_dir : Path
    results : DataFrame
        The results table (also in ``results.parquet`` / ``results.csv``).
    summary : dict or None
        ``summary.json`` (``None`` if the campaign was interrupted).
    new_rows, resumed_rows : int
        Rows computed now, and rows found already finished in ``out_dir``.
    interrupted : bool
    executor : str
        Where the rows ran.
    wall_time_s : float
    files : list of Path
    """

    out_dir: Path
    results: pd.DataFrame
    summary: dict[str, Any] | None
    new_rows: int
    resumed_rows: int
    interrupted: bool
    executor: str
    wall_time_s: float
    files: list[Path] = field(default_factory=list)


def make_executor(
    campaign: Campaign,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    run_fn: RunFn | None = None,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
) -> Any:
    """The executor the arguments (then the campaign file) ask for.

    ``dask_local`` starts a ``LocalCluster`` with that many worker processes; ``scheduler``
    connects to a running cluster (giving up after ``connect_timeout_s``) with the security of
    Dask's configuration; ``executor: dask`` in the file uses its ``scheduler``; otherwise
    ``workers`` local processes (default: the file's ``workers``, else one per CPU; ``0`` runs
    in this process).
    """
    spec = campaign.spec
    if scheduler is not None and dask_local is not None:
        raise CampaignError("give either --scheduler or --dask-local, not both")
    if dask_local is not None:
        return DaskExecutor(local_workers=dask_local, run_fn=run_fn)
    if scheduler is not None or spec.executor == "dask":
        address = scheduler or spec.scheduler
        if address is None:
            raise CampaignError(
                f"{campaign.source}: executor is dask but no scheduler address is given "
                "(scheduler: tls://HOST:PORT in the file, --scheduler, or --dask-local N)"
            )
        if not address.startswith(("tcp://", "tls://", "ws://", "wss://", "ucx://", "inproc://")):
            raise CampaignError(
                f"scheduler must be an address like tls://HOST:PORT or tcp://HOST:PORT, "
                f"got {address!r}"
            )
        return DaskExecutor(address=address, run_fn=run_fn, connect_timeout_s=connect_timeout_s)
    n = workers if workers is not None else spec.workers
    if n is None:
        n = os.cpu_count() or 1
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise CampaignError(f"workers must be an integer >= 0, got {n!r}")
    if n == 0:
        return InlineExecutor(run_fn=run_fn)
    return LocalExecutor(n, run_fn=run_fn)


def _check_meta(campaign: Campaign, out: Path) -> dict[str, Any]:
    """``campaign.json`` for ``out``; refuses a directory of another campaign. Writes nothing."""
    meta_path = out / META
    fp = campaign.fingerprint()
    if meta_path.is_file():
        try:
            old = json.loads(meta_path.read_text())
        except json.JSONDecodeError:
            old = {}
        if old.get("fingerprint") not in (None, fp):
            raise CampaignError(
                f"{str(out)!r} holds rows of another campaign ({old.get('name')!r}, fingerprint "
                f"{old.get('fingerprint')}; this one is {fp}): use another --out directory"
            )
    elif (out / JOURNAL).is_file():
        raise CampaignError(f"{str(out)!r} has a {JOURNAL} but no {META}; use another --out")
    meta = {
        "name": campaign.name,
        "source": campaign.source,
        "fingerprint": fp,
        "runs": campaign.spec.runs,
        "controllers": campaign.controllers,
        "campaign": campaign.spec.to_file_dict(),
        "base_scenario": campaign.base,
    }
    return meta


def _write_meta(out: Path, meta: dict[str, Any]) -> None:
    tmp = out / f".{META}.tmp"
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    os.replace(tmp, out / META)


@contextlib.contextmanager
def _connected(executor: Any) -> Iterator[None]:
    """Connect an executor that has ``connect()`` (a cluster) on entry, ``close()`` it on exit."""
    connect = getattr(executor, "connect", None)
    if connect is None:
        yield
        return
    connect()
    try:
        yield
    finally:
        executor.close()


def run_campaign(
    campaign: Campaign,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    executor: Any = None,
    run_fn: RunFn | None = None,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    runs: int | None = None,
    progress: bool = True,
    retry_errors: bool = False,
    checkpoint_s: float = 30.0,
    report: bool = True,
    figures: bool = True,
    fmt: str = "png",
) -> CampaignOutcome:
    """Run (or resume) a campaign into ``out_dir``.

    Rows already in ``out_dir/journal.jsonl`` are kept and not run again (``retry_errors``
    re-runs the ``error`` ones). Each finished row is appended to the journal at once; the
    results tables are rewritten every ``checkpoint_s`` seconds and whenever the campaign stops
    (also on Ctrl-C, which re-raises ``KeyboardInterrupt`` after saving).

    Parameters
    ----------
    campaign : Campaign
        From :func:`~omnifault.campaign.load_campaign`.
    out_dir : path
    workers, scheduler, dask_local
        Where to run (see :func:`make_executor`); or pass a ready ``executor``. A cluster is
        connected to before ``out_dir`` is created, so a refused connection
        (:class:`~omnifault.campaign.executors.SchedulerConnectionError`) writes nothing.
    run_fn : callable, optional
        ``run_fn(scenario_dict, controller, seed)``; default: the closed-loop simulator.
    connect_timeout_s : float
        Give up connecting to a Dask scheduler after this many seconds.
    runs : int, optional
        Overrides the file's ``runs`` (earlier runs keep their parameters and seeds).
    progress : bool
        Show a progress bar (rows done, failures, ETA) on stderr.
    report : bool
        Write ``summary.json``, ``report.md`` (and figures if ``figures``, as ``fmt``) at the
        end.
    """
    t0 = time.perf_counter()
    if runs is not None:
        campaign = campaign.with_runs(runs)
    # absolute: nothing a worker thread does to the working directory can move the output
    out = Path(out_dir).resolve()
    meta = _check_meta(campaign, out)
    if executor is None:
        executor = make_executor(campaign, workers, scheduler, dask_local, run_fn,
                                 connect_timeout_s)
    # the cluster first: a refused or unreachable scheduler leaves no directory behind
    with _connected(executor):
        out.mkdir(parents=True, exist_ok=True)
        _write_meta(out, meta)
        spec = campaign.spec
        controllers = campaign.controllers
        scenario_name = str(campaign.base.get("name"))
        journal = Journal(out / JOURNAL)
        records = journal.load()
        done = {
            (r["run"], r["controller"])
            for r in latest_records(records, spec.runs)
            if not (retry_errors and r["status"] == "error")
        }
        total = spec.runs * len(controllers)
        resumed = len(done)
        pending: dict[tuple[int, str], RunSample] = {}
        counts = {"new": 0, "errors": 0, "failed": 0, "redraws": 0}
        bar = _progress(progress, total, resumed, campaign.name)
        last_checkpoint = time.monotonic()

        def emit(rec: dict[str, Any]) -> None:
            nonlocal last_checkpoint
            journal.append(rec)
            records.append(rec)
            counts["new"] += 1
            counts["errors"] += rec["status"] == "error"
            counts["failed"] += rec["status"] not in ("completed", "error")
            if bar is not None:
                bar.update(1)
                bar.set_postfix(errors=counts["errors"], not_completed=counts["failed"],
                                redraws=counts["redraws"], refresh=False)
            if time.monotonic() - last_checkpoint >= checkpoint_s:
                write_tables(records_to_frame(latest_records(records, spec.runs), controllers), out)
                last_checkpoint = time.monotonic()

        def tasks() -> Iterator[dict[str, Any]]:
            for run in range(spec.runs):
                todo = [c for c in controllers if (run, c) not in done]
                if not todo:
                    continue
                sample = campaign.sample(run)
                counts["redraws"] += sample.redraws
                for c in todo:
                    if sample.scenario is None:
                        outcome = {"controller": c, "status": "error", "error": sample.error}
                        emit(make_record(campaign.name, scenario_name, sample, outcome))
                        continue
                    pending[(run, c)] = sample
                    yield {
                        "run": run, "controller": c, "seed": sample.seed,
                        "scenario": sample.scenario,
                        "path_points": spec.path_points if spec.store_paths else 0,
                    }

        interrupted = False
        files: list[Path] = []
        try:
            for outcome in executor.imap(tasks()):
                sample = pending.pop((outcome["run"], outcome["controller"]))
                emit(make_record(campaign.name, scenario_name, sample, outcome))
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            journal.close()
            if bar is not None:
                bar.close()
            df = records_to_frame(latest_records(records, spec.runs), controllers)
            files += write_tables(df, out)
    summary = None
    if report:
        from omnifault.campaign.summary import write_report

        summary, report_files = write_report(
            df, out, figures=figures, fmt=fmt, campaign=campaign.name
        )
        files += report_files
    return CampaignOutcome(
        out_dir=out, results=df, summary=summary, new_rows=counts["new"], resumed_rows=resumed,
        interrupted=interrupted, executor=executor.description,
        wall_time_s=time.perf_counter() - t0, files=files,
    )


def _progress(enabled: bool, total: int, initial: int, name: str) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=name, unit="mission", dynamic_ncols=True)


def parse_run_id(run_id: str | int) -> tuple[int, str | None]:
    """``"17"`` -> ``(17, None)`` (every controller); ``"17:oracle"`` -> ``(17, "oracle")``."""
    text = str(run_id).strip()
    head, _, ctrl = text.partition(":")
    try:
        run = int(head)
    except ValueError:
        raise CampaignError(
            f"run id must be RUN or RUN:CONTROLLER (e.g. 17 or 17:oracle), got {text!r}"
        ) from None
    if run < 0:
        raise CampaignError(f"run id must be >= 0, got {run}")
    return run, (ctrl or None)


@dataclass
class ReplayResult:
    """One replayed (run, controller): its metrics, where they were written, and the check."""

    run: int
    controller: str
    seed: int
    params: dict[str, Any]
    redraws: int
    metrics: dict[str, Any] | None
    error: str | None
    out_dir: Path
    differences: list[str] | None = None  # vs the campaign's row (None: not compared)


def replay(
    campaign: Campaign,
    run_id: str | int,
    out_dir: str | Path,
    *,
    run_fn: RunFn | None = None,
    compare_with: str | Path | pd.DataFrame | None = None,
    figures: bool = False,
    mcap: bool = False,
) -> list[ReplayResult]:
    """Re-run one campaign row alone (in this process) from its seed.

    ``run_id`` is ``RUN`` (every controller) or ``RUN:CONTROLLER``. Each replay writes
    ``metrics.json`` and ``trajectory.csv`` (plus figures if asked) to ``out_dir`` (one
    controller) or ``out_dir/<controller>/``, and ``replay.json`` with the sampled parameters.
    With ``compare_with`` (a campaign directory or results table) each replay is compared with
    the campaign's ``metrics.json`` for that row; wall-clock timings are left out of the check
    (:data:`~omnifault.campaign.results.MEASURED_METRICS`). With ``mcap`` each replay of the
    simulator also writes ``run.mcap`` (:func:`omnifault.sim.recording.write_result`).
    """
    run, only = parse_run_id(run_id)
    if run >= campaign.spec.runs:
        raise CampaignError(
            f"run {run} does not exist: the campaign has runs 0..{campaign.spec.runs - 1}"
        )
    if only is not None and only not in campaign.controllers:
        raise CampaignError(
            f"controller {only!r} is not in this campaign (controllers: "
            f"{', '.join(campaign.controllers)})"
        )
    controllers = [only] if only else campaign.controllers
    table = None
    if compare_with is not None:
        from omnifault.campaign.results import read_results

        table = compare_with if isinstance(compare_with, pd.DataFrame) else read_results(
            compare_with
        )
    sample = campaign.sample(run)
    out = Path(out_dir).resolve()
    results = []
    for c in controllers:
        target = out if len(controllers) == 1 else out / c
        target.mkdir(parents=True, exist_ok=True)
        metrics = None
        error = sample.error
        if sample.scenario is not None:
            if run_fn is None:
                from omnifault.campaign.worker import run_simulation

                try:
                    res = run_simulation(sample.scenario, c, sample.seed)
                except Exception as err:  # noqa: BLE001 - same contract as a campaign row
                    error = f"{type(err).__name__}: {err}"
                else:
                    res.save(target)
                    if mcap:
                        from omnifault.sim.recording import MCAP_NAME, write_result

                        write_result(res, target / MCAP_NAME)
                    if figures:
                        from omnifault.viz import save_figures

                        save_figures(res, target)
                    metrics = res.metrics.to_dict()
            else:
                outcome = execute_task(
                    {"run": run, "controller": c, "seed": sample.seed,
                     "scenario": sample.scenario, "path_points": 0},
                    run_fn,
                )
                metrics, error = outcome["metrics"], outcome["error"]
                if metrics is not None:
                    (target / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        info = {
            "campaign": campaign.name, "run": run, "controller": c, "seed": sample.seed,
            "redraws": sample.redraws, "params": sample.params, "error": error,
            "scenario": sample.scenario,
        }
        (target / "replay.json").write_text(json.dumps(info, indent=2) + "\n")
        diffs = None
        if table is not None:
            recorded = row_metrics(table, run, c)
            if recorded is None or metrics is None:
                diffs = (
                    [] if recorded is None and metrics is None
                    else ["the campaign has no metrics for this row" if recorded is None
                          else "the replay produced no metrics"]
                )
            else:
                diffs = compare_metrics(json.loads(json.dumps(metrics)), recorded)
        results.append(ReplayResult(
            run=run, controller=c, seed=sample.seed, params=sample.params,
            redraws=sample.redraws, metrics=metrics, error=error, out_dir=target,
            differences=diffs,
        ))
    return results
