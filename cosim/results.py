"""Writing a run's files atomically: a reader never sees half a file.

Each file is written to a temporary name in the same folder and renamed into
place.  ``run.json`` says whether the run is complete or partial (diverged,
failed or interrupted) and why; a partial run's other files hold what was
computed up to that point.
"""
from __future__ import annotations

import csv
import json
import os
import tempfile
from pathlib import Path
from typing import IO, Any, Callable, Iterable, Mapping

import numpy as np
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
    (``repr`` of a float is ``format_float``'s text, ``nan`` included), a tenth of its time: pandas calls the
    formatter once per value through its own machinery."""
    if header:
        csv.writer(file, lineterminator="\n").writerow(frame.columns)
    file.write("".join([",".join(map(float.__repr__, row)) + "\n" for row in frame.to_numpy().tolist()]))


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
