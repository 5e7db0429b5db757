"""Requests to stop a run in this process at its next step boundary: from SIGINT, or passed on by a supervisor.

A KeyboardInterrupt raised inside a Python FMU's code would escape into
pythonfmu's C layer and become fmi2Fatal; between steps it is harmless.  So
in-process, SIGINT becomes a ``StopRequests`` request that the execution
checks at a safe point (``stop_on_interrupt``); a supervised worker makes the
same request when its supervisor asks it to stop.  A command that runs
studies notes its signals itself (``processes.stop_signals.StopSignals``, a
``NotedStops``).
"""
from __future__ import annotations

import contextlib
import signal
import threading
from typing import TYPE_CHECKING, Iterator, Protocol

if TYPE_CHECKING:
    from cosim.master.execution import Execution


class NotedStops(Protocol):
    """The signals a command has noted (``processes.stop_signals.StopSignals`` is one)."""

    #: the first signal noted, or None
    received: int | None

    @property
    def reason(self) -> str: ...

    @property
    def exit_code(self) -> int: ...


class StopRequests:
    """Requests to stop a run at its next step boundary, from a signal handler, before or during the run.

    A request made before the execution exists is passed on as soon as it does.
    """

    def __init__(self) -> None:
        self.reason: str | None = None
        self._execution: Execution | None = None

    def request(self, reason: str) -> None:
        self.reason = self.reason or reason
        if self._execution is not None:
            self._execution.request_stop(self.reason)

    def attach(self, execution: Execution | None) -> None:
        self._execution = execution
        if execution is not None and self.reason is not None:
            execution.request_stop(self.reason)


@contextlib.contextmanager
def stop_on_interrupt(stop: StopRequests) -> Iterator[None]:
    """SIGINT as a stop request that the run checks at a safe point (in the main thread; elsewhere nothing)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: stop.request("interrupted by the user"))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
