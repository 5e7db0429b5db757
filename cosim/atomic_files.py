"""Writing a run's files atomically: a reader never sees half a file.

Each file is written to a temporary name in the same folder and renamed into
place.  ``run.json`` says whether the run is complete or partial (diverged,
failed or interrupted) and why; a partial run's other files hold what was
computed up to that point.
"""
from __future__ import annotations

import csv
import functools
import json
import os
import tempfile
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Callable, Iterable, Mapping

import numpy as np

if TYPE_CHECKING:                  # imported where a frame is written: the folder of a run needs umask, not pandas
    import pandas as pd


def write_atomically(path: Path, write: Callable[[Path], None]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~umask())      # mkstemp creates 0600; a result file is as readable as any
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def umask() -> int:
    """The process's umask (reading it means setting it: set back at once)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json(path: Path, data: Any) -> Path:
    return write_atomically(path, lambda p: p.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n"))


def format_float(value: float) -> str:
    """The shortest text that reads back as the same float: Python's repr (``0.1``, where ``%.17g`` writes
    ``0.10000000000000001``), ``nan``, ``inf``.  Every CSV the project writes formats its floats with this."""
    return repr(float(value))


def write_csv(path: Path, frame: pd.DataFrame) -> Path:
    """Floats as ``format_float`` writes them (pandas reads each back bit for bit); NaN as ``nan``, so a computed
    NaN is not an empty cell (pandas reads both back as NaN); a missing text (a complete run's reason) stays
    empty."""
    return write_csv_chunks(path, [frame])


def _csv_ready(frame: pd.DataFrame) -> pd.DataFrame:
    import pandas as pd

    text = [c for c in frame.columns if not pd.api.types.is_numeric_dtype(frame[c])]
    if text:
        frame = frame.assign(**{c: frame[c].astype(object).where(frame[c].notna(), "") for c in text})
    return frame


def write_csv_chunks(path: Path, chunks: Iterable[pd.DataFrame]) -> Path:
    """``write_csv`` of the rows of ``chunks`` (frames with the same columns), one chunk in memory at a time:
    the file is byte for byte the one ``write_csv`` writes of them all."""
    def write(p: Path) -> None:
        with open(p, "w", newline="", encoding="utf-8") as file:
            for k, chunk in enumerate(chunks):
                if _all_floats(chunk):
                    _write_floats(file, chunk, header=k == 0)
                else:
                    _csv_ready(chunk).to_csv(file, index=False, header=k == 0, float_format=format_float,
                                             na_rep="nan")

    return write_atomically(path, write)


def _all_floats(frame: pd.DataFrame) -> bool:
    return len(frame) > 0 and all(isinstance(c, str) for c in frame.columns) \
        and all(dtype == np.float64 for dtype in frame.dtypes)


def _write_floats(file: IO[str], frame: pd.DataFrame, header: bool) -> None:
    """A frame of float64 columns as pandas' ``to_csv`` writes it with ``format_float`` and ``na_rep="nan"``
    (``repr`` of a float is ``format_float``'s text, ``nan`` included), the same bytes: pandas calls the formatter
    once per value through its own machinery, ten times as long as joining the ``repr``s, which ``float_rows``
    cuts to a third."""
    if header:
        csv.writer(file, lineterminator="\n").writerow(frame.columns)
    file.write(float_rows(frame.to_numpy()))


ARROW_FROM = 64


def float_rows(values: np.ndarray) -> str:
    """The rows of a 2-D float64 array as CSV lines, each value as ``repr`` writes it (``format_float``).

    ``repr`` costs about 0.6 us a value (0.4 s for a 10 s run's 650,000).  Arrow's cast to text is C++ and gives
    the same shortest digits, which read back bit for bit, laid out as ``repr`` lays them out for
    1e-4 <= |x| < 1e9 (decimals; ``repr`` adds ``.0`` to a whole number: added here), for 0, inf and nan; the few
    values outside that range (``repr`` and Arrow switch to exponents at other magnitudes) are ``repr``'s.  Arrow
    is used only if its text is ``repr``'s at the edges of that range (``_arrow_writes_repr``), and for at least
    ``ARROW_FROM`` values (below, its fixed cost of about 0.1 ms a call is more than the ``repr``s')."""
    values = np.asarray(values, dtype=np.float64)
    return _arrow_rows(values) if values.size >= ARROW_FROM and _arrow_writes_repr() else _repr_rows(values)


def _repr_rows(values: np.ndarray) -> str:
    return "".join([",".join(map(float.__repr__, row)) + "\n" for row in values.tolist()])


def _arrow_rows(values: np.ndarray) -> str:
    import pyarrow as pa
    import pyarrow.compute as pc

    flat = np.ascontiguousarray(values).ravel()
    texts = pa.large_string()                                  # 64-bit offsets: a chunk of any size
    text = pc.cast(pa.array(flat), texts)
    size = np.abs(flat)
    other = ((size < 1e-4) & (size != 0)) | ((size >= 1e9) & (size != np.inf))
    with np.errstate(invalid="ignore"):                                # trunc of inf and nan
        whole = (flat == np.trunc(flat)) & (size != np.inf) & ~other
    if whole.any():
        text = pc.if_else(pa.array(whole), pc.binary_join_element_wise(text, pa.scalar(".0", texts), pa.scalar("", texts)), text)
    if other.any():
        text = pc.replace_with_mask(text, pa.array(other),
                                    pa.array(map(float.__repr__, flat[other].tolist()), texts))
    _, offsets_buffer, data_buffer = text.buffers()
    offsets = np.frombuffer(offsets_buffer, np.int64, len(flat) + 1, offset=text.offset * 8)
    data = np.frombuffer(data_buffer, np.uint8, offsets[-1] - offsets[0], offset=offsets[0])
    ends = offsets[1:] - offsets[0] + np.arange(1, len(flat) + 1)       # one past each value's separator
    out = np.empty(len(data) + len(flat), np.uint8)
    is_text = np.ones(len(out), bool)
    is_text[ends - 1] = False
    out[is_text] = data
    separators = np.full(values.shape, ord(","), np.uint8)
    separators[:, -1] = ord("\n")
    out[ends - 1] = separators.ravel()
    return out.tobytes().decode("ascii")


#: values at the edges of the range where ``float_rows`` takes Arrow's text, and beyond
_EDGES = np.array([[1e-4, -1e-4, 0.00010000000000000002, 9.999999999999999e-05, 999999999.9999999, 1e9,
                    -999999999.9999999, 123456789.0, 1.0, 0.0, -0.0, 0.1, 0.30000000000000004, 2.5e-3,
                    1e-5, 1.5e300, np.inf, -np.inf, np.nan]])


@functools.cache
def _arrow_writes_repr() -> bool:
    """Whether ``_arrow_rows`` writes ``repr``'s text at ``_EDGES`` with this pyarrow (checked once a process)."""
    return _arrow_rows(_EDGES) == _repr_rows(_EDGES)


def write_parquet_chunks(path: Path, chunks: Iterable[pd.DataFrame], units: Mapping[str, str] | None = None) -> Path:
    """The rows as Parquet (pyarrow), one row group per chunk: a time series of any length in bounded memory.

    ``units``: column -> unit, written as each field's metadata ``unit`` (a column not named has none)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    def write(p: Path) -> None:
        writer = None
        try:
            for chunk in chunks:
                table = pa.Table.from_pandas(chunk, preserve_index=False)
                if writer is None:
                    schema = pa.schema([f.with_metadata({"unit": units[f.name]}) if f.name in (units or {}) else f
                                        for f in table.schema], metadata=table.schema.metadata)
                    writer = pq.ParquetWriter(p, schema)
                writer.write_table(table.cast(schema))
        finally:
            if writer is not None:
                writer.close()

    return write_atomically(path, write)
