"""`python -m cosim ARGS` as a process of its own, without paying each time for the interpreter and the imports.

A short `cosim run` costs about 1.8 s of CPU on the 2-core machine, two thirds of it starting: the interpreter,
then numpy, fmpy, pandas, pyarrow and matplotlib.  The tests of what a command does (its exit code, its
messages, the files it leaves, how it ends on a signal or a crash) start many, so they start them from a
*zygote*: a process that imported all that once and forks a copy per command, as the product's own forkserver
does for a study's cases.  Each copy is still a command of its own: its own stdin, stdout and stderr (pipes,
as ``subprocess.run(capture_output=True)`` gives), environment, working folder and process, which runs
``cosim/__main__.py`` as ``python -m cosim`` does (``runpy``: its early signal handlers, then ``program``),
so it can be signalled, killed and watched in ``/proc`` as a subprocess can.  What it skips is only the start,
so the tests of the start itself (what is imported before the first step, signals during the imports) run
``python -m cosim``.

The zygote is started by the first command of a test process and ends with it (its stdin is a pipe from the
test process; at EOF it leaves).  One command at a time per connection: the zygote sends the command's pid,
then its exit code (``Popen.returncode``'s convention: minus the signal that killed it) when it ends.
"""
from __future__ import annotations

import json
import os
import select
import selectors
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: what the zygote imports before it forks: what `cosim run` imports to run, to write and to draw
PRELOAD = "import cosim.__main__ as _; import cosim.cli; from cosim.processes.case_job import WRITING_IMPORTS; " \
          "import importlib; [importlib.import_module(m) for m in WRITING_IMPORTS]; " \
          "from cosim.xy.plots import pyplot; pyplot()"

_SERVER = r'''
import json, os, resource, runpy, selectors, shutil, signal, socket, sys, tempfile, traceback
{preload}
signal.signal(signal.SIGINT, signal.default_int_handler)        # as a fresh interpreter has them
signal.signal(signal.SIGTERM, signal.SIG_DFL)
signal.signal(signal.SIGHUP, signal.SIG_DFL)
for name in [m for m in sys.modules if m == "cosim.__main__"]:
    del sys.modules[name]                                           # each command runs it afresh, as __main__
listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
listener.bind(sys.argv[1])
listener.listen(16)
print("ready", flush=True)
waiting = {{}}                                                        # pid -> the connection to tell its end
events = selectors.DefaultSelector()
events.register(listener, selectors.EVENT_READ, "listener")
events.register(sys.stdin, selectors.EVENT_READ, "stdin")


def run_command(connection, request, fds):
    """In the forked child: become the command (``python -m cosim ARGS``); never returns."""
    try:
        for other in (listener, connection, *waiting.values()):     # no command holds another's status
            other.close()
        events.close()
        for target, fd in zip((0, 1, 2), fds):
            os.dup2(fd, target)
            os.close(fd)
        os.environ.clear()
        os.environ.update(request["env"])
        tempfile.tempdir = None                                     # TMPDIR as the command's environment says
        os.chdir(request["cwd"])
        sys.path[0] = request["cwd"]                                # as ``-m`` puts the folder it starts in
        for limit, value in request["limits"].items():               # as a ``preexec_fn`` would set them
            resource.setrlimit(getattr(resource, limit), (value, value))
        sys.argv = ["-m", *request["args"]]
        runpy.run_module("cosim", run_name="__main__", alter_sys=True)  # ``program`` leaves by os._exit
    except BaseException:
        traceback.print_exc()                                       # what `python -m cosim` would print
    finally:
        os._exit(1)


def tell(connection, line):
    """Send a line to a test; a test that has gone (a failed assertion, a timeout) is no error here."""
    try:
        connection.sendall(line)
    except OSError:
        pass


def serve():
    while True:
        for key, _ in events.select(timeout=0.005):
            if key.data == "stdin" and not sys.stdin.buffer.read1(1):   # the test process has ended
                return
            if key.data == "listener":
                connection, _ = listener.accept()
                try:
                    message, fds, _, _ = socket.recv_fds(connection, 1 << 20, 3)
                    request = json.loads(message)
                except (OSError, ValueError):                       # a test that went away while asking
                    connection.close()
                    continue
                pid = os.fork()
                if pid == 0:
                    run_command(connection, request, fds)
                for fd in fds:
                    os.close(fd)
                tell(connection, b"%d\n" % pid)
                waiting[pid] = connection
        while waiting:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            connection = waiting.pop(pid)
            tell(connection, b"%d\n" % os.waitstatus_to_exitcode(status))
            connection.close()


try:
    serve()
finally:
    shutil.rmtree(os.path.dirname(sys.argv[1]), ignore_errors=True)
'''

_zygote: tuple[subprocess.Popen, Path] | None = None


def _address() -> Path:
    """The zygote's socket, started on first use (a short path: a unix socket's is at most 107 bytes)."""
    global _zygote
    if _zygote is None or _zygote[0].poll() is not None:
        folder = Path(tempfile.mkdtemp(prefix="zygote_", dir="/tmp"))
        address = folder / "socket"
        server = subprocess.Popen([sys.executable, "-c", _SERVER.format(preload=PRELOAD), str(address)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, cwd=Path(__file__).parents[1])
        if server.stdout.readline() != b"ready\n":
            raise RuntimeError(f"the command zygote did not start (exit code {server.wait()})")
        _zygote = (server, address)
    return _zygote[1]


class WarmCommand:
    """A `cosim` command forked by the zygote, with what the tests use of ``subprocess.Popen``."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None, cwd: Path | str | None = None,
                 limits: dict[str, int] | None = None):
        """``limits``: resource limits of the command's process, by name (``{"RLIMIT_FSIZE": bytes}``)."""
        self.args = ["cosim", *args]
        self.returncode: int | None = None
        out_read, out_write = os.pipe()
        err_read, err_write = os.pipe()
        stdin = os.open(os.devnull, os.O_RDONLY)
        self._connection = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._connection.connect(str(_address()))
        request = {"args": list(args), "env": dict(os.environ if env is None else env),
                   "cwd": str(cwd if cwd is not None else os.getcwd()), "limits": dict(limits or {})}
        socket.send_fds(self._connection, [json.dumps(request).encode()], [stdin, out_write, err_write])
        for fd in (stdin, out_write, err_write):
            os.close(fd)
        self._outputs = {out_read: bytearray(), err_read: bytearray()}
        self._open = {out_read, err_read}                             # the pipes not read to their end yet
        self._received = b""
        self.pid = int(self._line(None))

    def _line(self, timeout: float | None) -> bytes | None:
        """The zygote's next line, waiting at most ``timeout`` (None: as long as it takes; 0: what is there)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while b"\n" not in self._received:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not select.select([self._connection], [], [], left)[0]:
                return None
            data = self._connection.recv(64)
            if not data:
                raise RuntimeError(f"the command zygote ended before it said how {self.args} ended")
            self._received += data
        line, self._received = self._received.split(b"\n", 1)
        return line

    def _end(self, timeout: float | None) -> int | None:
        if self.returncode is None:
            line = self._line(timeout)
            if line is not None:
                self.returncode = int(line)
                self._connection.close()
        return self.returncode

    def poll(self) -> int | None:
        return self._end(0)

    def wait(self, timeout: float | None = None) -> int:
        if self._end(timeout) is None:
            raise subprocess.TimeoutExpired(self.args, timeout)
        return self.returncode

    def communicate(self, timeout: float | None = None) -> tuple[str, str]:
        """Both pipes to their end (a worker that outlives the command holds them too, as with Popen), then the
        exit code; as text."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with selectors.DefaultSelector() as events:
            for fd in self._open:
                events.register(fd, selectors.EVENT_READ)
            while events.get_map():
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise subprocess.TimeoutExpired(self.args, timeout)
                for key, _ in events.select(left):
                    data = os.read(key.fd, 1 << 16)
                    if data:
                        self._outputs[key.fd] += data
                    else:
                        events.unregister(key.fd)
                        self._close(key.fd)
        self.wait(None if deadline is None else max(0.0, deadline - time.monotonic()))
        out, err = (bytes(text).decode() for text in self._outputs.values())
        return out, err

    def _close(self, fd: int) -> None:
        self._open.discard(fd)
        os.close(fd)

    def close(self) -> None:
        """Stop reading its pipes (as ``subprocess.run`` does after a timeout): a worker left writing gets EPIPE."""
        for fd in list(self._open):
            self._close(fd)

    def send_signal(self, signum: int) -> None:
        """As ``Popen.send_signal``: nothing once the command has ended (the zygote has reaped it)."""
        if self.poll() is None:
            try:
                os.kill(self.pid, signum)
            except ProcessLookupError:                                # it ended meanwhile
                pass

    def kill(self) -> None:
        self.send_signal(9)


def run(args: list[str], env: dict[str, str] | None = None, cwd: Path | str | None = None,
        timeout: float | None = None, limits: dict[str, int] | None = None) -> subprocess.CompletedProcess:
    """``subprocess.run([python, -m, cosim, *args], capture_output=True, text=True)``, forked warm."""
    command = WarmCommand(args, env, cwd, limits)
    try:
        out, err = command.communicate(timeout)
    except subprocess.TimeoutExpired:
        command.kill()
        command.close()
        raise
    return subprocess.CompletedProcess(command.args, command.returncode, out, err)


def cosim(*args: str, tmpdir: Path, cwd: Path | None = None, limits: dict[str, int] | None = None
          ) -> subprocess.CompletedProcess:
    """`cosim ARGS` with its own TMPDIR, so the test sees every temporary folder it leaves."""
    return run(list(args), env={**os.environ, "TMPDIR": str(tmpdir)}, cwd=cwd, timeout=120, limits=limits)


def start(args: list[str], tmpdir: Path) -> WarmCommand:
    """`cosim ARGS` with its own TMPDIR, running: the test signals it, kills it or waits for it."""
    return WarmCommand(args, env={**os.environ, "TMPDIR": str(tmpdir)})
