"""Work done in a forked child while the parent goes on: ``cosim run`` draws its axes figure there while it
writes its time series and draws the contour figure (the two halves take about as long, and the machine has a
second core).

The child shares the parent's memory as it was at the fork (the rows, imported modules), does its work and
leaves with ``os._exit``: none of the parent's clean-up (``finally`` blocks, ``atexit``) runs twice.  The
parent learns only whether it succeeded; on failure it does the work itself, so that an error is reported
as the work would report it in-process.  POSIX only (``os.fork``), as the supervised worker.
"""
from __future__ import annotations

import os
import sys
from typing import Callable


def in_child(work: Callable[[], object]) -> Callable[[], bool]:
    """Start ``work`` in a forked child; the returned ``wait()`` says whether it completed (exit code 0)."""
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        try:
            work()
        except BaseException:                     # the parent does the work again and reports the error
            os._exit(1)
        os._exit(0)

    def wait() -> bool:
        _, status = os.waitpid(pid, 0)
        return os.waitstatus_to_exitcode(status) == 0

    return wait
