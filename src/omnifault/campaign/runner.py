"""Run a campaign (resumable), and replay one of its rows alone."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import threading
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from omnifault.campaign.cluster import CONNECT_TIMEOUT_S
from omnifault.campaign.directory import META, read_directory, resume_warnings
from omnifault.campaign.executors import DaskExecutor, InlineExecutor, LocalExecutor
from omnifault.campaign.journal import JOURNAL, Journal, SkippedLine
from omnifault.campaign.results import (
    compare_metrics,
    latest_records,
    make_record,
    records_to_frame,
    row_metrics,
    write_tables,
)
from omnifault.campaign.spec import (
    SCHEDULER_ADDRESS,
    Campaign,
    CampaignError,
    CampaignWarning,
    RunSample,
)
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
    skipped_lines : list of SkippedLine
        Damaged lines of ``journal.jsonl`` that were skipped (line number and why); the rows
        they held, if any, were run again.
    warnings : list of str
        What was repaired or passed over (each also given as a
        :class:`~omnifault.campaign.spec.CampaignWarning`).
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
    skipped_lines: list[SkippedLine] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def _check_count(name: str, value: Any, minimum: int) -> None:
    if value is not None and (
        isinstance(value, bool) or not isinstance(value, int) or value < minimum
    ):
        raise CampaignError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _check_seconds(name: str, value: Any, allow_zero: bool = False) -> None:
    ok = (not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
          and (value >= 0 if allow_zero else value > 0))
    if not ok:
        raise CampaignError(
            f"{name} must be a number of seconds {'>= 0' if allow_zero else '> 0'}, "
            f"got {value!r}"
        )


def _check_format(fmt: str) -> None:
    from omnifault.viz.plots import check_format

    try:
        check_format(fmt)
    except ValueError as err:
        raise CampaignError(f"figure format: {err}") from None


def make_executor(
    campaign: Campaign,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    run_fn: RunFn | None = None,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
) -> Any:
    """The executor the arguments (then the campaign file) ask for; connects to nothing.

    ``dask_local`` starts a ``LocalCluster`` with that many worker processes; ``scheduler``
    connects to a running cluster (giving up after ``connect_timeout_s``) with the security of
    Dask's configuration; ``workers`` local processes (``0`` runs in this process); without
    any of them, the file's ``executor`` (``dask`` with its ``scheduler``), else its
    ``workers``, else one process per CPU. Every argument is checked here
    (:class:`CampaignError`), before anything is started or written.
    """
    spec = campaign.spec
    given = [n for n, v in (("workers", workers), ("scheduler", scheduler),
                            ("dask_local", dask_local)) if v is not None]
    if len(given) > 1:
        raise CampaignError(
            f"give only one of workers, scheduler and dask_local, got {' and '.join(given)}"
        )
    _check_count("workers", workers, 0)
    _check_count("dask_local", dask_local, 1)
    _check_seconds("connect_timeout_s", connect_timeout_s)
    if dask_local is not None:
        return DaskExecutor(local_workers=dask_local, run_fn=run_fn)
    if scheduler is not None or (workers is None and spec.executor == "dask"):
        address = scheduler or spec.scheduler
        if address is None:
            raise CampaignError(
                f"{campaign.source}: executor is dask but no scheduler address is given "
                "(scheduler: tls://HOST:PORT in the file, --scheduler, or --dask-local N)"
            )
        if not SCHEDULER_ADDRESS.match(address):
            raise CampaignError(
                f"scheduler must be an address like tls://HOST:PORT or tcp://HOST:PORT, "
                f"got {address!r}"
            )
        return DaskExecutor(address=address, run_fn=run_fn, connect_timeout_s=connect_timeout_s)
    n = workers if workers is not None else spec.workers
    if n is None:
        n = os.cpu_count() or 1
    if n == 0:
        return InlineExecutor(run_fn=run_fn)
    return LocalExecutor(n, run_fn=run_fn)


def _write_meta(out: Path, campaign: Campaign) -> None:
    meta = {
        "name": campaign.name,
        "source": campaign.source,
        "fingerprint": campaign.fingerprint(),
        "runs": campaign.spec.runs,
        "controllers": campaign.controllers,
        "campaign": campaign.spec.to_file_dict(),
        "base_scenario": campaign.base,
    }
    tmp = out / f".{META}.tmp"
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    os.replace(tmp, out / META)


def _out_dir(out_dir: str | Path) -> Path:
    """The absolute output directory; refuses a path that cannot be one. Writes nothing."""
    if not str(out_dir).strip():
        raise CampaignError("the output directory (--out) must not be empty")
    # absolute: nothing a worker thread does to the working directory can move the output
    out = Path(out_dir).resolve()
    for p in (out, *out.parents):
        if p.exists():
            if not p.is_dir():
                raise CampaignError(
                    f"output directory {str(out)!r}: {str(p)!r} is a file, not a directory"
                )
            if not os.access(p, os.W_OK | os.X_OK):
                raise CampaignError(
                    f"output directory {str(out)!r}: {str(p)!r} is not writable"
                )
            break
    return out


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


@dataclass
class _Counts:
    """What the progress bar shows: every finished row, resumed ones included."""

    new: int = 0
    errors: int = 0
    not_completed: int = 0
    redraws_by_run: dict[int, int] = field(default_factory=dict)

    def add(self, rec: dict[str, Any]) -> None:
        self.errors += rec["status"] == "error"
        self.not_completed += rec["status"] not in ("completed", "error")
        self.redraws_by_run.setdefault(int(rec["run"]), int(rec.get("redraws") or 0))

    def postfix(self) -> dict[str, int]:
        return {"errors": self.errors, "not_completed": self.not_completed,
                "redraws": sum(self.redraws_by_run.values())}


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

    Every argument is checked, and ``out_dir`` is checked to hold nothing but this campaign
    (:mod:`omnifault.campaign.directory`), before anything is written: a refusal
    (:class:`CampaignError`, one line) leaves no file behind. Damaged journal lines are
    skipped (their rows run again) and a damaged ``campaign.json`` of this campaign is rebuilt,
    each with a :class:`~omnifault.campaign.spec.CampaignWarning` (also in
    :attr:`CampaignOutcome.warnings`).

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
    if report and figures:
        _check_format(fmt)
    _check_seconds("checkpoint_s", checkpoint_s, allow_zero=True)
    out = _out_dir(out_dir)
    if executor is None:
        executor = make_executor(campaign, workers, scheduler, dask_local, run_fn,
                                 connect_timeout_s)
    state = read_directory(out)
    notes = resume_warnings(campaign, state)
    # the cluster first: a refused or unreachable scheduler leaves no directory behind
    with _connected(executor):
        try:
            out.mkdir(parents=True, exist_ok=True)
            _write_meta(out, campaign)
        except OSError as err:
            raise CampaignError(
                f"cannot write to the output directory {str(out)!r}: {err.strerror or err}"
            ) from None
        for note in notes:
            warnings.warn(note, CampaignWarning, stacklevel=2)
        journal = Journal(out / JOURNAL)
        journal.repair(state.journal)
        df, counts, resumed, files = _execute(
            campaign, out, executor, journal, state.journal.records, progress=progress,
            retry_errors=retry_errors, checkpoint_s=checkpoint_s,
        )
    summary = None
    if report:
        from omnifault.campaign.summary import write_report

        summary, report_files = write_report(
            df, out, figures=figures, fmt=fmt, campaign=campaign.name,
            skipped_lines=state.journal.skipped,
        )
        files += report_files
    return CampaignOutcome(
        out_dir=out, results=df, summary=summary, new_rows=counts.new, resumed_rows=resumed,
        interrupted=False, executor=executor.description,
        wall_time_s=time.perf_counter() - t0, files=files,
        skipped_lines=list(state.journal.skipped), warnings=notes,
    )


def _execute(
    campaign: Campaign,
    out: Path,
    executor: Any,
    journal: Journal,
    records: list[dict[str, Any]],
    *,
    progress: bool,
    retry_errors: bool,
    checkpoint_s: float,
) -> tuple[pd.DataFrame, _Counts, int, list[Path]]:
    """Run every row not in ``records`` yet; the table, the counts, resumed rows, files."""
    spec = campaign.spec
    controllers = campaign.controllers
    scenario_name = str(campaign.base.get("name"))
    fingerprint = campaign.fingerprint()
    counts = _Counts()
    done: set[tuple[int, str]] = set()
    for r in latest_records(records, spec.runs):
        if not (retry_errors and r["status"] == "error"):
            done.add((r["run"], r["controller"]))
            counts.add(r)
    total = spec.runs * len(controllers)
    resumed = len(done)
    pending: dict[tuple[int, str], RunSample] = {}
    bar = _progress(progress, total, resumed, campaign.name, counts.postfix())
    last_checkpoint = time.monotonic()

    def emit(rec: dict[str, Any]) -> None:
        nonlocal last_checkpoint
        with _sigint_deferred():  # a Ctrl-C between the two would leave the tables a row short
            journal.append(rec)
            records.append(rec)
        counts.new += 1
        counts.add(rec)
        if bar is not None:
            bar.set_postfix(counts.postfix(), refresh=False)
            bar.update(1)
        if time.monotonic() - last_checkpoint >= checkpoint_s:
            write_tables(records_to_frame(latest_records(records, spec.runs), controllers), out)
            last_checkpoint = time.monotonic()

    def tasks() -> Iterator[dict[str, Any]]:
        for run in range(spec.runs):
            todo = [c for c in controllers if (run, c) not in done]
            if not todo:
                continue
            sample = campaign.sample(run)
            counts.redraws_by_run[run] = sample.redraws
            for c in todo:
                if sample.scenario is None:
                    outcome = {"controller": c, "status": "error", "error": sample.error}
                    emit(make_record(campaign.name, scenario_name, sample, outcome, fingerprint))
                    continue
                pending[(run, c)] = sample
                yield {
                    "run": run, "controller": c, "seed": sample.seed,
                    "scenario": sample.scenario,
                    "path_points": spec.path_points if spec.store_paths else 0,
                }

    files: list[Path] = []
    try:
        for outcome in executor.imap(tasks()):
            sample = pending.pop((outcome["run"], outcome["controller"]))
            emit(make_record(campaign.name, scenario_name, sample, outcome, fingerprint))
    finally:
        journal.close()
        if bar is not None:
            bar.set_postfix(counts.postfix(), refresh=False)
            bar.close()
        df = records_to_frame(latest_records(records, spec.runs), controllers)
        files += write_tables(df, out)
    return df, counts, resumed, files


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold SIGINT back for the block (POSIX main thread; elsewhere a no-op): the
    ``KeyboardInterrupt`` of a Ctrl-C that arrives meanwhile is raised right after it."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not \
            threading.main_thread():  # fmt: skip
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _progress(enabled: bool, total: int, initial: int, name: str,
              postfix: dict[str, int]) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=name, unit="mission", dynamic_ncols=True,
                postfix=postfix)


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


def _comparison_table(campaign: Campaign, compare_with: str | Path | pd.DataFrame) -> pd.DataFrame:
    """The results table to check a replay against; refuses one of another campaign."""
    from omnifault.campaign.directory import held_campaign, other_campaign
    from omnifault.campaign.results import read_results

    if isinstance(compare_with, pd.DataFrame):
        table, where = compare_with, "the results table"
    else:
        p = Path(compare_with)
        where = str(p)
        if p.is_dir():
            name, fp = held_campaign(read_directory(p))
            if fp is not None and fp != campaign.fingerprint():
                raise CampaignError(other_campaign(where, name, fp, campaign))
        try:
            table = read_results(p)
        except ValueError as err:
            raise CampaignError(str(err)) from None
    names = set(table["campaign"].dropna().astype(str)) if "campaign" in table.columns else set()
    if names and campaign.name not in names:
        raise CampaignError(other_campaign(where, sorted(names)[0], None, campaign))
    return table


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
    fmt: str = "png",
    mcap: bool = False,
) -> list[ReplayResult]:
    """Re-run one campaign row alone (in this process) from its seed.

    ``run_id`` is ``RUN`` (every controller) or ``RUN:CONTROLLER``. Each replay writes
    ``metrics.json`` and ``trajectory.csv`` (plus figures if asked) to ``out_dir`` (one
    controller) or ``out_dir/<controller>/``, and ``replay.json`` with the sampled parameters.
    With ``compare_with`` (a campaign directory or results table) each replay is compared with
    the campaign's ``metrics.json`` for that row; wall-clock timings are left out of the check
    (:data:`~omnifault.campaign.results.MEASURED_METRICS`). A ``compare_with`` of another
    campaign is refused (:class:`CampaignError`: ``DIR holds campaign X, not Y``) before
    anything runs or is written. With ``mcap`` each replay of the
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
        table = _comparison_table(campaign, compare_with)
    if figures:
        _check_format(fmt)
    out = _out_dir(out_dir)
    sample = campaign.sample(run)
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

                        save_figures(res, target, fmt=fmt)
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
