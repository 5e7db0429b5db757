"""The child side of a supervised run: the co-simulation in a forked process.

``supervisor.py`` forks it after the scenario is loaded and before any FMU
is, so nothing is imported twice.  The worker leaves the terminal's process
group and ignores SIGINT, SIGTERM and SIGHUP: a KeyboardInterrupt raised
inside a Python FMU's ``do_step`` would escape pythonfmu's guard and become
fmi2Fatal.  The supervisor asks it to stop with SIGUSR1 (the reason's signal
in the heartbeat), which it does at the next step boundary; it dies with
its supervisor.

It records into a ``BlockRecorder`` (every row survives the worker), announces
every FMI call in the shared ``Heartbeat``, extracts the FMUs under a
temporary folder that the supervisor removes, and ends by writing its
result (``RunResult``, without its rows) to a file and leaving with ``os._exit``.
"""
from __future__ import annotations

import dataclasses
import os
import pickle
import signal
import sys
import tempfile
import traceback
from pathlib import Path
from typing import NoReturn

from cosim.errors import CosimError
from cosim.master.block_recorder import BlockRecorder
from cosim.master.fmi.fmu_loader import FmuLoader
from cosim.master.fmi.fmu_log import FmuLog
from cosim.master.fmi.heartbeat import Heartbeat
from cosim.master.texts import TextTable
from cosim.processes.stop_signals import EXIT_CODES, REASONS
from cosim.runs.cosimulation import cosimulate, expected_rows
from cosim.runs.stop_requests import StopRequests
from cosim.scenario.settings import Scenario

#: the supervisor asks for a stop with this signal, the reason's signal in ``Heartbeat.stop``
STOP_REQUEST = signal.SIGUSR1
_PR_SET_PDEATHSIG = 1


@dataclasses.dataclass(frozen=True)
class WorkerFiles:
    """Where a worker writes: its rows, its outcome, the FMUs' messages, the folder it extracts the FMUs into, and
    its String values (``texts.TextTable``'s file: the block holds their codes)."""

    block: Path
    outcome: Path
    fmu_log: Path
    scratch: Path
    texts: Path
    #: fmu.log records every FMI call too (``--fmi-log``)
    log_calls: bool = False


def run_worker(scenario: Scenario, fmu_dir: Path | None, files: WorkerFiles, heartbeat: Heartbeat,
               parent: int) -> NoReturn:
    """Run the co-simulation and leave the process; never returns.  ``parent``: the supervisor's pid."""
    code = 0
    try:
        for signum in EXIT_CODES:
            signal.signal(signum, signal.SIG_IGN)
        die_with(parent)
        os.setpgid(0, 0)
        stop = StopRequests()
        signal.signal(STOP_REQUEST, lambda _signum, _frame: stop.request(REASONS.get(heartbeat.stop, "stopped")))
        tempfile.tempdir = str(files.scratch)
        recorder = BlockRecorder(files.block, expected_rows(scenario))
        fmu_log = FmuLog(files.fmu_log, heartbeat, files.log_calls)
        try:
            loader = FmuLoader(heartbeat, fmu_log, scenario.limits.fmu_unpacked_bytes)
            message = {"result": cosimulate(scenario, fmu_dir, recorder, loader, stop, TextTable(files.texts))}
        except CosimError as exc:
            message = {"raised": exc.detached()}
        fmu_log.close()
        _write(files.outcome, message)
    except BaseException as exc:           # a bug of ours: the supervisor reports it, with the rows so far
        traceback.print_exc()
        code = 1
        _write(files.outcome, {"failed": f"{type(exc).__name__}: {exc}"})
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def die_with(parent: int) -> None:
    """SIGKILL when the supervisor dies (it holds the folder's lock: an orphan would keep it locked)."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:              # it died before the request was made
        os._exit(1)


def _write(path: Path, message: dict) -> None:
    partial = path.with_name(path.name + ".tmp")
    partial.write_bytes(pickle.dumps(message))
    os.replace(partial, path)


def read_message(path: Path) -> dict | None:
    """What the worker wrote at its end, or None if it died before."""
    try:
        return pickle.loads(path.read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError):
        return None
