"""The wall time and the CPU time of a command and of every process it starts, orphans included.

``python bench/suite_cpu.py [COMMAND ...]`` (default: `make test`'s pytest command) runs COMMAND as a child
subreaper (``PR_SET_CHILD_SUBREAPER``): a process whose parent ends before it (a supervised worker whose command
was killed, a test's warm-command zygote, a forkserver) is handed to this one instead of to init, which reaps it
at once, so its CPU time is counted too.  ``time make test`` misses those: the test suite's CPU was about
350 s more than it said.  The machine's speed moves between runs, so compare two trees in runs made one after the
other, with nothing else running.
"""
from __future__ import annotations

import ctypes
import os
import resource
import subprocess
import sys
import time

PR_SET_CHILD_SUBREAPER = 36
MAKE_TEST = [sys.executable, "-m", "pytest", "-n", "auto", "--dist", "loadfile", "--no-loadscope-reorder", "-q"]


def main(command: list[str]) -> int:
    if ctypes.CDLL(None, use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
        raise SystemExit(f"error: prctl(PR_SET_CHILD_SUBREAPER): {os.strerror(ctypes.get_errno())}")
    started = time.monotonic()
    child = subprocess.Popen(command)
    code, wall = 1, 0.0
    while True:                                       # the command, then every orphan handed to this process
        try:
            pid, status = os.wait()
        except ChildProcessError:
            break
        if pid == child.pid:
            code, wall = os.waitstatus_to_exitcode(status), time.monotonic() - started
    child.returncode = code                           # reaped above: Popen must not wait for it again
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"wall {wall:.1f} s, CPU {usage.ru_utime + usage.ru_stime:.1f} s (user {usage.ru_utime:.1f}, "
          f"system {usage.ru_stime:.1f}), exit code {code}: {' '.join(command)}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:] or MAKE_TEST))
