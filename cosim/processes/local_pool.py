"""The local backend: each case in a fresh process of its own, at most ``workers`` at once.

A supervised run forks its worker, and forking a process that has threads
(pyarrow's and matplotlib's, once a case has written its files) can deadlock
the child.  So no case runs in a long-lived pool process: each is a new
process made by multiprocessing's *forkserver*, a single-threaded server
started once per command with the cosim modules already imported (a case
starts in milliseconds, not the half second of a fresh interpreter; the only
other threads in it, OpenBLAS's and pyarrow's allocator's, are made safe to
fork by those libraries).  The
case process runs ``case_job.run_case`` (which forks the supervised worker
from it: it is single-threaded), sends its events and its outcome through a
pipe, and exits.

A case process leads a process group of its own (a terminal's Ctrl-C reaches
the command only, which passes it on once to every running case) and dies with
the command (``PR_SET_PDEATHSIG``).  A case process that dies without an
outcome (killed from outside) is a partial case naming how it ended.
"""
from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import tempfile
import time
import traceback
from collections import deque
from dataclasses import dataclass
from typing import Iterator, Sequence

from cosim.errors import CosimError
from cosim.processes.case_job import (
    DRAWING_IMPORTS,
    SOLVING_IMPORTS,
    STEPPING_IMPORTS,
    WRITING_IMPORTS,
    CaseJob,
    failed,
    not_run,
    run_case,
)
from cosim.processes.executor import CaseEvent, Report
from cosim.processes.owned_scratch import owned_folder, release
from cosim.processes.stop_signals import StopSignals
from cosim.processes.supervised_worker import die_with
from cosim.processes.supervisor import KILL_AFTER
from cosim.runs.run_result import RunResult

#: how often a case reports the simulated time it reached [s]
PROGRESS_EVERY = 0.25
#: a case process that has not ended this long after it was asked to stop is killed [s]
STOP_GRACE = KILL_AFTER + 10.0
_POLL = 0.1


#: the longest path a Unix socket can have (``sun_path``, 108 bytes with its NUL)
_SOCKET_PATH_MAX = 107
#: what multiprocessing adds to the temp dir for the forkserver's socket: ``/pymp-XXXXXXXX/listener-XXXXXXXX``
_SOCKET_SUFFIX = len("/pymp-xxxxxxxx/listener-xxxxxxxx")
#: what the folder this process owns around it adds: ``/cosim_pool_<pid>_XXXXXXXX``
_OWNED_SUFFIX = len("/cosim_pool_4194304_xxxxxxxx")


#: what every forkserver imports: this module (the cases' body) and the writers
POOL_IMPORTS = ("cosim.processes.local_pool", *WRITING_IMPORTS)


def forkserver_preload(jobs: Sequence[CaseJob], workers: int) -> list[str]:
    """What the forkserver imports before it forks its first case, so that each case inherits it.

    The pool and the writers always; fmpy where a case co-simulates (0.06 s, too little to weigh).  Matplotlib's
    pyplot and scipy's integrators only where more cases need them than there are workers: the forkserver's
    imports delay every case's start, while the cases' own imports run side by side on the workers, so they pay
    only once a worker runs two such cases or more (a 2-case study on 2 workers came out 1.13x slower with pyplot
    preloaded; 3 cases on 2 workers 0.89x the wall time, 8 cases 0.82x).  A case that writes its files with figures
    is counted as drawing (``CaseJob.draws``): it does unless its system lacks the built-in figures' columns.  The
    forkserver is started once per process: the first study's needs decide for the later ones."""
    solved = sum(job.options.monolithic for job in jobs)
    modules = list(POOL_IMPORTS)
    if solved < len(jobs):
        modules += STEPPING_IMPORTS
    if sum(job.draws for job in jobs) > workers:
        modules += DRAWING_IMPORTS
    if solved > workers:
        modules += SOLVING_IMPORTS
    return modules


def _context(preload: list[str]) -> multiprocessing.context.BaseContext:
    """The forkserver context, its server started (``_start_forkserver``) importing ``preload`` if none runs."""
    _start_forkserver(preload)
    return multiprocessing.get_context("forkserver")


def _start_forkserver(preload: list[str]) -> None:
    """Start this process's forkserver importing ``preload``; one that runs already stays as it is, and
    multiprocessing restarts one that has died with the last ``preload`` given.

    multiprocessing puts its socket under the temp dir, and a ``TMPDIR`` deeper than a Unix socket's path allows
    fails with "AF_UNIX path too long" (Python 3.11): the socket's folder then goes under ``/tmp`` (removed at exit
    as it would be under ``TMPDIR``)."""
    from multiprocessing import forkserver

    multiprocessing.get_context("forkserver").set_forkserver_preload(preload)
    saved = tempfile.tempdir
    if len(tempfile.gettempdir()) + _SOCKET_SUFFIX + _OWNED_SUFFIX > _SOCKET_PATH_MAX:
        tempfile.tempdir = "/tmp"
    try:
        _owned_temp_dir()
        forkserver.ensure_running()
    except OSError as exc:
        raise CosimError(f"cannot start the local worker processes' forkserver in {tempfile.gettempdir()}: "
                         f"{exc.strerror or exc}") from None
    finally:
        tempfile.tempdir = saved


def _owned_temp_dir() -> None:
    """multiprocessing's temp folder (``pymp-*``, the forkserver's socket) inside a folder this process owns
    (``owned_scratch``), made once per process: multiprocessing removes its own at exit, and the owned folder is
    removed after it; a command killed by SIGKILL leaves both, and the next study removes them."""
    from multiprocessing import process, util

    if process.current_process()._config.get("tempdir") is not None:
        return
    folder = owned_folder("cosim_pool_")
    saved = tempfile.tempdir
    tempfile.tempdir = str(folder)
    try:
        util.get_temp_dir()
    finally:
        tempfile.tempdir = saved
    util.Finalize(None, release, args=(folder,), exitpriority=-101)     # after multiprocessing's own (-100)


def case_process(job: CaseJob, conn: multiprocessing.connection.Connection) -> None:
    """The body of one case's process (a Dask backend can start it the same way): run the job, send
    ``("started",)``, ``("progress", t)`` and last ``("outcome", RunResult)`` through ``conn``.

    It dies with the process that made it (the forkserver, which ends with the command)."""
    with StopSignals() as stops:               # first: a stop passed on at once is noted, not a KeyboardInterrupt
        os.setpgid(0, 0)
        die_with(os.getppid())
        conn.send(("started",))
        sent = [0.0]

        def on_time(t: float) -> None:
            now = time.monotonic()
            if now - sent[0] >= PROGRESS_EVERY:
                sent[0] = now
                conn.send(("progress", t))

        try:
            outcome = run_case(job, stops, on_time)
        except BaseException as exc:           # a bug of ours: the case is partial, the study goes on
            traceback.print_exc()
            outcome = failed(job, f"the case's process failed: {type(exc).__name__}: {exc}")
        conn.send(("outcome", outcome))
        conn.close()


@dataclass
class _Running:
    job: CaseJob
    process: multiprocessing.process.BaseProcess
    conn: multiprocessing.connection.Connection
    outcome: RunResult | None = None
    stop_sent: float | None = None


class LocalPool:
    """``workers`` case processes at once on this machine."""

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def describe(self) -> str:
        return f"{self.workers} local worker process{'es' if self.workers != 1 else ''}"

    def run(self, jobs: Sequence[CaseJob], stops: StopSignals, report: Report) -> Iterator[RunResult]:
        context = _context(forkserver_preload(jobs, self.workers))
        waiting = deque(jobs)
        running: dict[int, _Running] = {}              # by the process's sentinel
        try:
            while waiting or running:
                while waiting and len(running) < self.workers and stops.received is None:
                    case = self._start(context, waiting.popleft())
                    running[case.process.sentinel] = case
                if stops.received is not None:
                    self._stop(running.values(), stops.received)
                if not running:
                    break
                ready = multiprocessing.connection.wait([*running, *(c.conn for c in running.values())], _POLL)
                for case in list(running.values()):
                    if case.conn in ready:
                        self._receive(case, report)
                    if case.process.sentinel in ready:
                        self._receive(case, report)            # the outcome may still be in the pipe
                        yield self._ended(case, stops)
                        del running[case.process.sentinel]
        finally:
            for case in running.values():                      # the caller left early (an exception)
                self._kill(case)

    @staticmethod
    def _start(context, job: CaseJob) -> _Running:
        ours, theirs = context.Pipe(duplex=False)
        process = context.Process(target=case_process, args=(job, theirs), name=f"cosim case {job.key}")
        process.start()
        theirs.close()
        return _Running(job, process, ours)

    @staticmethod
    def _receive(case: _Running, report: Report) -> None:
        try:
            while case.conn.poll():
                message = case.conn.recv()
                if message[0] == "started":
                    report(CaseEvent("started", case.job.key))
                elif message[0] == "progress":
                    report(CaseEvent("progress", case.job.key, time=message[1]))
                else:
                    case.outcome = message[1]
        except (EOFError, OSError):
            pass

    def _stop(self, running, signum: int) -> None:
        now = time.monotonic()
        for case in running:
            if case.stop_sent is None:
                case.stop_sent = now
                try:
                    os.kill(case.process.pid, signum)
                except ProcessLookupError:
                    pass
            elif now - case.stop_sent > STOP_GRACE:
                self._kill(case)

    @staticmethod
    def _kill(case: _Running) -> None:
        try:
            os.killpg(case.process.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        case.process.join()

    @staticmethod
    def _ended(case: _Running, stops: StopSignals) -> RunResult:
        case.process.join()
        case.conn.close()
        if case.outcome is not None:
            return case.outcome
        if stops.received is not None:
            return not_run(case.job, f"{stops.reason} before the case started")
        return ended_without_outcome(case.job, case.process.exitcode)


def ended_without_outcome(job: CaseJob, code: int | None) -> RunResult:
    """A case whose process ended (``code``: its exit code, or minus the signal that killed it, as both
    multiprocessing and subprocess give it) before it sent an outcome: partial, naming how it ended."""
    how = (f"was killed by {signal.Signals(-code).name}" if code is not None and code < 0
           else f"ended with exit code {code}")
    return failed(job, f"the case's process {how} before it reported an outcome")
