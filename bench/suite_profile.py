"""Where a command's CPU goes, every Python process it starts included: `make test` by default.

``python bench/suite_profile.py [--out DIR] [--rate HZ] [COMMAND ...]`` runs COMMAND under py-spy
(``py-spy record --subprocesses --nonblocking --format raw``), which samples each Python process it starts (test
processes, commands, forkservers and their cases, Dask workers; it looks for new ones about every 0.1 s, so a
shorter process may be missed) without stopping them.  The samples are added up three ways, printed and written
to ``DIR/suite_profile.json``, with py-spy's raw stacks beside it:

- by **activity**: the first of ``ACTIVITIES`` that a frame of the sample's stack matches (an import under a
  figure counts as importing; what matches none is "other"), unless its innermost frame waits (``WAITING``);
- by **process**: the innermost process py-spy names, by its command line (``PROCESSES``);
- the **imports** by the top-level package of the innermost module being imported (its own code's time).

The command's exit code is the script's; Ctrl-C ends the command and keeps the samples up to it
(``"interrupted": true``, exit code 130).  The profiler's load slows every process: a test of timing may fail
under it (1 of 961 did once: too few of its random signals landed in the steps, which took longer).  A sample
is 1/HZ s of a thread that is not idle: running, waiting for a CPU, or waiting in C where py-spy cannot tell (a
lock, a pipe), so the sum is above the CPU time ``bench/suite_cpu.py`` measures (on e1b61fe: 883 s of samples,
against 588 s of CPU in a run without the profiler); the shares are what to read.  py-spy starts the command
(through a small wrapper that records its exit code), so it may read the command's memory wherever a process may
trace its own children.
"""
from __future__ import annotations

import argparse
import collections
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

from suite_cpu import MAKE_TEST, become_subreaper

from cosim.atomic_files import write_json

#: (activity, frame texts): a sample is the first activity one of whose texts is in a frame of its stack (the
#: last, pytest's frames, takes what a test process does that matches none of the others)
ACTIVITIES = (
    ("importing", ("_find_and_load (<frozen importlib._bootstrap>",)),
    ("drawing figures", ("(cosim/xy/plots.py:", "(cosim/studies/sample_plots.py:", "convergence_plot (cosim/")),
    ("solving the monolithic model", ("(cosim/xy/monolithic.py:",)),
    ("loading FMUs", ("(cosim/master/fmi/archive.py:", "(cosim/master/fmi/fmu_loader.py:",
                      "(cosim/master/fmi/zip_safety.py:", "FmuInstance.__init__ (cosim/master/fmi/instance.py:")),
    ("writing files", ("(cosim/atomic_files.py:", "(cosim/master/block_recorder.py:")),
    ("stepping", ("(cosim/master/",)),
    ("the tests' own code", ("(_pytest/",)),
)
#: a sample whose innermost frame has one of these texts waits (py-spy counts some waits in C as busy)
WAITING = ("select (selectors.py:", "Condition.wait (threading.py:", "_wait_for_tstate_lock (threading.py:",
           "Connection._poll (multiprocessing/", "Connection._recv (multiprocessing/", "Popen._try_wait (subprocess.py:")
#: (process, command-line text): the innermost process of a sample is the first whose text is in its command line
PROCESSES = (
    ("a study's case (forkserver)", "multiprocessing.forkserver"),
    ("a Dask worker", "multiprocessing.spawn"),
    ("a Dask case server and its cases", "cosim.processes.case_server"),
    ("a warm command (tests/warm_command.py)", "import json, os, resource, runpy"),
    ("python -m cosim", "-m cosim"),
    ("the cosim console script", "bin/cosim "),
    ("a pytest-xdist worker", "exec(eval(sys.stdin.readline()))"),
    ("pytest", "-m pytest"),
)
#: a process's segment ends at the quote before the next process, the first frame (``name (file:line)``) or the end:
#: a command line may hold quotes, semicolons and newlines
_PROCESS = re.compile(r'process \d+:"(.*?)"(?=;process \d+:"|;[^;\n]* \([^;\n]*:\d+\)(?:;|$)|$)', re.S)
_MODULE = re.compile(r"<module> \(([\w.]+)")


def samples(raw: str) -> Iterator[tuple[list[str], list[str], int]]:
    """py-spy's raw lines as (the processes' command lines, outermost first; the frames, outermost first; count).
    A command line may hold newlines (``python -c`` of a script): a record starts at ``process N:``."""
    for record in re.split(r"\n(?=process \d+:)", raw.strip()):
        stack, _, count = record.rpartition(" ")
        if not count.isdigit():
            continue
        processes = _PROCESS.findall(stack)
        frames = [frame for frame in _PROCESS.sub("", stack).split(";") if frame]
        yield processes, frames, int(count)


def activity(frames: list[str]) -> str:
    """What a sample's stack (outermost frame first) was doing: ``WAITING``, then ``ACTIVITIES`` in order."""
    if not frames:
        return "no Python frame"
    if any(text in frames[-1] for text in WAITING):
        return "waiting"
    for name, texts in ACTIVITIES:
        if any(text in frame for frame in frames for text in texts):
            return name
    return "other"


def process_kind(processes: list[str]) -> str:
    """The kind of the innermost process (``PROCESSES``), else its command line's start."""
    command = processes[-1] if processes else ""
    return next((name for name, text in PROCESSES if text in command), " ".join(command.split())[:60] or "?")


def imported_package(frames: list[str]) -> str | None:
    """The top-level package of the module whose import the sample is in (the innermost), if it is in one."""
    first = next((k for k, f in enumerate(frames) if f.startswith("_find_and_load (")), None)
    if first is None:
        return None
    module = next((m.group(1) for f in reversed(frames[first:]) if (m := _MODULE.match(f))), None)
    return module.split("/")[0].split(".")[0] if module else "?"


def summary(raw: str, rate: float) -> dict[str, object]:
    """The samples added up (in seconds: samples / rate) by activity, by process and by imported package."""
    by = {"activity": collections.Counter(), "process": collections.Counter(), "imports": collections.Counter()}
    for processes, frames, count in samples(raw):
        by["activity"][activity(frames)] += count
        by["process"][process_kind(processes)] += count
        package = imported_package(frames)
        if package is not None:
            by["imports"][package] += count
    total = sum(by["activity"].values())
    return {"rate_hz": rate, "sampled_s": round(total / rate, 2),
            **{key: {name: round(n / rate, 2) for name, n in counter.most_common()} for key, counter in by.items()}}


def print_summary(figures: dict) -> None:
    """The three tables, each share against all the samples."""
    total = figures["sampled_s"] or 1.0
    print(f"{figures['sampled_s']:.1f} s sampled")
    for key, title in (("activity", "by activity"), ("process", "by process"), ("imports", "importing, by package")):
        print(f"\n{title}:")
        for name, seconds in list(figures[key].items())[:15]:
            print(f"{seconds:9.1f} s {100 * seconds / total:5.1f} %  {name}")


#: what py-spy starts: the command as a child of a process that py-spy starts too (so py-spy may read the command's
#: memory where ``kernel.yama.ptrace_scope`` is 1, and sees its first instant), writing the command's pid, then its
#: exit code; a Ctrl-C reaches the command, which ends as it ends
WRAPPER = """import subprocess, sys
child = subprocess.Popen(sys.argv[3:])
open(sys.argv[1], "w").write(str(child.pid))
while True:
    try:
        code = child.wait()
        break
    except KeyboardInterrupt:
        pass
open(sys.argv[2], "w").write(str(code))
"""


class Refused(Exception):
    """What keeps the profile from being made: one line and exit code 2, no traceback."""


def profile(command: list[str], out: Path, rate: int) -> tuple[int | None, bool, str]:
    """Run ``command`` under py-spy into ``out``: its exit code (``Popen.returncode``'s convention; None if it
    cannot be known), whether a Ctrl-C came, and py-spy's raw stacks."""
    py_spy = Path(sys.executable).with_name("py-spy")
    if not py_spy.is_file():
        raise Refused(f"{py_spy} not found: py-spy is in the test extra (pip install -e '.[test]')")
    if shutil.which(command[0]) is None:
        raise Refused(f"cannot run {command[0]}: no such program")
    out.mkdir(parents=True, exist_ok=True)
    raw_file, pid_file, code_file = (out / f"suite_profile.{name}" for name in ("raw", "pid", "exit_code"))
    for stale in (raw_file, pid_file, code_file):     # an earlier run's files are never taken for this one's
        stale.unlink(missing_ok=True)
    # a Ctrl-C ends py-spy, which kills the wrapper: the command, orphaned, becomes this process's child (and so
    # does every orphan of the command's, reaped as they end, as bench/suite_cpu.py does)
    become_subreaper()
    spy = subprocess.Popen([str(py_spy), "record", "--subprocesses", "--nonblocking", "--rate", str(rate),
                            "--format", "raw", "-o", str(raw_file), "--",
                            sys.executable, "-c", WRAPPER, str(pid_file), str(code_file), *command])
    children = Reaper()
    interrupted = children.reap_until(spy.pid)       # py-spy writes its samples once the command has ended
    spy.returncode = os.waitstatus_to_exitcode(children.status.get(spy.pid, 0))   # reaped here, not by Popen
    code: int | None = None
    if code_file.is_file():
        code = int(code_file.read_text())
    elif pid_file.is_file():                         # the wrapper was killed: wait for the command itself
        pid = int(pid_file.read_text())
        interrupted |= children.reap_until(pid)
        code = os.waitstatus_to_exitcode(children.status[pid]) if pid in children.status else None
    for done in (pid_file, code_file):
        done.unlink(missing_ok=True)
    if not raw_file.is_file():
        raise Refused(f"py-spy ended with exit code {spy.returncode} and wrote no samples")
    return code, interrupted, raw_file.read_text()


class Reaper:
    """This process's children as they end, their wait statuses by pid: py-spy, then the orphans handed to it."""

    def __init__(self) -> None:
        self.status: dict[int, int] = {}

    def reap_until(self, pid: int) -> bool:
        """Reap every child that ends until ``pid`` has, through any number of Ctrl-C (they reach the command too,
        which ends on its own): whether one came.  Returns at once when no child is left."""
        interrupted = False
        while pid not in self.status:
            try:
                ended, status = os.wait()
            except KeyboardInterrupt:
                interrupted = True
                continue
            except ChildProcessError:
                break
            self.status[ended] = status
        return interrupted


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/bench", help="folder for suite_profile.json and the raw stacks")
    parser.add_argument("--rate", type=int, default=40, help="samples per second of each process (py-spy)")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="the command (default: make test's pytest)")
    args = parser.parse_args(argv)
    if args.rate <= 0:
        parser.error(f"--rate must be a whole number of samples per second > 0, got {args.rate}")
    command = (args.command[1:] if args.command[:1] == ["--"] else args.command) or MAKE_TEST
    started = time.monotonic()
    try:
        code, interrupted, raw = profile(command, Path(args.out), args.rate)
    except Refused as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    figures = {"command": " ".join(command), "exit_code": code, "interrupted": interrupted,
               "wall_s": round(time.monotonic() - started, 1), **summary(raw, args.rate)}
    print_summary(figures)
    print(f"\nwrote {write_json(Path(args.out) / 'suite_profile.json', figures)}"
          + (" (interrupted: the samples up to the Ctrl-C)" if interrupted else ""))
    return 130 if interrupted else code


if __name__ == "__main__":
    sys.exit(main())
