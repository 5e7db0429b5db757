"""A Dask worker's case server: one single-threaded process per worker that forks each case, already imported.

A Dask worker runs its tasks in threads of a daemonic process: multiprocessing
refuses it children, and forking a threaded process can deadlock the child.
A fresh interpreter per case would cost about a second of imports each.  So
the first task on a worker starts this module once (``CaseServer``, kept for
the worker's life): ``python -m cosim.processes.case_server FD`` imports cosim,
numpy, pandas, fmpy and pyplot, then forks a child per case, which is safe because
the server starts no thread (as the local pool's forkserver; the only threads in
it, OpenBLAS's and pyarrow's allocator's, are made safe to fork by those
libraries).  The child
runs ``local_pool.case_process``: the same supervision, the same messages.

Protocol.  ``FD`` is the server's end of a control socket (``SOCK_SEQPACKET``):
for each case the task makes a socket pair and passes one end over it
(``SCM_RIGHTS``), so any number of task threads can talk to one server and no
socket file is needed.  On a case's socket the task sends ``(job, folder)``;
the server forks the child there (in ``folder``), which sends ``("started",)``,
``("progress", t)`` and ``("outcome", RunResult)`` on the same socket; once
the child has ended, the server sends ``("exited", code)`` (its exit code, or
minus the signal that killed it) and closes it.  The task may send
``("signal", signum)``: the server passes it to the child (``SIGKILL``: to the
child's process group, its supervised worker included).  A task that closes its
end kills its case.  The server ends when its worker does (the control socket
closes), and its cases with it (``PR_SET_PDEATHSIG`` in ``case_process``).
"""
from __future__ import annotations

import multiprocessing.connection
import os
import selectors
import signal
import socket
import subprocess
import sys
import threading
import traceback
from dataclasses import dataclass

from cosim.processes.case_job import DRAWING_IMPORTS, STEPPING_IMPORTS, WRITING_IMPORTS
from cosim.processes.local_pool import case_process

#: what each case's supervised worker would otherwise import itself (cosim and numpy come with ``local_pool``),
#: and what writing its files and drawing its figures import; imported once, before the server forks anything.
#: Unlike the local pool's one forkserver for all workers, each worker has its own server, so the servers import
#: side by side, as the cases would: pyplot costs a worker's first case that draws its figures nothing (it would
#: import it at its end) and saves each later one 0.35 s; a worker whose cases draw none (``cosim compare``'s)
#: pays it once.
#: Not scipy's integrators (0.5 s), which only monolithic cases use.
PRELOAD = (*STEPPING_IMPORTS, *WRITING_IMPORTS, *DRAWING_IMPORTS)
#: how often the server reaps the cases that ended [s]
POLL = 0.05


class CaseServer:
    """The handle a Dask worker keeps: the server process and the control socket; ``open`` gives one case's socket."""

    def __init__(self) -> None:
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        with theirs:
            self.process = subprocess.Popen([sys.executable, "-m", "cosim.processes.case_server", str(theirs.fileno())],
                                            stdin=subprocess.DEVNULL, pass_fds=(theirs.fileno(),))
        self._control = ours
        self._lock = threading.Lock()

    @property
    def alive(self) -> bool:
        return self.process.poll() is None

    def open(self) -> multiprocessing.connection.Connection:
        """A connection to a new case of the server (send it ``(job, folder)``); OSError if the server is gone."""
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        with theirs, self._lock:
            socket.send_fds(self._control, [b"c"], [theirs.fileno()])
        return multiprocessing.connection.Connection(ours.detach())


@dataclass
class _Case:
    conn: multiprocessing.connection.Connection
    pid: int | None = None


def serve(control: socket.socket) -> None:
    """Fork a case for each request until the control socket closes (the worker ended)."""
    selector = selectors.DefaultSelector()
    selector.register(control, selectors.EVENT_READ)
    cases: dict[int, _Case] = {}                   # by the fd of the case's socket
    while True:
        for key, _ in selector.select(POLL):
            if key.fileobj is control:
                _, fds, _, _ = socket.recv_fds(control, 1, 1)
                if not fds:                          # the worker is gone: so are its cases (PR_SET_PDEATHSIG)
                    return
                conn = multiprocessing.connection.Connection(fds[0])
                cases[conn.fileno()] = _Case(conn)
                selector.register(conn.fileno(), selectors.EVENT_READ)
            else:
                case = cases[key.fd]
                try:
                    message = case.conn.recv()
                except (EOFError, OSError):          # the task is gone: so is its case
                    selector.unregister(key.fd)
                    if case.pid is not None:
                        _signal(case.pid, signal.SIGKILL)
                    else:
                        del cases[key.fd]
                        case.conn.close()
                    continue
                if case.pid is None:
                    case.pid = _fork(message, case.conn, control, selector, cases)
                else:
                    _signal(case.pid, message[1])
        _reap(cases, selector)


def _fork(request, conn, control, selector, cases) -> int:
    """Fork the child that runs the case ``request`` (``(job, folder)``) and reports on ``conn``; its pid."""
    job, folder = request
    pid = os.fork()
    if pid:
        return pid
    code = 1
    try:                                             # the child: nothing of the server's but its own socket
        selector.close()
        control.close()
        for other in cases.values():
            if other.conn is not conn:
                other.conn.close()
        os.chdir(folder)
        case_process(job, conn)
        code = 0
    except BaseException:
        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _signal(pid: int, signum: int) -> None:
    try:
        if signum == signal.SIGKILL:
            try:
                os.killpg(pid, signum)               # it leads its own group: its supervised worker goes too
            except (ProcessLookupError, PermissionError):  # not yet its own group's leader
                os.kill(pid, signum)
        else:
            os.kill(pid, signum)
    except ProcessLookupError:
        pass


def _reap(cases: dict[int, _Case], selector: selectors.BaseSelector) -> None:
    """Each case whose child ended: ``("exited", code)`` to its task, its socket closed."""
    for fd, case in list(cases.items()):
        if case.pid is None:
            continue
        pid, status = os.waitpid(case.pid, os.WNOHANG)
        if pid == 0:
            continue
        try:
            case.conn.send(("exited", os.waitstatus_to_exitcode(status)))
        except OSError:                              # the task is gone
            pass
        if fd in selector.get_map():
            selector.unregister(fd)
        case.conn.close()
        del cases[fd]


def main(argv: list[str]) -> None:
    import importlib

    signal.signal(signal.SIGINT, signal.SIG_IGN)     # a terminal's Ctrl-C is the worker's to handle; it ends us
    for module in PRELOAD:
        importlib.import_module(module)
    serve(socket.socket(fileno=int(argv[0])))


if __name__ == "__main__":
    main(sys.argv[1:])
