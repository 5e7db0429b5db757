"""SIGINT, SIGTERM and SIGHUP while a command runs a study: remembered and passed on, never an exception.

Inside ``with StopSignals() as stops`` a signal raises nothing: it is noted
(the first one counts), and the supervisor passes it on to its worker as a
request to stop at the next step boundary.  The command then ends with exit
130 (SIGINT) or 143 (SIGTERM), keeping what was computed.
"""
from __future__ import annotations

import signal
import threading
import time

#: exit codes by signal, as a shell reports a process ended by it (SIGHUP: the terminal went away)
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}
REASONS = {signal.SIGINT: "interrupted by the user (SIGINT)", signal.SIGTERM: "stopped by SIGTERM",
           signal.SIGHUP: "stopped by SIGHUP (the terminal went away)"}
#: the line for a signal that came before the command could start anything
NOT_STARTED = "error: {} before the command started: nothing was written"


class StopSignals:
    def __init__(self) -> None:
        self.received: int | None = None
        self.at: float | None = None         # time.monotonic() of the first signal
        self._previous: dict[int, object] = {}

    def __enter__(self) -> "StopSignals":
        if threading.current_thread() is threading.main_thread():
            for signum in EXIT_CODES:
                self._previous[signum] = signal.signal(signum, self._note)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _note(self, signum: int, frame) -> None:
        if self.received is None:
            self.received, self.at = signum, time.monotonic()

    @property
    def exit_code(self) -> int:
        return EXIT_CODES.get(self.received, 130)

    @property
    def reason(self) -> str:
        return REASONS.get(self.received, "interrupted")
