"""Progress bars on the terminal (tqdm, on stderr): one for a long run, one for a study.

A run's bar counts simulated seconds and shows the steps per second, from the
supervisor's heartbeat (the start time of the worker's newest step); it
appears only once the run has taken ``DELAY`` seconds.  A study's bar counts
finished cases and shows how many run and how many failed; tqdm's rate gives
the time left.  Without a terminal on stderr, or with ``--quiet``, there is no
bar at all: the command prints its final lines only.
"""
from __future__ import annotations

import sys
import time
from typing import TextIO

from tqdm import tqdm

from cosim.processes.executor import CaseEvent
from cosim.runs.run_result import NOT_RUN

#: a run's bar appears after this many seconds of wall time
DELAY = 2.0
#: a study of more cases than this says how many before it starts, and how long it will take once its first
#: cases have ended
LARGE_STUDY = 100


def wanted(quiet: bool, stream: TextIO | None = None) -> bool:
    """Bars only on a terminal, and not with ``--quiet``."""
    stream = sys.stderr if stream is None else stream
    return not quiet and stream.isatty()


class RunProgress:
    """The bar of one run: ``on_time(t)`` with the simulated time reached."""

    def __init__(self, name: str, duration: float, step: float, enabled: bool, start: float = 0.0) -> None:
        self.step, self.start = step, start
        self.bar = tqdm(total=duration, desc=name, unit="s sim", delay=DELAY, disable=not enabled, leave=False,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3g}/{total:g} s [{elapsed}<{remaining}"
                                   "{postfix}]")
        self._last = (0.0, time.monotonic())

    def on_time(self, t: float) -> None:
        t -= self.start
        if self.bar.disable or t <= self.bar.n:
            return
        now = time.monotonic()
        t0, w0 = self._last
        if now - w0 >= 0.5:
            self.bar.set_postfix_str(f"{(t - t0) / self.step / (now - w0):,.0f} steps/s", refresh=False)
            self._last = (t, now)
        self.bar.update(t - self.bar.n)

    def __enter__(self) -> "RunProgress":
        return self

    def __exit__(self, *exc) -> None:
        self.bar.close()


class StudyProgress:
    """The bar of a study of ``total`` cases; pass ``report`` to ``executor.run_cases``."""

    def __init__(self, what: str, total: int, enabled: bool) -> None:
        self.bar = tqdm(total=total, desc=what, unit="case", disable=not enabled, leave=False)
        self.running: set[str] = set()
        self.failed = 0
        self.reused = 0

    def report(self, event: CaseEvent) -> None:
        if event.kind == "started":
            self.running.add(event.key)
        elif event.kind == "finished":
            self.running.discard(event.key)
            outcome = event.outcome
            if outcome is not None and outcome.status == NOT_RUN:
                return
            self.failed += outcome is not None and outcome.status != "complete"
            self.reused += outcome is not None and outcome.reused
            self.bar.update(1)
        else:
            return
        self.bar.set_postfix_str(f"running {len(self.running)}, failed {self.failed}"
                                 + (f", reused {self.reused}" if self.reused else ""))

    def log(self, line: str) -> None:
        """A study's line of progress (``jacobi step 0.0002: complete``): above the bar, or nowhere without one."""
        if not self.bar.disable:
            self.bar.write(line, file=sys.stderr)

    def __enter__(self) -> "StudyProgress":
        return self

    def __exit__(self, *exc) -> None:
        self.bar.close()


class StudyEstimate:
    """What a large study says without a progress bar: how many cases before it starts, and once its first
    cases have ended (as many as run at once, the first round) an estimate of the time left, on ``stream``."""

    def __init__(self, total: int, workers: int, where: str, enabled: bool, stream: TextIO | None = None) -> None:
        self.total, self.workers, self.stream = total, max(1, workers), stream or sys.stderr
        self.enabled = enabled and total > LARGE_STUDY
        self.started = time.monotonic()
        self.done = 0
        if self.enabled:
            print(f"a study of {total} cases on {where}; the time it takes follows once its first "
                  f"{min(self.workers, total)} have ended", file=self.stream, flush=True)

    def report(self, event: CaseEvent) -> None:
        if not self.enabled or event.kind != "finished":
            return
        if event.outcome is not None and (event.outcome.reused or event.outcome.status == NOT_RUN):
            self.total -= 1                   # taken from an earlier run, or never run: no time of its own
            return
        self.done += 1
        if self.done == min(self.workers, self.total):
            elapsed = time.monotonic() - self.started
            left = elapsed / self.done * (self.total - self.done)
            print(f"{self.done} of {self.total} cases ended in {_duration(elapsed)}: about {_duration(left)} left",
                  file=self.stream, flush=True)


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"

