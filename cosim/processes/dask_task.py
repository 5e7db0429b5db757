"""The worker side of the Dask backend: one case per task, in a child process, in a folder of the worker's own.

A task gets the ``CaseJob`` by value and the bytes of its FMUs (Dask moves
them to the worker once, as data keyed by their SHA-256); it reads nothing
of the machine that submitted it.  Each FMU is cached in the worker's local
directory under its SHA-256 (checked once, when it is cached), and the case
reads hard links to the cached files from a folder of its own
(``CaseJob.relocated``).  A case that writes files writes them into that
folder too; the task sends their bytes back with the outcome.

The case runs in a child process forked by the worker's case server
(``case_server``: one single-threaded process per worker, started once with
everything imported), supervised exactly as in the local pool: a Dask worker
runs tasks in threads of a daemonic process, which can neither start
multiprocessing children nor fork safely.  The task relays the child's
"started" and "progress" messages as Dask events under the study's topic, and
watches the study's stop variable: once it holds a signal number, the child
gets that signal and stops at its next step boundary.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import signal
import tempfile
import threading
import time
from pathlib import Path

from cosim.errors import CosimError
from cosim.processes.case_job import CaseJob, failed, not_run
from cosim.processes.case_server import CaseServer
from cosim.processes.local_pool import STOP_GRACE, ended_without_outcome
from cosim.processes.stop_signals import REASONS
from cosim.runs.run_result import RunResult

#: the folder of the worker's local directory that holds the FMUs it was sent, each named by its SHA-256
CACHE = "cosim-fmus"
#: how often the task looks at the child's pipe and at the stop variable [s]
POLL = 0.1
#: the stop variable is read at most this often (each read asks the scheduler) [s]
STOP_EVERY = 0.25
_server: CaseServer | None = None
_server_lock = threading.Lock()


def run_task(job: CaseJob, fmus: dict[str, bytes], stop: str, topic: str) -> tuple[RunResult, dict[str, bytes]]:
    """Run ``job`` on this Dask worker: its result, and the bytes of the files it wrote (by their path relative to
    its folder) when the job has an ``out_dir``.  ``fmus``: each FMU's bytes by SHA-256; ``stop``: the name of the
    study's stop variable (0, or the signal to stop with); ``topic``: where the events go."""
    from distributed import Variable, get_worker

    worker = get_worker()
    stop_variable = Variable(stop)
    signum = _stop_signal(stop_variable)
    if signum:
        return _not_run(job, signum), {}
    cache = Path(worker.local_directory) / CACHE
    with tempfile.TemporaryDirectory(prefix="cosim_case_", dir=worker.local_directory) as folder:
        here = Path(folder)
        local = _relocated(job, here, {sha: cached(cache, sha, data) for sha, data in fmus.items()})
        outcome = _supervise(local, here, lambda *message: worker.log_event(topic, [job.key, *message]),
                             stop_variable)
        if local.out_dir is None:
            return outcome, {}
        files = {path.relative_to(local.out_dir).as_posix(): path.read_bytes() for path in outcome.files}
        return outcome, files


def leave_terminal_group() -> None:
    """Run on each worker of a LocalCluster: a process group of its own, so that a terminal's Ctrl-C reaches the
    command only, which stops the cases at a step boundary, and not the workers, which would die with their cases."""
    os.setpgid(0, 0)


def cached(cache: Path, sha256: str, data: bytes) -> Path:
    """The file of the cache that holds ``data``, whose SHA-256 is ``sha256``: written (atomically) the first time."""
    path = cache / sha256
    if not path.exists():
        if hashlib.sha256(data).hexdigest() != sha256:
            raise CosimError(f"the FMU sent as {sha256} has the SHA-256 {hashlib.sha256(data).hexdigest()}")
        cache.mkdir(exist_ok=True)
        partial = path.with_name(f"{sha256}.{os.getpid()}.tmp")
        partial.write_bytes(data)
        os.replace(partial, path)
    return path


def _relocated(job: CaseJob, folder: Path, files: dict[str, Path]) -> CaseJob:
    """The job as it runs here: its FMUs hard-linked from the cache into ``folder/fmus`` under their own file
    names, its files written into ``folder/out``."""
    out = None
    if job.out_dir is not None:
        out = folder / "out"
        out.mkdir()
    if not job.fmus:
        return dataclasses.replace(job, out_dir=out)
    fmu_folder = folder / "fmus"
    fmu_folder.mkdir()
    for identity in job.fmus:
        target = fmu_folder / Path(identity["path"]).name
        if not target.exists():
            os.link(files[identity["sha256"]], target)
    return dataclasses.replace(job.relocated(fmu_folder), out_dir=out)


def case_server() -> CaseServer:
    """This worker's case server, started if it has none (or it died)."""
    global _server
    with _server_lock:
        if _server is None or not _server.alive:
            _server = CaseServer()
        return _server


def start_case_server() -> int:
    """Run on each worker by the backend ahead of the first case (``Client.run``), so that the server's imports
    overlap the cluster's start-up: the server's pid."""
    return case_server().process.pid


def _supervise(job: CaseJob, folder: Path, send, stop_variable) -> RunResult:
    """Run the job as a case of the worker's case server in ``folder``: relay its messages, pass a stop on, take
    its outcome."""
    try:
        conn = case_server().open()
        conn.send((job, str(folder)))
    except OSError as exc:                          # the server died just now
        return failed(job, f"the worker's case server is gone: {exc}")
    outcome, code, started, stopped_at, asked, signum = None, None, False, None, 0.0, 0
    try:
        while True:
            if conn.poll(POLL):
                try:
                    message = conn.recv()
                except (EOFError, OSError):          # the child has ended (and ``code`` says how), or the server
                    break
                if message[0] == "outcome":
                    outcome = message[1]
                elif message[0] == "exited":
                    code = message[1]
                else:
                    started = started or message[0] == "started"
                    send(*message)
            now = time.monotonic()
            if stopped_at is None and now - asked >= STOP_EVERY:
                asked = now
                signum = _stop_signal(stop_variable)
                if signum:
                    stopped_at = now
                    # once started it notes the signal and stops at the next step boundary; before, it is killed
                    _send(conn, ("signal", signum if started else signal.SIGKILL))
            elif stopped_at is not None and now - stopped_at > STOP_GRACE:
                _send(conn, ("signal", signal.SIGKILL))
    finally:
        conn.close()                                # a case still running is killed by the server
    if outcome is not None:
        return outcome
    if stopped_at is not None:
        return _not_run(job, signum)
    if code is None:
        return failed(job, "the worker's case server ended before the case reported an outcome")
    return ended_without_outcome(job, code)


def _send(conn, message: tuple) -> None:
    try:
        conn.send(message)
    except OSError:                                 # the case has ended: its outcome or exit code is on the way
        pass


def _stop_signal(variable) -> int:
    """The signal the study's stop variable holds (0: go on); SIGTERM when it is gone (its study ended)."""
    try:
        return int(variable.get(timeout=STOP_EVERY * 20))
    except TimeoutError:
        return signal.SIGTERM


def _not_run(job: CaseJob, signum: int) -> RunResult:
    return not_run(job, f"{REASONS.get(signum, 'stopped')} before the case started")

