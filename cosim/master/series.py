"""A run's recorded rows, read in chunks: writers and reductions never need the whole run in memory.

``TimeSeries`` is what a recorder leaves behind: the column names (``time``
first), the number of rows, and the rows in frames of bounded size.
``FrameSeries`` wraps a DataFrame (an in-process run); ``RecordedBlock``
(``block_recorder.py``) reads a worker's block file.  ``every_kth`` picks a
bounded number of rows for a figure.
"""
from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Iterator, Protocol

if TYPE_CHECKING:                  # a run records and steps without pandas; its frames are made after the steps
    import pandas as pd

CHUNK_ROWS = 16384


class TimeSeries(Protocol):
    @property
    def columns(self) -> tuple[str, ...]:
        """Every column's name, ``time`` first."""

    @property
    def rows(self) -> int: ...

    def chunks(self, rows: int = CHUNK_ROWS) -> Iterator[pd.DataFrame]:
        """The rows in order, in frames of at most ``rows``."""

    def to_dataframe(self) -> pd.DataFrame:
        """Every row at once (memory grows with the run)."""


class FrameSeries:
    """A DataFrame as a ``TimeSeries``."""

    def __init__(self, frame: pd.DataFrame) -> None:
        self.frame = frame

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(self.frame.columns)

    @property
    def rows(self) -> int:
        return len(self.frame)

    def chunks(self, rows: int = CHUNK_ROWS) -> Iterator[pd.DataFrame]:
        for first in range(0, len(self.frame), rows):
            yield self.frame.iloc[first:first + rows]

    def to_dataframe(self) -> pd.DataFrame:
        return self.frame


def as_series(data: TimeSeries | pd.DataFrame | None) -> TimeSeries:
    """``data`` as a ``TimeSeries``: a DataFrame wrapped, ``None`` an empty one.  pandas is imported only for
    ``None``: a DataFrame exists only once pandas has been imported, and a recorder's series is no DataFrame."""
    if data is None:
        import pandas as pd

        return FrameSeries(pd.DataFrame())
    pandas = sys.modules.get("pandas")
    return FrameSeries(data) if pandas is not None and isinstance(data, pandas.DataFrame) else data


def every_kth(series: TimeSeries, most: int) -> pd.DataFrame:
    """At most about ``most`` rows, evenly spaced, the first and the last included: for figures."""
    import pandas as pd

    if series.rows <= most:
        return series.to_dataframe()
    k = -(-series.rows // (most - 1))
    picked, offset, last = [], 0, None
    for chunk in series.chunks():
        picked.append(chunk.iloc[(-offset) % k::k])
        offset += len(chunk)
        last = chunk.iloc[-1:]
    if (series.rows - 1) % k:
        picked.append(last)
    return pd.concat(picked, ignore_index=True)
