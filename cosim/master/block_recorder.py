"""A run's communication points in a preallocated binary file: nothing computed is lost, memory stays flat.

``BlockRecorder`` is an observer that writes each row (time, then the values)
into a file it reserves at the start (``posix_fallocate``, so a full disk is
found before the first step), through a memory-mapped window of
``WINDOW_ROWS`` rows that moves along the file.  The row count in the header
is updated with every row, and the pages belong to the kernel's page cache:
whatever kills the process, another process reads every row written so far
(``RecordedBlock``).  Peak memory is one window, whatever the duration.

Layout: a header page (magic, column count, row count, data offset, the
column names as JSON), then rows of ``1 + columns`` float64 values, all
little-endian (the machine's order, which ``observe`` writes: checked at import).
"""
from __future__ import annotations

import ctypes
import json
import mmap
import os
import struct
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Sequence

import numpy as np

from cosim.errors import CosimError, ResultsNotWritten
from cosim.master.series import CHUNK_ROWS

if TYPE_CHECKING:                  # the worker records without pandas; the supervisor reads the rows as frames
    import pandas as pd

MAGIC = b"COSIMBK1"
_HEADER = struct.Struct("<8sqqqq")         # magic, columns, rows, data offset, names length
_ROWS_AT = 16                               # byte offset of the row count
WINDOW_ROWS = 4096
if sys.byteorder != "little":                   # observe writes native values into a little-endian file
    raise ImportError("cosim.master.block_recorder writes little-endian blocks: this machine is big-endian")


def _page_multiple(size: int) -> int:
    return -(-size // mmap.PAGESIZE) * mmap.PAGESIZE


def _address(memory: mmap.mmap) -> int:
    """Where ``memory`` is mapped (the ctypes view that tells it is dropped at once: the map can close)."""
    anchor = ctypes.c_char.from_buffer(memory)
    address = ctypes.addressof(anchor)
    del anchor
    return address


class BlockRecorder:
    """An observer that writes every communication point to ``path`` (see the module's docstring)."""

    def __init__(self, path: Path, expected_rows: int = WINDOW_ROWS) -> None:
        self.path = Path(path)
        self.expected_rows = max(1, int(expected_rows))
        self.columns: tuple[str, ...] = ()
        self._fd: int | None = None
        self._count = 0

    # -- observer ----------------------------------------------------------------------
    def start(self, columns: Sequence[str]) -> None:
        self.columns = tuple(columns)
        names = json.dumps(list(self.columns)).encode("utf-8")
        self._width = 1 + len(self.columns)
        self._offset = _page_multiple(_HEADER.size + len(names))
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        self._reserved_rows = 0
        try:
            self._reserve(self.expected_rows)
            os.pwrite(self._fd, _HEADER.pack(MAGIC, len(self.columns), 0, self._offset, len(names)) + names, 0)
            self._header = mmap.mmap(self._fd, mmap.PAGESIZE)
            self._header_words = memoryview(self._header).cast("q")        # the row count is word _ROWS_AT / 8
            self._count_address = _address(self._header) + _ROWS_AT
            self._window_start = 0
            self._viewed: np.ndarray | None = None                        # the row whose view is cached
            self._map_window()
        except BaseException:
            self._close()                       # finish() has nothing to release then
            raise

    def observe(self, time: float, values: np.ndarray) -> None:
        """The row goes into the mapped window, then the row count into the header: a reader (or whoever
        reads the file after this process is killed) sees only complete rows.  Plain memoryview stores:
        a third of what NumPy's indexing costs per row."""
        first = self._next_index() * self._width
        cells = self._cells
        cells[first] = time
        cells[first + 1:first + self._width] = self._view if values is self._viewed else self._view_of(values)
        self._count += 1
        self._header_words[_ROWS_AT // 8] = self._count

    def observe_rows(self, times: np.ndarray, rows: np.ndarray) -> None:
        """Several communication points at once, each written as ``observe`` writes it (its count after it)."""
        for time, values in zip(times.tolist(), rows):
            self.observe(time, values)

    def _view_of(self, values: np.ndarray) -> memoryview:
        """``values`` as float64 cells; kept for the next row when it is the execution's row (a float64 array
        observed again and again), a copy otherwise."""
        if isinstance(values, np.ndarray) and values.dtype == np.float64 and values.flags.c_contiguous:
            self._viewed, self._view = values, memoryview(values).cast("B").cast("d")
            return self._view
        return memoryview(np.array(values, dtype=np.float64)).cast("B").cast("d")

    def finish(self) -> None:
        if self._fd is None:
            return
        try:
            os.ftruncate(self._fd, self._offset + self._count * self._width * 8)   # the unused reserve goes
        finally:
            self._close()

    def _close(self) -> None:
        """Every mapping released and the file closed, as far as they were made."""
        if hasattr(self, "_window"):
            self._release_window()
        if hasattr(self, "_header"):
            self._header_words.release()
            self._header.close()
            del self._header
        os.close(self._fd)
        self._fd = None

    @property
    def rows(self) -> int:
        return self._count

    # -- rows written in C (the compiled step loop, ``kernel/steps.py``) ------------------
    def row_window(self) -> tuple[int, int, int, int]:
        """Where the next rows go: the address of the next row's first cell, how many rows fit before the
        window moves, the address of the header's row count, and the count now.  The writer writes each row
        whole, then the count (as ``observe`` does), and tells ``rows_added``; the addresses hold until then."""
        index = self._next_index()
        return (self._window_address + index * self._width * 8, self._window_rows - index, self._count_address,
                self._count)

    def rows_added(self, rows: int) -> None:
        self._count += rows

    def _next_index(self) -> int:
        """The next row's index in the window, which moves on when it is full (or grows over rows reserved for it
        now, where the file had room for fewer rows than a window)."""
        if self._count - self._window_start == self._window_rows:
            if self._window_rows == WINDOW_ROWS:
                self._window_start += WINDOW_ROWS
            self._map_window()
        return self._count - self._window_start

    # -- the file ----------------------------------------------------------------------
    def _reserve(self, rows: int) -> None:
        """Room in the file for ``rows`` rows (a whole number of pages); a full disk is ResultsNotWritten."""
        size = self._offset + _page_multiple(rows * self._width * 8)
        try:
            os.posix_fallocate(self._fd, 0, size)
        except OSError as exc:
            raise ResultsNotWritten(f"cannot reserve {size / 2**20:.1f} MiB for the results in {self.path.parent}: "
                                    f"{exc.strerror}") from None
        self._reserved_rows = max(self._reserved_rows, (size - self._offset) // (self._width * 8))

    def _map_window(self) -> None:
        """Map the window that starts at ``_window_start`` (a multiple of ``WINDOW_ROWS``, so at a page), over the
        rows reserved for it: a whole window once the file has room for it, reserved a window at a time past the
        expected rows."""
        if hasattr(self, "_window"):
            self._release_window()
        if self._reserved_rows <= self._count:
            self._reserve(self._window_start + WINDOW_ROWS)
        self._window_rows = min(WINDOW_ROWS, self._reserved_rows - self._window_start)
        start = self._offset + self._window_start * self._width * 8   # a page: 4096 rows of 8-byte cells
        self._window = mmap.mmap(self._fd, _page_multiple(self._window_rows * self._width * 8), offset=start)
        self._window_address = _address(self._window)
        self._cells = memoryview(self._window).cast("d")              # the window's rows, flat

    def _release_window(self) -> None:
        self._cells.release()
        self._window.close()
        del self._window


class RecordedBlock:
    """Reads a block that a ``BlockRecorder`` wrote (or is writing, or was writing when its process died).

    A ``TimeSeries`` (``series.py``): its rows are read a chunk at a time.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        with open(self.path, "rb") as file:
            header = file.read(_HEADER.size)
            if len(header) < _HEADER.size:
                raise CosimError(f"{self.path}: not a results block (too short)")
            magic, columns, rows, self._offset, names_length = _HEADER.unpack(header)
            if magic != MAGIC:
                raise CosimError(f"{self.path}: not a results block")
            self.columns: tuple[str, ...] = ("time", *json.loads(file.read(names_length)))
        self._width = 1 + columns
        complete_rows = max(0, (self.path.stat().st_size - self._offset) // (self._width * 8))
        self.rows = min(rows, complete_rows)

    def chunks(self, rows: int = CHUNK_ROWS) -> Iterator[pd.DataFrame]:
        import pandas as pd

        for first in range(0, self.rows, rows):
            count = min(rows, self.rows - first)
            data = np.fromfile(self.path, dtype="<f8", count=count * self._width,
                               offset=self._offset + first * self._width * 8).reshape(count, self._width)
            yield pd.DataFrame(data, columns=list(self.columns), index=pd.RangeIndex(first, first + count))

    def to_dataframe(self) -> pd.DataFrame:
        import pandas as pd

        frames = list(self.chunks())
        return pd.concat(frames) if frames else pd.DataFrame(columns=list(self.columns))
