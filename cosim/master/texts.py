"""String values in a master that exchanges float64: each distinct text of a run numbered once.

The exchange buffers, the histories, the observers and a worker's block file
hold float64 values, and the Real path stays as fast as it is.  A String
variable travels through all of them as its code: the index of its text in
the run's ``TextTable``.  A port turns the FMU's text into a code as it reads
(``fmi/port.py``) and back into the text as it writes, so a String connection
hands the consumer the producer's exact text.  Codes are held, never
extrapolated or offset (``connections.py``), and never checked for divergence;
a recorded String column is decoded into its texts when the run's rows are
read (``TextSeries``).

The table can append each new text to a file as it appears (one JSON line,
written with ``os.write`` before its code is returned, so before any row
holds it): a worker killed at any point leaves every code in its block file
readable by its parent (``read_texts``).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, Mapping, Sequence

import numpy as np

from cosim.master.series import CHUNK_ROWS, TimeSeries

if TYPE_CHECKING:
    import pandas as pd


class TextTable:
    """The distinct texts of one run in order of first appearance; ``sink``: a file that gets each new one."""

    def __init__(self, sink: Path | None = None) -> None:
        self.texts: list[str] = []
        self._codes: dict[str, int] = {}
        self._fd = None if sink is None else os.open(sink, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)

    def code(self, text: str) -> float:
        """``text``'s code (a new text gets the next one, and its line in the sink first)."""
        code = self._codes.get(text)
        if code is None:
            code = len(self.texts)
            if self._fd is not None:
                _write_all(self._fd, (json.dumps(text) + "\n").encode("utf-8"))
            self._codes[text] = code
            self.texts.append(text)
        return float(code)

    def text(self, code: float) -> str:
        return self.texts[int(code)]

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _write_all(fd: int, data: bytes) -> None:
    while data:
        data = data[os.write(fd, data):]


def read_texts(path: Path) -> list[str]:
    """The texts a ``TextTable`` wrote to ``path``, in code order; a line cut short by a kill is left out
    (no row holds its code: the line is written before the code is used)."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        return []
    return [json.loads(line) for line in data.split(b"\n")[:-1]]


def text_columns(columns: Sequence[str], descriptions: Mapping[str, Any],
                 text_sources: Sequence[str] = ()) -> tuple[str, ...]:
    """The columns that hold codes: a String variable's (``instance.variable``; ``descriptions``: each
    instance's fmpy ``ModelDescription``) and a source's that gives texts (``SystemSpec.text_sources``)."""
    strings = {f"{name}.{v.name}" for name, md in descriptions.items() for v in md.modelVariables
               if v.type == "String"}
    return tuple(c for c in columns if c in strings or c in text_sources)


class TextSeries:
    """A ``TimeSeries`` whose String columns hold their texts (its recorder wrote their codes)."""

    def __init__(self, series: TimeSeries, columns: Sequence[str], texts: Sequence[str]) -> None:
        self.series = series
        self.text_columns = tuple(columns)
        self._texts = np.array(list(texts) or [""], dtype=object)

    @property
    def columns(self) -> tuple[str, ...]:
        return self.series.columns

    @property
    def rows(self) -> int:
        return self.series.rows

    def _decoded(self, frame: pd.DataFrame) -> pd.DataFrame:
        return frame.assign(**{c: self._texts[frame[c].to_numpy(dtype=np.int64)] for c in self.text_columns})

    def chunks(self, rows: int = CHUNK_ROWS) -> Iterator[pd.DataFrame]:
        return (self._decoded(chunk) for chunk in self.series.chunks(rows))

    def to_dataframe(self) -> pd.DataFrame:
        return self._decoded(self.series.to_dataframe())


def with_texts(series: TimeSeries, columns: Sequence[str], texts: Sequence[str]) -> TimeSeries:
    """``series`` with its String ``columns`` decoded; ``series`` itself when it has none."""
    present = [c for c in columns if c in series.columns]
    return TextSeries(series, present, texts) if present else series
