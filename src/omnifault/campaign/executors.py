"""Where campaign tasks run: in this process, in local worker processes, or on a Dask cluster.

Every executor has ``imap(tasks) -> iterator of outcomes`` (completion order) and a
``description``; one that talks to a cluster also has ``connect()`` and ``close()``, so a
refused connection is known before anything is written. Tasks and outcomes are the plain dicts
of :mod:`omnifault.campaign.worker`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import uuid
import warnings
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from omnifault.campaign.cluster import (
    CONNECT_TIMEOUT_S,
    SchedulerConnectionError,
    connection_error_message,
    one_line,
    plaintext_risk,
)
from omnifault.campaign.worker import THREAD_ENV, RunFn, execute_task


def _crash_outcome(task: dict[str, Any], message: str) -> dict[str, Any]:
    return {
        "run": task["run"], "controller": task["controller"], "seed": task["seed"],
        "status": "error", "metrics": None, "path_xy": None, "error": message,
        "error_detail": None, "worker": None, "elapsed_s": None, "cpu_s": None,
    }


class InlineExecutor:
    """Runs every task in this process, one after the other (debugging, tiny campaigns)."""

    def __init__(self, run_fn: RunFn | None = None) -> None:
        self.run_fn = run_fn
        self.description = "in-process (serial)"

    def imap(self, tasks: Iterable[dict[str, Any]]) -> Iterator[dict[str, Any]]:
        for task in tasks:
            yield execute_task(task, self.run_fn)


def _worker_main(conn: Any, run_fn: RunFn | None) -> None:
    """A local worker: run the tasks the parent sends until told to stop or the pipe is gone."""
    # Ctrl-C reaches the whole process group; the parent decides what to do with the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        outcome = execute_task(task, run_fn)
        try:
            conn.send(outcome)
        except OSError:  # BrokenPipeError and the like: the parent is gone, so is the row
            return


@contextlib.contextmanager
def _environ(extra: dict[str, str]) -> Iterator[None]:
    old = {k: os.environ.get(k) for k in extra}
    os.environ.update(extra)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@dataclass(eq=False)
class _Slot:
    proc: Any
    conn: Any


class LocalExecutor:
    """``workers`` local processes (``spawn`` start method), one task each at a time.

    Each worker is a fresh interpreter started with BLAS / OpenMP pinned to one thread
    (:data:`~omnifault.campaign.worker.THREAD_ENV`), so its solver is built once and reused.
    The parent knows which task every worker holds: if a worker process dies (killed, out of
    memory, a crash in native code) it is replaced and its task is tried again, up to
    ``max_attempts`` times in all, after which the task becomes an ``error`` outcome.
    """

    def __init__(
        self,
        workers: int,
        run_fn: RunFn | None = None,
        max_attempts: int = 2,
        start_method: str = "spawn",
    ) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        if max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {max_attempts}")
        self.workers = workers
        self.run_fn = run_fn
        self.max_attempts = max_attempts
        self.start_method = start_method
        self.description = f"{workers} local worker process(es)"
        self.restarts = 0

    def _start(self, ctx: Any) -> _Slot:
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_worker_main, args=(child, self.run_fn), daemon=True)
        with _environ(THREAD_ENV):
            proc.start()
        child.close()
        return _Slot(proc, parent)

    def imap(self, tasks: Iterable[dict[str, Any]]) -> Iterator[dict[str, Any]]:
        import multiprocessing as mp
        from multiprocessing.connection import wait

        ctx = mp.get_context(self.start_method)
        source = iter(tasks)
        retry: deque[dict[str, Any]] = deque()
        attempts: dict[tuple[int, str], int] = {}
        slots: list[_Slot] = []
        busy: dict[_Slot, dict[str, Any]] = {}
        exhausted = False
        clean = False
        try:
            slots = [self._start(ctx) for _ in range(self.workers)]
            while True:
                for i, slot in enumerate(slots):
                    if slot in busy:
                        continue
                    if retry:
                        task = retry.popleft()
                    elif not exhausted:
                        nxt = next(source, None)
                        if nxt is None:
                            exhausted = True
                            continue
                        task = nxt
                    else:
                        continue
                    if not slot.proc.is_alive():
                        slot = slots[i] = self._replace(ctx, slot)
                    slot.conn.send(task)
                    busy[slot] = task
                if not busy:
                    break
                handles = [s.conn for s in busy] + [s.proc.sentinel for s in busy]
                ready = set(wait(handles))
                for slot in list(busy):
                    if slot.conn not in ready and slot.proc.sentinel not in ready:
                        continue
                    outcome = None
                    with contextlib.suppress(EOFError, OSError):
                        if slot.conn.poll():
                            outcome = slot.conn.recv()
                    if outcome is not None:
                        del busy[slot]
                        yield outcome
                        continue
                    if slot.proc.is_alive():
                        continue
                    task = busy.pop(slot)
                    code = slot.proc.exitcode
                    i = slots.index(slot)
                    slots[i] = self._replace(ctx, slot)
                    key = (task["run"], task["controller"])
                    attempts[key] = attempts.get(key, 1) + 1
                    if attempts[key] <= self.max_attempts:
                        retry.append(task)
                    else:
                        yield _crash_outcome(
                            task,
                            f"WorkerDied: the worker process exited with code {code} while "
                            f"running this task ({self.max_attempts} attempts)",
                        )
            clean = True
        finally:
            self._shutdown(slots, graceful=clean)

    def _replace(self, ctx: Any, slot: _Slot) -> _Slot:
        with contextlib.suppress(Exception):
            slot.conn.close()
        slot.proc.join(timeout=1.0)
        self.restarts += 1
        return self._start(ctx)

    @staticmethod
    def _shutdown(slots: list[_Slot], graceful: bool) -> None:
        for s in slots:
            if graceful:
                with contextlib.suppress(Exception):
                    s.conn.send(None)
            elif s.proc.is_alive():
                s.proc.terminate()
        for s in slots:
            s.proc.join(timeout=5.0 if graceful else 2.0)
            if s.proc.is_alive():
                s.proc.kill()
                s.proc.join(timeout=2.0)
            with contextlib.suppress(Exception):
                s.conn.close()


class DaskExecutor:
    """Tasks on a Dask distributed cluster (an address, or a ``LocalCluster`` of ``n`` workers).

    Security is Dask's own configuration (``distributed.comm.tls.*``,
    ``distributed.comm.require-encryption``, from ``~/.config/dask/*.yaml`` or ``DASK_*``
    environment variables): a ``tls://`` address uses the client certificate configured there.
    A plain ``tcp://`` address off this machine gets a ``UserWarning``. :meth:`connect` fails
    within ``connect_timeout_s`` with a :class:`SchedulerConnectionError` whose one-line message
    names the address and says whether TLS refused the connection.

    Only the task dicts travel (one module-level function, :func:`execute_task`, is submitted);
    each Dask worker thread builds its own simulator on first use.
    At most ``window`` tasks are in flight (default: twice the cluster's threads), so a campaign
    of many runs does not flood the scheduler. A task that kills its worker repeatedly
    (Dask's ``KilledWorker``) becomes an ``error`` outcome; losing the scheduler stops the
    campaign (every finished row is already on disk; re-running resumes).
    """

    def __init__(
        self,
        address: str | None = None,
        local_workers: int | None = None,
        run_fn: RunFn | None = None,
        window: int | None = None,
        processes: bool = True,
        threads_per_worker: int = 1,
        connect_timeout_s: float = CONNECT_TIMEOUT_S,
        workers_timeout_s: float = 120.0,
    ) -> None:
        for name, value in (("connect_timeout_s", connect_timeout_s),
                            ("workers_timeout_s", workers_timeout_s)):
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not math.isfinite(value) or value <= 0):
                raise ValueError(f"{name} must be a number of seconds > 0, got {value!r}")
        if (address is None) == (local_workers is None):
            raise ValueError("give exactly one of a scheduler address and local_workers")
        if local_workers is not None and (
            isinstance(local_workers, bool) or not isinstance(local_workers, int)
            or local_workers < 1
        ):
            raise ValueError(f"dask local workers must be an integer >= 1, got {local_workers!r}")
        self.address = address
        self.local_workers = local_workers
        self.run_fn = run_fn
        self.window = window
        self.processes = processes
        self.threads_per_worker = threads_per_worker
        self.connect_timeout_s = float(connect_timeout_s)
        self.workers_timeout_s = float(workers_timeout_s)
        self._client: Any = None
        self._cluster: Any = None
        self.description = (
            f"Dask scheduler {address}"
            if address
            else f"Dask LocalCluster ({local_workers} worker(s), "
            f"{'processes' if processes else 'threads'})"
        )

    def connect(self) -> None:
        """Reach the scheduler (or start the ``LocalCluster``) and wait for one worker.

        Does nothing if already connected. Raises :class:`SchedulerConnectionError`.
        """
        if self._client is not None:
            return
        try:
            from distributed import Client, LocalCluster
        except ImportError as err:  # pragma: no cover - optional extra
            raise ValueError(
                f"the dask executor needs the 'dask' extra (pip install omnifault[dask]): {err}"
            ) from None
        try:
            if self.address is None:
                self._cluster = LocalCluster(
                    n_workers=self.local_workers, threads_per_worker=self.threads_per_worker,
                    processes=self.processes, dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
                self._client = Client(self._cluster)
            else:
                risk = plaintext_risk(self.address)
                if risk is not None:
                    warnings.warn(risk, UserWarning, stacklevel=2)
                try:
                    self._client = Client(self.address, timeout=self.connect_timeout_s)
                except Exception as err:  # noqa: BLE001 - every refusal becomes one clear line
                    message = connection_error_message(self.address, err,
                                                       self.connect_timeout_s)
                    raise SchedulerConnectionError(one_line(message)) from None
            try:
                self._client.wait_for_workers(1, timeout=self.workers_timeout_s)
            except TimeoutError:
                raise SchedulerConnectionError(
                    f"no Dask worker joined {self.description} within "
                    f"{self.workers_timeout_s:g} s"
                ) from None
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Disconnect (and stop the ``LocalCluster``); safe to call more than once."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        if client is not None:
            with contextlib.suppress(Exception):
                client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()

    def imap(self, tasks: Iterable[dict[str, Any]]) -> Iterator[dict[str, Any]]:
        owned = self._client is None  # connected here: disconnect here too
        source = iter(tasks)
        try:
            self.connect()
            from distributed import as_completed
            from distributed.scheduler import KilledWorker

            client = self._client
            nthreads = sum(client.nthreads().values()) or 1
            window = self.window or max(2, 2 * nthreads)
            inflight: dict[Any, dict[str, Any]] = {}
            ac = as_completed()

            def submit(task: dict[str, Any]) -> None:
                key = f"omnifault-{task['run']}-{task['controller']}-{uuid.uuid4().hex[:8]}"
                fut = client.submit(execute_task, task, self.run_fn, key=key, pure=False)
                inflight[fut.key] = task
                ac.add(fut)

            for _ in range(window):
                task = next(source, None)
                if task is None:
                    break
                submit(task)
            for fut in ac:
                task = inflight.pop(fut.key)
                try:
                    outcome = fut.result()
                except KilledWorker as err:
                    outcome = _crash_outcome(task, f"KilledWorker: {err}")
                fut.release()
                yield outcome
                nxt = next(source, None)
                if nxt is not None:
                    submit(nxt)
        finally:
            if owned:
                self.close()
