"""Where a command's CPU goes, every Python process it starts included: `make test` by default.

``python bench/suite_profile.py [--out DIR] [--rate HZ] [COMMAND ...]`` runs COMMAND under py-spy
(``py-spy record --subprocesses --nonblocking --format raw``), which samples each Python process it starts
(test processes, commands, forkservers and their cases, Dask workers) without stopping them, and adds the samples
up three ways, printed and written to ``DIR/suite_profile.json`` with py-spy's raw stacks beside it:

- by **activity**: the first of ``ACTIVITIES`` that a frame of the sample's stack matches (an import under a
  figure counts as importing; what matches none is "other"), unless its innermost frame waits (``WAITING``);
- by **process**: the innermost process py-spy names, by its command line (``PROCESSES``);
- the **imports** by the top-level package whose module the outermost import of the sample runs.

The command's exit code is the script's.  The profiler's load slows every process: a test of timing may fail under
it (1 of 961 did once: too few of its random signals landed in the steps, which took longer).  A sample is 1/HZ s
of a thread on a CPU: py-spy does not sample idle threads, but a thread that waits in C (a
lock, a pipe) can look busy, so the sum is above the CPU time ``bench/suite_cpu.py`` measures (a 454 s suite gave
883 s of samples); the shares are what to read.  Reading another process's memory needs ptrace (root, or
``kernel.yama.ptrace_scope`` 0).
"""
from __future__ import annotations

import argparse
import collections
import json
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

from suite_cpu import MAKE_TEST

#: (activity, frame texts): a sample is the first activity one of whose texts is in a frame of its stack (the
#: last, pytest's frames, takes what a test process does that matches none of the others)
ACTIVITIES = (
    ("importing", ("_find_and_load (<frozen importlib._bootstrap>",)),
    ("drawing figures", ("(cosim/xy/plots.py:", "(cosim/studies/sample_plots.py:", "(cosim/studies/compare_output.py:")),
    ("solving the monolithic model", ("(cosim/xy/monolithic.py:",)),
    ("loading FMUs", ("extract (fmpy/", "read_model_description (fmpy/", "instantiate (fmpy/",
                      "(cosim/master/instances.py:")),
    ("writing files", ("(cosim/results.py:", "(cosim/master/block_recorder.py:")),
    ("stepping", ("(cosim/master/",)),
    ("the tests' own code", ("(_pytest/",)),
)
#: a sample whose innermost frame has one of these texts waits (py-spy counts some waits in C as busy)
WAITING = ("select (selectors.py:", "Condition.wait (threading.py:", "Connection._poll (multiprocessing/", "sleep (")
#: (process, command-line text): the innermost process of a sample is the first whose text is in its command line
PROCESSES = (
    ("a study's case (forkserver)", "multiprocessing.forkserver"),
    ("a Dask worker", "multiprocessing.spawn"),
    ("a Dask case server and its cases", "cosim.studies.case_server"),
    ("a warm command (tests/warm_command.py)", "import json, os, resource, runpy"),
    ("python -m cosim", "-m cosim"),
    ("the cosim console script", "bin/cosim "),
    ("a pytest-xdist worker", "exec(eval(sys.stdin.readline()))"),
    ("pytest", "-m pytest"),
)
_PROCESS = re.compile(r'process \d+:"(.*?)"(?=;|$)', re.S)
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
    if not frames:
        return "no Python frame"
    if any(text in frames[-1] for text in WAITING):
        return "waiting"
    for name, texts in ACTIVITIES:
        if any(text in frame for frame in frames for text in texts):
            return name
    return "other"


def process_kind(processes: list[str]) -> str:
    command = processes[-1] if processes else ""
    return next((name for name, text in PROCESSES if text in command), " ".join(command.split())[:60] or "?")


def imported_package(frames: list[str]) -> str | None:
    """The top-level package of the module whose import the sample is in (the innermost), if it is in one."""
    first = next((k for k, f in enumerate(frames) if f.startswith("_find_and_load (")), None)
    if first is None:
        return None
    module = next((m.group(1) for f in reversed(frames[first:]) if (m := _MODULE.match(f))), None)
    return module.split("/")[0].split(".")[0] if module else "?"


def summary(raw: str, rate: float) -> dict:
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
    total = figures["sampled_s"] or 1.0
    print(f"{figures['sampled_s']:.1f} s sampled")
    for key, title in (("activity", "by activity"), ("process", "by process"), ("imports", "importing, by package")):
        print(f"\n{title}:")
        for name, seconds in list(figures[key].items())[:15]:
            print(f"{seconds:9.1f} s {100 * seconds / total:5.1f} %  {name}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/bench", help="folder for suite_profile.json and the raw stacks")
    parser.add_argument("--rate", type=float, default=40.0, help="samples per second of each process (py-spy)")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="the command (default: make test's pytest)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    raw_file = out / "suite_profile.raw"
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    started = time.monotonic()
    # py-spy attached to the command, not starting it: its own exit code is 0 whatever the command's
    process = subprocess.Popen(command or MAKE_TEST)
    spy = subprocess.Popen([str(Path(sys.executable).with_name("py-spy")), "record", "--pid", str(process.pid),
                            "--subprocesses", "--nonblocking", "--rate", f"{args.rate:g}", "--format", "raw",
                            "-o", str(raw_file)])
    code = process.wait()
    spy.wait()
    if not raw_file.is_file():
        print(f"error: py-spy wrote no samples (exit code {spy.returncode})", file=sys.stderr)
        return 1
    figures = {"command": " ".join(command or MAKE_TEST), "exit_code": code,
               "wall_s": round(time.monotonic() - started, 1), **summary(raw_file.read_text(), args.rate)}
    (out / "suite_profile.json").write_text(json.dumps(figures, indent=2) + "\n")
    print_summary(figures)
    print(f"\nwrote {out / 'suite_profile.json'}")
    return code


if __name__ == "__main__":
    sys.exit(main())
