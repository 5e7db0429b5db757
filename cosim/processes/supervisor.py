"""The parent side of a supervised run: fork the worker, watch it, and say how it ended.

The worker (``supervised_worker.py``) is forked after the scenario is loaded and before
any FMU is, so a crash, an ``os._exit`` or a hang inside an FMU ends the
worker and never this process.  While it runs, the supervisor waits on the
worker's pidfd and looks at the shared heartbeat every ``POLL`` seconds:

- a call that has not returned after ``step_timeout`` seconds: the worker is
  killed and the run is partial, naming the instance, the call and the time;
- SIGINT, SIGTERM or SIGHUP (``StopSignals``): passed on as a request to stop
  at the next step boundary; a worker that has not stopped ``KILL_AFTER``
  seconds later is killed.  A supervisor that dies takes its worker with it
  (``PR_SET_PDEATHSIG``): no orphan goes on holding the folder's lock.

Whatever the end, the rows recorded so far are read back from the worker's
block file: a dead worker's run is partial with the reason, for example
``instance faulty crashed (SIGSEGV) in fmi2DoStep at t = 0.05 s``.
"""
from __future__ import annotations

import os
import select
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from cosim.errors import CosimError, RunCrashed, RunInterrupted
from cosim.master.block_recorder import RecordedBlock
from cosim.master.fmi.heartbeat import CallSite, Heartbeat
from cosim.master.series import as_series
from cosim.master.texts import read_texts
from cosim.processes.owned_scratch import owned_folder, release
from cosim.processes.stop_signals import StopSignals
from cosim.processes.supervised_worker import STOP_REQUEST, WorkerFiles, read_message, run_worker
from cosim.runs.cosimulation import described_columns, run_details, with_recorded_rows
from cosim.runs.run_result import PARTIAL, RunResult
from cosim.scenario.settings import Scenario

POLL = 0.1
BLOCK_NAME = ".timeseries.block"
#: the worker's String values, in the order of their codes in the block (read back, then removed)
TEXTS_NAME = ".timeseries.texts"
KILL_AFTER = 5.0


@dataclass
class _Ending:
    """How the worker process ended."""

    status: int                  # as os.waitpid gives it
    wall_time: float
    killed: str | None           # why the supervisor killed it, if it did
    site: CallSite | None        # the newest FMI call


def run_supervised(scenario: Scenario, fmu_dir: Path | None, workdir: Path, stops: StopSignals,
                   step_timeout: float = 60.0, log_calls: bool = False,
                   on_time: Callable[[float], None] | None = None,
                   meanwhile: Callable[[], None] | None = None) -> RunResult:
    """Co-simulate ``scenario`` in a worker process, in ``workdir``: its fmu.log stays there, and so does the
    block of rows (``BLOCK_NAME``) that the result reads until the caller has written the files and removes it.
    ``on_time(t)`` is called every ``POLL`` seconds with the start time of the worker's newest step (progress).

    ``meanwhile``: work for this process, idle while the worker runs, done in a thread started at the worker's
    first fmi2DoStep (so that it does not compete with the FMUs' set-up) and joined when the worker has ended
    (``cosim run`` imports what writing its files needs).

    Set-up errors raise as in-process; a worker that dies or hangs gives a partial result
    (``RunCrashed``), or raises it when nothing was recorded.
    """
    # the FMUs are extracted under the temp dir: pythonfmu crashes (SIGSEGV in fmi2Instantiate) on resource
    # paths such as a sweep case's folder, "name[key=value]"; a folder of a supervisor killed before it removed
    # it is removed by the next (``owned_scratch``)
    scratch = owned_folder("cosim_worker_")
    files = WorkerFiles(workdir / BLOCK_NAME, workdir / ".outcome.pickle", workdir / "fmu.log", scratch,
                        workdir / TEXTS_NAME, log_calls)
    heartbeat = Heartbeat.shared()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:
            run_worker(scenario, fmu_dir, files, heartbeat, parent)
        _own_group(pid)
        helper = threading.Thread(target=meanwhile, daemon=True) if meanwhile is not None else None
        ending = _watch(pid, heartbeat, stops, step_timeout, on_time, helper)
        if helper is not None:
            if helper.ident is None:
                helper.start()               # the worker ended before a step was seen
            helper.join()
        return _result(scenario, fmu_dir, ending, files, stops)
    except BaseException:
        files.block.unlink(missing_ok=True)
        raise
    finally:
        release(files.scratch)
        for leftover in (files.outcome, files.outcome.with_name(files.outcome.name + ".tmp"), files.texts):
            leftover.unlink(missing_ok=True)


def _watch(pid: int, heartbeat: Heartbeat, stops: StopSignals, step_timeout: float,
           on_time: Callable[[float], None] | None = None, helper: threading.Thread | None = None) -> _Ending:
    """Wait for the worker: pass stop requests on, kill it when it hangs, tell ``on_time`` the simulated time;
    ``helper`` is started when the worker steps."""
    started = time.monotonic()
    pidfd = os.pidfd_open(pid)
    try:
        beat, changed, requested, killed = (heartbeat.call, heartbeat.time), time.monotonic(), False, None
        while not select.select([pidfd], [], [], POLL)[0]:
            now = time.monotonic()
            if on_time is not None:
                on_time(float(heartbeat.time))
            if stops.received is not None and not requested:
                heartbeat.stop = stops.received         # the worker reads why, then stops at a step boundary
                os.kill(pid, STOP_REQUEST)
                requested = True
            if killed is None and stops.at is not None and now - stops.at > KILL_AFTER:
                killed = f"did not stop within {KILL_AFTER:g} s and was killed"
                _kill(pid)
            if (heartbeat.call, heartbeat.time) != beat:
                beat, changed = (heartbeat.call, heartbeat.time), now
                if helper is not None and helper.ident is None and _stepping(heartbeat):
                    helper.start()
            elif killed is None and step_timeout > 0 and heartbeat.call > 0 and now - changed > step_timeout:
                killed = f"did not return within {step_timeout:g} s (step_timeout)"
                _kill(pid)
    finally:
        os.close(pidfd)
    _, status = os.waitpid(pid, 0)
    return _Ending(status, time.monotonic() - started, killed, heartbeat.where())


def _stepping(heartbeat: Heartbeat) -> bool:
    """Whether the worker has begun to step: only fmi2DoStep sets the heartbeat's time (0 before)."""
    return heartbeat.time != 0.0 or (heartbeat.call > 0 and heartbeat.where().function == "fmi2DoStep")


def _own_group(pid: int) -> None:
    """The worker leads a process group of its own (it sets it too: whichever runs first), so that a
    terminal's Ctrl-C reaches the supervisor only and ``_kill`` never misses the worker."""
    try:
        os.setpgid(pid, pid)
    except (PermissionError, ProcessLookupError):       # the worker already set it, or is already gone
        pass


def _kill(pid: int) -> None:
    try:
        os.killpg(pid, signal.SIGKILL)      # the worker leads its own group: an FMU's children go too
    except ProcessLookupError:
        pass


def _result(scenario: Scenario, fmu_dir: Path | None, ending: _Ending, files: WorkerFiles,
            stops: StopSignals) -> RunResult:
    message = read_message(files.outcome) if os.WIFEXITED(ending.status) else None
    if message is not None and "raised" in message:
        raise message["raised"]
    rows = RecordedBlock(files.block) if files.block.exists() else None
    texts = read_texts(files.texts)
    if message is not None and "result" in message:
        result: RunResult = message["result"]
        if isinstance(result.error, RunInterrupted):          # the worker stopped for the signal noted here
            result.error.exit_code = stops.exit_code
        return _kept(result, rows, stops, texts)
    reason = _death(ending, message)
    error: CosimError = (RunInterrupted(f"{stops.reason}; {reason}", stops.exit_code)
                         if stops.received is not None else RunCrashed(reason))
    stepped = ending.site is not None and ending.site.time > 0          # a step at t > 0 began: one ended
    units, text_columns = described_columns(scenario, fmu_dir, rows.columns if rows is not None else ())
    result = RunResult(scenario, PARTIAL, str(error), ending.wall_time, error,
                       details={**run_details(scenario), "fmi_calls": {}}, units=units, text_columns=text_columns,
                       ticks=int(stepped))
    return _kept(result, rows, stops, texts)


def _kept(result: RunResult, block: RecordedBlock | None, stops: StopSignals, texts: list[str]) -> RunResult:
    """The result with its rows; an error instead when nothing is worth writing (no row, or interrupted before a
    step)."""
    rows = 0 if block is None else block.rows
    if isinstance(result.error, RunInterrupted) and (rows == 0 or result.ticks == 0):
        raise RunInterrupted(f"{stops.reason} before the first step: nothing was written", stops.exit_code)
    if result.error is not None and rows == 0:
        error = RunCrashed(f"{result.error}; nothing was written")
        error.exit_code = result.error.exit_code
        raise error
    return with_recorded_rows(result, block, texts)


def _death(ending: _Ending, message: dict | None) -> str:
    """Why the worker ended without an outcome, naming the call it was in."""
    status = ending.status
    if ending.killed is not None:
        what = ending.killed
    elif os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL:
        what = "was killed (SIGKILL, not by cosim: out of memory?)"
    elif os.WIFSIGNALED(status):
        what = f"crashed ({signal.Signals(os.WTERMSIG(status)).name})"
    elif message is not None and "failed" in message:
        what = f"was running when the worker failed ({message['failed']})"
    else:
        what = f"ended the worker process (exit code {os.WEXITSTATUS(status)})"
    if ending.site is None:
        return f"the worker {what} before any FMU call"
    return ending.site.describe(what)


def simulate_or_stop(scenario: Scenario, fmu_dir: Path | None) -> RunResult:
    """One case of a study (compare, report, the stable-step search), supervised like ``cosim run``: a crashing
    or hung FMU makes the case partial; an interruption by the user stops the whole study instead."""
    with StopSignals() as stops, tempfile.TemporaryDirectory(prefix="cosim_case_") as workdir:
        result = run_supervised(scenario, fmu_dir, Path(workdir), stops, scenario.step_timeout)
        result.series = as_series(result.results)       # the rows in memory, before their folder goes
    if isinstance(result.error, RunInterrupted):
        raise result.error
    return result
