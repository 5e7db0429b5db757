"""Observers are told every communication point and record what they need."""
from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np
import pandas as pd


class Observer(Protocol):
    def start(self, columns: Sequence[str]) -> None: ...

    def observe(self, time: float, values: np.ndarray) -> None: ...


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
            self._times = np.resize(self._times, 2 * len(self._times))
            self._rows = np.resize(self._rows, (2 * len(self._rows), len(self.columns)))
        self._times[self._count] = time
        self._rows[self._count] = values
        self._count += 1

    def to_dataframe(self) -> pd.DataFrame:
        frame = pd.DataFrame(self._rows[: self._count].copy(), columns=list(self.columns))
        frame.insert(0, "time", self._times[: self._count].copy())
        return frame
