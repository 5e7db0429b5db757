"""SIGINT and SIGTERM at any moment of `cosim run` end it cleanly: 130 or 143, one line, consistent files.

The slow test sends real signals at random delays over the whole of a 1.5 s run of paper_circle (long
enough that stepping is about half of a warm command: at 0.5 s, after the master became twice as fast, one trial
in 36 landed in it), from the moment the command's handlers are in place: loading the scenario, loading and
initializing the FMUs in the worker, stepping, writing the CSV and the plots, swapping the folder in.  The
delays are stratified: each phase of the run gets a number of them, one in each equal slice of it, so that no
stretch goes unprobed, and the start and the writing, short phases one after another, get more than the
stepping, one long phase.  A new seed each run makes each run of the suite probe other moments.  Those
commands are forked warm (``warm_command.py``), which skips the interpreter's start and the imports;
COLD_TRIALS more delays fall over `python -m cosim` commands, which have them.  The test checks every outcome.
Half the trials run into a folder that holds an earlier run, which must either stay as it was or be replaced
as a whole.
"""
from __future__ import annotations

import hashlib
import os
import random
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import pandas as pd
import pytest
import warm_command
from conftest import SCENARIOS
from test_supervised_run import run_json

#: a new seed each run, so that the runs of the suite probe new moments (the fixed seed of before probed the
#: same moments each time); ``COSIM_TEST_SEED=N`` repeats a failed run's trials (each delay's fraction of the run,
#: the signal, the order; the run's length in seconds is measured again), which its output names
SEED = int(os.environ.get("COSIM_TEST_SEED") or random.SystemRandom().randrange(2 ** 32))
#: a warm command's run (``warm_command.py``) as (share of the run, signals in it), one signal in each equal slice
#: of each part: about the start (to the first step, about 0.15 of the run here, and the first steps), the
#: stepping (about 0.55 in all) and the writing (0.3)
WARM_PARTS = ((0.2, 6), (0.5, 4), (0.3, 6))
#: cold commands (`python -m cosim`), one signal in each of COLD_TRIALS slices of their runs: what the warm ones
#: skip, the interpreter's start and the imports, before the first step and while it steps (the writers' imports
#: in a helper thread)
COLD_TRIALS = 4
CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
REASONS = {signal.SIGINT: "interrupted by the user (SIGINT)", signal.SIGTERM: "stopped by SIGTERM"}
#: a file of the earlier run in the folder: it must vanish with the run, or stay with it
OLD_MARK = "from_the_old_run.txt"


def start(args: list[str], tmpdir: Path) -> subprocess.Popen:
    """`python -m cosim ARGS` itself, not forked warm as the other tests' commands: the imports are a phase too."""
    env = {**os.environ, "TMPDIR": str(tmpdir)}
    return subprocess.Popen([sys.executable, "-m", "cosim", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)


def fingerprint(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def wait_for_handlers(process: subprocess.Popen, timeout: float = 30.0) -> float:
    """Wait until ``process`` catches SIGTERM (bit 15 of SigCgt): its own handlers are in place.  Before that,
    CPython's start-up (the site imports of the venv) answers a signal, which no program can prevent."""
    deadline = time.monotonic() + timeout
    status = Path(f"/proc/{process.pid}/status")
    while time.monotonic() < deadline and process.poll() is None:
        try:
            caught = next(line for line in status.read_text().splitlines() if line.startswith("SigCgt:"))
        except (OSError, StopIteration):
            caught = "SigCgt: 0"
        if int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1:
            return time.monotonic()
        time.sleep(0.002)
    return time.monotonic()


def outcome_problems(code: int, stderr: str, out: Path, old: dict[str, str] | None, signum: int,
                     alive: bool) -> list[str]:
    """What is wrong with one trial's outcome (nothing, if it is one of the allowed ones)."""
    problems = []
    for bad in ("Traceback", "Fatal Python error", "Segmentation", "core dumped", "Aborted"):
        if bad in stderr:
            problems.append(f"{bad!r} in stderr")
    lines = stderr.strip().splitlines()
    leftovers = sorted(p.name for p in out.parent.glob(f".{out.name}.*-*"))
    if leftovers:
        problems.append(f"left behind: {leftovers}")
    if code == 0:
        if alive and stderr.strip():
            problems.append("exit 0 with a message")
        if not (out / "run.json").is_file() or run_json(out)["status"] != "complete":
            problems.append("exit 0 without a complete run")
        return problems
    if code != CODES[signum]:
        return problems + [f"exit code {code}, expected {CODES[signum]} (or 0 for a finished run)"]
    if not alive:
        problems.append("a signal sent after the command ended changed its exit code")
    if len(lines) == 1 and lines[0].endswith(": nothing was written"):
        if not lines[0].startswith(f"error: {REASONS[signum]} before the "):           # the reason, then the phase
            problems.append("the line does not name the signal")
        if old is None and out.exists():
            problems.append("nothing was written, yet the folder exists")
        if old is not None and fingerprint(out) != old:
            problems.append("nothing was written, yet the earlier run changed")
        return problems
    if not (out / "run.json").is_file():
        return problems + [f"no run.json and no line saying nothing was written: {lines}"]
    record = run_json(out)
    frame = pd.read_csv(out / "timeseries.csv")
    if len(frame) != record["steps_recorded"]:
        problems.append(f"{len(frame)} rows, run.json says {record['steps_recorded']}")
    if (out / OLD_MARK).exists():
        problems.append("a file of the earlier run survived")
    if record["status"] == "partial":
        expected = f"error: run is PARTIAL: {record['reason']}"
        if lines != [expected] or not record["reason"].startswith(REASONS[signum]):
            problems.append(f"partial: stderr {lines}, run.json reason {record['reason']!r}")
    elif record["status"] == "complete":
        if lines != [f"{REASONS[signum]} while the results were written; they were written in full"]:
            problems.append(f"complete: stderr {lines}")
        if len(frame) != 7501:
            problems.append(f"complete with {len(frame)} rows, not 7501")
    else:
        problems.append(f"status {record['status']!r}")
    return problems


def calibrate(starter: Callable[[list[str], Path], Any], args: list[str], outs: list[Path], tmpdir: Path) -> float:
    """The length of a run as the trials see it: two at a time, from the handlers in place to the end."""
    runs = [starter([*args, "--out", str(out)], tmpdir) for out in outs]
    began = [wait_for_handlers(process) for process in runs]
    for process in runs:
        _, stderr = process.communicate(timeout=60)
        assert process.returncode == 0, stderr
    return time.monotonic() - min(began)


@pytest.mark.slow
def test_sigint_and_sigterm_at_random_moments_end_every_run_cleanly(fmu_dir, tmp_path):
    print(f"seed {SEED} (COSIM_TEST_SEED={SEED} repeats these trials)")        # shown with any failure
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    args = ["run", str(SCENARIOS / "paper_circle.yaml"), "--duration", "1.5", "--fmu-dir", str(fmu_dir)]
    reference = tmp_path / "reference"
    starters = {"warm": warm_command.start, "cold": start}
    lengths = {kind: [calibrate(starters[kind], args, outs, tmpdir)]
               for kind, outs in (("cold", [reference, tmp_path / "reference2"]),
                                  ("warm", [tmp_path / "reference3", tmp_path / "reference4"]))}
    for other in ("reference2", "reference3", "reference4"):
        shutil.rmtree(tmp_path / other)
    (reference / OLD_MARK).write_text("an earlier run's file\n")
    # one moment in each slice of each of WARM_PARTS of a warm command's run, from the moment its handlers are in
    # place (wait_for_handlers): no gap between two moments is over two slices of its part, while uniform
    # moments leave gaps of any size.  A warm command skips the interpreter's start and the imports:
    # COLD_TRIALS moments over a cold command's run (`python -m cosim`), which has them.  The length of a run
    # follows the machine's load (other tests run beside this one): the median of the last whole runs of its
    # kind seen (the calibration's and the trials' that ran to their end)
    rng = random.Random(SEED)
    trials, begins = [], 0.0
    for share, count in WARM_PARTS:
        trials += [("warm", begins + share * (k + rng.random()) / count) for k in range(count)]
        begins += share
    trials += [("cold", (k + rng.random()) / COLD_TRIALS) for k in range(COLD_TRIALS)]
    trials = [(k, kind, fraction, rng.choice(list(CODES)), rng.random() < 0.5)
              for k, (kind, fraction) in enumerate(trials)]
    rng.shuffle(trials)                                   # the slices in a random order, two runs at a time
    failures, seen = [], {"nothing was written": 0, "partial": 0, "complete": 0, "finished": 0}
    for pair in range(0, len(trials), 2):                 # two runs at a time: the machine has two cores
        running = []
        for k, kind, fraction, signum, over_old in trials[pair:pair + 2]:
            out = tmp_path / f"out{k}"
            old = None
            if over_old:
                shutil.copytree(reference, out)
                old = fingerprint(out)
            process = starters[kind]([*args, "--out", str(out)], tmpdir)
            delay = fraction * statistics.median(lengths[kind][-4:])
            running.append((k, kind, delay, signum, out, old, process, wait_for_handlers(process)))
        alive = {}
        for k, kind, delay, signum, out, old, process, began in sorted(running, key=lambda r: r[2]):
            time.sleep(max(0.0, began + delay - time.monotonic()))
            alive[k] = process.poll() is None
            if alive[k]:
                process.send_signal(signum)
        ended = {}
        while len(ended) < len(running):
            for k, *_, process, began in running:
                if k not in ended and process.poll() is not None:
                    ended[k] = time.monotonic() - began
            time.sleep(0.002)
        for k, kind, delay, signum, out, old, process, began in running:
            _, stderr = process.communicate(timeout=60)
            problems = outcome_problems(process.returncode, stderr, out, old, signum, alive[k])
            if problems:
                failures.append(f"trial {k} ({kind}): {signal.Signals(signum).name} after {delay:.3f} s (seed {SEED}): "
                                f"exit {process.returncode}: {'; '.join(problems)}; stderr: {stderr[-400:]!r}")
            elif not alive[k]:
                seen["finished"] += 1
                lengths[kind].append(ended[k])
            elif not (out / "run.json").is_file() or (old is not None and fingerprint(out) == old):
                seen["nothing was written"] += 1
            else:
                status = run_json(out)["status"]
                seen[status] += 1
                if status == "complete":                  # stopped while writing: it ran to its end
                    lengths[kind].append(ended[k])
    assert not failures, "\n".join(failures)
    assert sorted(os.listdir(tmpdir)) == []                       # every temp folder was removed
    # the delays spread over the phases: some trials stopped before a step, some with rows, some while writing
    assert seen["nothing was written"] >= 3 and seen["partial"] >= 3 and seen["complete"] + seen["finished"] >= 1, \
        f"seed {SEED}: {seen}"


@pytest.mark.parametrize("signum, line", [
    (signal.SIGTERM, "stopped (SIGTERM)"),
    (signal.SIGINT, "interrupted (SIGINT)"),
])
def test_a_signal_to_another_command_ends_it_with_one_line(tmp_path, signum, line):
    """`cosim build-fmus` (no supervised worker): the command line's own handlers answer."""
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    process = start(["build-fmus", "--dest", str(tmp_path / "fmus")], tmpdir)
    deadline = time.monotonic() + 30
    while not (tmp_path / "fmus").exists() and time.monotonic() < deadline:     # building by now
        time.sleep(0.01)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == CODES[signum]
    assert stderr == line + "\n"
