"""Observers are told every communication point and record what they need.

They are plug-ins of an execution: ``start`` gets the column names once,
``observe`` every communication point, ``finish`` the end of the run
(complete or not).  Three are provided: ``RecordingObserver`` keeps
everything in memory for a DataFrame, ``CsvStreamObserver`` writes rows to a
file as they come (long runs, other processes reading along), and
``LastValueObserver`` keeps only the newest values (a notebook driving an
execution step by step).  ``OutputInterval`` thins what a recorder gets.
"""
from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, Sequence

import numpy as np

from cosim.atomic_files import format_float

if TYPE_CHECKING:
    import pandas as pd


class Observer(Protocol):
    """Records what it needs of the run.  The execution calls, in this order:

    1. ``start(columns)`` once, when the names are resolved (before any instance is instantiated);
    2. ``observe(time, values)`` at the initial communication point and after every step, ``values``
       in the order of ``columns`` (a view: copy what you keep);
    3. ``finish()`` once, when the execution closes, whether the run completed or not.

    An observer may have ``observe_last(time, values)``: the last row of a run an FMU ended inside a step, at
    the time it reached (``OutputInterval`` passes it on whatever its interval); without it, ``observe`` gets
    that row.

    ``run_until`` and ``run_points`` step in C (``kernel/steps.py``) only with observers that take a block's
    communication points at once, after the block: those that have ``observe_rows(times, rows)`` (the master's
    recorders ``RecordingObserver``, ``LastValueObserver``, ``block_recorder.BlockRecorder`` and ``OutputInterval``
    have it; ``CsvStreamObserver``, whose flushes bound what a crash loses, has not).  An observer without it may
    act on each row as it comes (stop the run, read the execution): the steps are then taken in Python, and it
    sees each row at once.  A subclass that changes ``observe`` changes ``observe_rows`` too.
    """

    def start(self, columns: Sequence[str]) -> None: ...

    def observe(self, time: float, values: np.ndarray) -> None: ...

    def finish(self) -> None: ...


class Recorder(Observer, Protocol):
    """An observer that keeps every row; ``rows``: how many it has."""

    @property
    def rows(self) -> int: ...


class RecordingObserver:
    """Keeps every communication point in memory; ``to_dataframe`` indexes by time."""

    def __init__(self, initial_rows: int = 1024) -> None:
        self.columns: tuple[str, ...] = ()
        self._times = np.empty(initial_rows)
        self._rows = np.empty((initial_rows, 0))
        self._count = 0

    def start(self, columns: Sequence[str]) -> None:
        self.columns = tuple(columns)
        self._rows = np.empty((len(self._times), len(self.columns)))
        self._count = 0

    def observe(self, time: float, values: np.ndarray) -> None:
        if self._count == len(self._times):
            self._grow(self._count + 1)
        self._times[self._count] = time
        self._rows[self._count] = values
        self._count += 1

    def observe_rows(self, times: np.ndarray, rows: np.ndarray) -> None:
        """Several communication points at once, as ``observe`` one after another would record them (the
        compiled step loop passes on a block's rows so)."""
        count = self._count + len(times)
        if count > len(self._times):
            self._grow(count)
        self._times[self._count:count] = times
        self._rows[self._count:count] = rows
        self._count = count

    def _grow(self, rows: int) -> None:
        size = max(1, len(self._times))
        while size < rows:
            size *= 2
        self._times = np.resize(self._times, size)
        self._rows = np.resize(self._rows, (size, len(self.columns)))

    def finish(self) -> None:
        pass

    @property
    def rows(self) -> int:
        return self._count

    def to_dataframe(self) -> pd.DataFrame:
        import pandas as pd

        frame = pd.DataFrame(self._rows[: self._count].copy(), columns=list(self.columns))
        frame.insert(0, "time", self._times[: self._count].copy())
        return frame


class OutputInterval:
    """Passes on to ``recorder`` only the first communication point at or after each multiple of ``interval``
    from ``start`` (``output_interval``): a long run at a fine step records what is needed, and the execution
    still checks every step for divergence."""

    def __init__(self, recorder: Recorder, interval: float, start: float = 0.0) -> None:
        self.recorder = recorder
        self.interval = interval
        #: where the multiples of ``interval`` start, and how much earlier a time may be and still count
        self.origin = start
        self.slack = 1e-9 * interval
        #: the next multiple of ``interval`` less the slack: a time at or after it is passed on (the compiled
        #: step loop moves it as ``observe`` does, ``kernel/step_block.c``)
        self.threshold = start - self.slack
        self._record = recorder.observe

    def start(self, columns: Sequence[str]) -> None:
        self.recorder.start(columns)

    def observe(self, time: float, values: np.ndarray) -> None:
        if time >= self.threshold:
            self._record(time, values)
            self.threshold = (self.origin + (math.floor((time - self.origin + self.slack) / self.interval) + 1)
                              * self.interval - self.slack)

    def observe_last(self, time: float, values: np.ndarray) -> None:
        """The run's last row where an FMU ended it inside a step (``Execution``): passed on, not thinned."""
        self._record(time, values)

    def observe_rows(self, times: np.ndarray, rows: np.ndarray) -> None:
        """Several communication points at once, thinned as ``observe`` one after another thins them."""
        for time, values in zip(times.tolist(), rows):
            self.observe(time, values)

    def finish(self) -> None:
        self.recorder.finish()

    @property
    def rows(self) -> int:
        return self.recorder.rows


def takes_blocks(observer: Observer) -> bool:
    """Whether ``observer`` may get a block's communication points at once, after the block (``observe_rows``);
    an ``OutputInterval`` only if its recorder may."""
    if isinstance(observer, OutputInterval):
        return takes_blocks(observer.recorder)
    return hasattr(observer, "observe_rows")


def thinned(recorder: Recorder, interval: float | None, start: float = 0.0) -> Recorder:
    """``recorder`` behind an ``OutputInterval`` of ``interval`` from ``start`` (None: every communication
    point)."""
    return recorder if interval is None else OutputInterval(recorder, interval, start)


class CsvStreamObserver:
    """Writes each communication point to ``path`` as it comes.

    While the run goes on, the rows are in ``<path>.partial`` (flushed every
    ``flush_every`` rows, so a reader or a crash loses at most that many);
    ``finish`` renames it to ``path``.  Numbers are written as
    ``results.write_csv`` writes them (``format_float``: the shortest text that
    reads back as the same float).
    """

    def __init__(self, path: Path, flush_every: int = 1000) -> None:
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.flush_every = flush_every
        self._file = None
        self._rows = 0

    def start(self, columns: Sequence[str]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.partial, "w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file, lineterminator="\n")     # as pandas writes: one file format
        self._writer.writerow(["time", *columns])

    def observe(self, time: float, values: np.ndarray) -> None:
        self._writer.writerow([format_float(time), *map(format_float, values)])
        self._rows += 1
        if self._rows % self.flush_every == 0:
            self._file.flush()

    def finish(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
            os.replace(self.partial, self.path)


class LastValueObserver:
    """The newest communication point only: ``time`` and ``values`` by column name."""

    def __init__(self) -> None:
        self.columns: tuple[str, ...] = ()
        self.time: float | None = None
        self.values: dict[str, float] = {}

    def start(self, columns: Sequence[str]) -> None:
        self.columns = tuple(columns)

    def observe(self, time: float, values: np.ndarray) -> None:
        self.time = time
        self.values = dict(zip(self.columns, values.tolist()))

    def observe_rows(self, times: np.ndarray, rows: np.ndarray) -> None:
        """A block of communication points: the last of them."""
        if len(times):
            self.observe(float(times[-1]), rows[-1])

    def finish(self) -> None:
        pass
