"""The Dask backend of the executor: the cases of a study on a Dask cluster, one machine or many.

``--dask local`` starts a ``LocalCluster`` on this machine (``--workers N``
worker processes, two by default, one thread each); ``--dask
tcp://HOST:8786`` uses a running scheduler and the workers it has.  Either
way a case runs as on the local pool (``dask_task.run_task``: a supervised
case process forked by the worker's case server, which the backend starts on
each worker as soon as it is connected) and comes back as the same
``RunResult``, so a study's table is the same.

Nothing travels by path: the FMUs go to the cluster once per study as data
keyed by their SHA-256 (``cosim-fmu-<sha256>``, moved between workers by
Dask, cached on each worker), the scenario inside the ``CaseJob``.  A case's
files come back as bytes and are written here into its ``out_dir``.  The
workers need the same cosim installed, and nothing else: no checkout, no
shared file system.

One thread per worker, because a worker's task threads would share one
process (and pythonfmu embeds one interpreter per process); at most as many
cases are submitted as the cluster has threads, in the jobs' order, so a
stop leaves no queued task behind: the study's stop variable
(``cosim-stop-<id>``) tells the running tasks to pass the signal on.
"""
from __future__ import annotations

import dataclasses
import logging
import queue
import re
import signal
import uuid
from collections import deque
from pathlib import Path
from typing import Any, Iterator, Sequence

from cosim.errors import CosimError
from cosim.processes.case_job import CaseJob, failed
from cosim.processes.dask_task import leave_terminal_group, run_task, start_case_server
from cosim.processes.executor import DASK_LOCAL_WORKERS, CaseEvent, Report
from cosim.processes.owned_scratch import owned_folder, release
from cosim.processes.stop_signals import StopSignals
from cosim.runs.manifest import sha256_bytes
from cosim.runs.run_result import RunResult

#: how long to wait for a scheduler to answer, and for a scheduler with no worker to get one [s]
CONNECT_TIMEOUT = 30.0
_ADDRESS = re.compile(r"^(tcp|tls|ws|wss)://[^\s/:]+(:\d+)?$")
_POLL = 0.1
_DASK_LOGGER = logging.getLogger("distributed")


class DaskBackend:
    """Cases on a Dask cluster; a context manager: the cluster (or the connection) lives as long as the ``with``."""

    def __init__(self, address: str, workers: int | None = None) -> None:
        if address != "local" and not _ADDRESS.match(address):
            raise CosimError(f"--dask {address}: expected 'local' or a scheduler's address such as "
                             "tcp://HOST:8786")
        if address != "local" and workers is not None:
            raise CosimError(f"--workers {workers} goes with --dask local: the scheduler at {address} uses the "
                             "workers started for it (`dask worker " + address + "`)")
        self.address = address
        self.workers = workers or DASK_LOCAL_WORKERS
        self._cluster: Any = None
        self._client: Any = None
        self._scratch: Path | None = None
        self._logger_level = logging.NOTSET

    def __enter__(self) -> "DaskBackend":
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise CosimError("--dask needs Dask's distributed package: pip install 'cosim[dask]'") from None
        # the scheduler of a LocalCluster logs into this process: its INFO lines only with the command's --verbose
        self._logger_level = _DASK_LOGGER.level
        _DASK_LOGGER.setLevel(max(logging.getLogger().getEffectiveLevel(), logging.WARNING))
        try:
            if self.address == "local":
                # the workers' files and Dask's locks (dask-scratch-space, in the working folder by default) in a
                # folder of this process's, removed with the cluster
                import dask

                self._scratch = owned_folder("cosim_dask_")
                with dask.config.set({"temporary-directory": str(self._scratch)}):
                    self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                                 dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
                                                 local_directory=str(self._scratch))
                self._client = Client(self._cluster)
                self._client.run(leave_terminal_group)      # first: the case servers go with the workers' groups
            else:
                self._client = Client(self.address, timeout=CONNECT_TIMEOUT)
                self._client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
                self.workers = sum(self._client.nthreads().values())
            self._client.run(start_case_server)
        except (OSError, TimeoutError) as exc:
            self.__exit__()
            what = ("no Dask scheduler answered" if self._client is None
                    else f"the scheduler has no worker after {CONNECT_TIMEOUT:g} s (start one: dask worker "
                         f"{self.address})")
            raise CosimError(f"--dask {self.address}: {what}: {exc}") from None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        if self._scratch is not None:
            release(self._scratch)
        self._client = self._cluster = self._scratch = None
        _DASK_LOGGER.setLevel(self._logger_level)

    @property
    def dashboard(self) -> str | None:
        """The address of the Dask dashboard (the scheduler's status page)."""
        return self._client.dashboard_link if self._client is not None else None

    def describe(self) -> str:
        if self.address == "local":
            return f"a Dask LocalCluster of {self.workers} worker process{'es' if self.workers != 1 else ''}"
        return f"the Dask scheduler {self.address} ({self.workers} worker thread{'s' if self.workers != 1 else ''})"

    def run(self, jobs: Sequence[CaseJob], stops: StopSignals, report: Report) -> Iterator[RunResult]:
        from distributed import Variable, wait
        from distributed.client import FuturesCancelledError

        client, study = self._client, uuid.uuid4().hex
        topic, stop = f"cosim-events-{study}", Variable(f"cosim-stop-{study}", client)
        stop.set(0)
        events: queue.SimpleQueue = queue.SimpleQueue()
        client.subscribe_topic(topic, lambda event: events.put(event[1]))
        fmus = self._ship(jobs)
        waiting, running, stopping, ended = deque(jobs), {}, False, set()
        try:
            while waiting or running:
                while waiting and len(running) < self.workers and stops.received is None:
                    job = waiting.popleft()
                    future = client.submit(run_task, job, {f["sha256"]: fmus[f["sha256"]] for f in job.fmus},
                                           stop.name, topic, key=f"cosim-case-{study}-{len(jobs) - len(waiting)}",
                                           pure=False)
                    running[future] = job
                if stops.received is not None and not stopping:
                    stopping = True
                    stop.set(int(stops.received))
                if not running:
                    break
                try:
                    wait(list(running), timeout=_POLL, return_when="FIRST_COMPLETED")
                except (TimeoutError, FuturesCancelledError):     # none ended, or one was lost: seen below
                    pass
                _relay(events, report, ended)
                for future in [f for f in running if f.done()]:
                    job = running.pop(future)
                    ended.add(job.key)
                    yield _collected(future, job)
        finally:
            client.unsubscribe_topic(topic)
            if running:                     # the caller left early (an exception): the running cases stop
                stop.set(int(stops.received or signal.SIGTERM))
                client.cancel(list(running))
            else:
                stop.delete()

    def _ship(self, jobs: Sequence[CaseJob]) -> dict[str, Any]:
        """Each FMU of the jobs on the cluster, once, keyed by its SHA-256: the futures by SHA-256."""
        paths = {f["sha256"]: Path(f["path"]) for job in jobs for f in job.fmus}
        data = {}
        for sha256, path in paths.items():
            try:
                content = path.read_bytes()
            except OSError as exc:
                raise CosimError(f"{path}: cannot read the FMU to send it to the Dask workers: "
                                 f"{exc.strerror or exc}") from None
            if sha256_bytes(content) != sha256:
                raise CosimError(f"{path} changed since the study read it (its SHA-256 is no longer {sha256})")
            data[f"cosim-fmu-{sha256}"] = content
        # on every worker: none holds the only copy (a worker may die)
        futures = self._client.scatter(data, broadcast=True) if data else {}
        return {key.removeprefix("cosim-fmu-"): future for key, future in futures.items()}


def _relay(events: queue.SimpleQueue, report: Report, ended: set[str]) -> None:
    """The tasks' events, reported in this thread (the progress bar is not thread-safe); none of a case that
    has ended."""
    while not events.empty():
        key, kind, *time = events.get()
        if key not in ended:
            report(CaseEvent(kind, key, time=time[0] if time else None))


def _collected(future: Any, job: CaseJob) -> RunResult:
    """The outcome of a finished task, its files written into the job's ``out_dir``; a task that failed (the
    worker could not run it) is a partial case naming why."""
    if future.status == "error":
        error = future.exception()
        return failed(job, f"the Dask task of the case failed: {type(error).__name__}: {error}")
    if future.status != "finished":             # its worker died, with the FMUs it held
        return failed(job, f"the Dask task of the case was {future.status} (its worker was lost)")
    outcome, files = future.result()
    if job.out_dir is not None:
        written = []
        for name, content in files.items():
            path = job.out_dir / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(content)
            written.append(path)
        outcome = dataclasses.replace(outcome, files=written)
    return outcome
