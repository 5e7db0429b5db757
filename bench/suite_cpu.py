"""The wall time and the CPU time of a command and of every process it starts, orphans included.

``python bench/suite_cpu.py [COMMAND ...]`` (default: `make test`'s pytest command) runs COMMAND as a child
subreaper (``PR_SET_CHILD_SUBREAPER``): a process whose parent ends before it (a supervised worker whose command
was killed, a test's warm-command zygote, a forkserver) is handed to this one instead of to init, which reaps it
at once, so its CPU time is counted too.  ``time make test`` misses those: the test suite's CPU was about
350 s more than it said.  The machine's speed moves between runs, so compare two trees in runs made one after the
other, with nothing else running.

``python bench/suite_cpu.py --per-file [FILE ...]`` (default: every ``tests/test_*.py``) runs pytest on each file
alone, one after another, and prints each file's wall and CPU time, every process counted, then the files by CPU
time: where the suite's time goes (a file alone also pays what the suite makes once per worker: the FMUs' build,
the warm commands' zygote, the studies' forkserver).
"""
from __future__ import annotations

import ctypes
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

PR_SET_CHILD_SUBREAPER = 36
MAKE_TEST = [sys.executable, "-m", "pytest", "-n", "auto", "--dist", "loadfile", "--no-loadscope-reorder", "-q"]


def become_subreaper() -> None:
    if ctypes.CDLL(None, use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
        raise SystemExit(f"error: prctl(PR_SET_CHILD_SUBREAPER): {os.strerror(ctypes.get_errno())}")


def measure(command: list[str], **popen) -> tuple[int, float, float, float]:
    """Run ``command`` and reap it and every orphan it leaves (this process is a subreaper): its exit code, wall
    time, and the user and system CPU time of all of them."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.monotonic()
    child = subprocess.Popen(command, **popen)
    code, wall = 1, 0.0
    while True:                                       # the command, then every orphan handed to this process
        try:
            pid, status = os.wait()
        except ChildProcessError:
            break
        if pid == child.pid:
            code, wall = os.waitstatus_to_exitcode(status), time.monotonic() - started
    child.returncode = code                           # reaped above: Popen must not wait for it again
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return code, wall, after.ru_utime - before.ru_utime, after.ru_stime - before.ru_stime


def main(command: list[str]) -> int:
    become_subreaper()
    code, wall, user, system = measure(command)
    print(f"wall {wall:.1f} s, CPU {user + system:.1f} s (user {user:.1f}, system {system:.1f}), exit code {code}: "
          f"{' '.join(command)}", file=sys.stderr)
    return code


def per_file(files: list[str]) -> int:
    """Each test file alone (``pytest -q FILE``, its output discarded): a line per file, then the files by CPU."""
    become_subreaper()
    rows, failed = [], 0
    for file in files:
        code, wall, user, system = measure([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", file],
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        rows.append((user + system, wall, file))
        failed += code != 0
        print(f"{file}: wall {wall:.1f} s, CPU {user + system:.1f} s, exit code {code}", flush=True)
    print(f"\n{len(rows)} files, wall {sum(r[1] for r in rows):.1f} s, CPU {sum(r[0] for r in rows):.1f} s; "
          f"by CPU:")
    for cpu, wall, file in sorted(rows, reverse=True):
        print(f"{cpu:8.1f} s  {file}")
    return 1 if failed else 0


if __name__ == "__main__":
    arguments = sys.argv[1:]
    if arguments[:1] == ["--per-file"]:
        sys.exit(per_file(arguments[1:] or sorted(str(p) for p in (Path(__file__).resolve().parents[1] / "tests")
                                                  .glob("test_*.py"))))
    sys.exit(main(arguments or MAKE_TEST))
