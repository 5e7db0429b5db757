"""A CSV table as an input: read safely and named well in every error.

Every table cosim reads (a ``table`` signal's file, a command's input file, a fit's measurements) comes through
``read_csv_table``: a regular file within ``input_limits``' ``table_bytes`` (a FIFO or a device is refused, not
waited on or read for ever), at most ``MAX_TABLE_ROWS`` rows, parsed by pandas from the bytes read.  A problem is a
``TableError`` whose message names what is wrong and quotes the file only by short excerpts (a header of the whole
environment is cut).  pandas is imported here, not by the scenario reader: a scenario without a table loads
without it (0.4 s).
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from cosim.errors import CosimError, close_matches
from cosim.input_limits import InputRefused, excerpt, read_bounded

if TYPE_CHECKING:
    import pandas as pd

MAX_TABLE_ROWS = 10_000_000


class TableError(CosimError):
    """What is wrong with a table, without its path: the caller names the file and the key."""


def read_csv_table(path: Path) -> pd.DataFrame:
    """The table in the CSV file ``path``, with a header row; a TableError says why it cannot be read."""
    import pandas as pd

    try:
        data = read_bounded(path, "table_bytes")
    except FileNotFoundError:
        raise TableError(f"CSV file {path} not found") from None
    except InputRefused as exc:
        raise TableError(f"CSV file {path} {exc.reason}") from None
    except OSError as exc:
        raise TableError(f"cannot read CSV file {path}: {exc.strerror or exc}") from None
    try:
        # only an empty cell is missing: "NA" or "null" in a text column is that text
        frame = pd.read_csv(io.BytesIO(data), nrows=MAX_TABLE_ROWS + 1, keep_default_na=False, na_values=[""])
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise TableError(f"cannot read CSV file {path}: {excerpt(' '.join(str(exc).split()))}") from None
    if len(frame) > MAX_TABLE_ROWS:
        raise TableError(f"{path} has more than {MAX_TABLE_ROWS} rows")
    return frame


def column_values(column: pd.Series) -> tuple[str, tuple]:
    """A column's kind and values: ``number`` (floats), ``boolean`` (true/false in any case, or pandas' booleans,
    as 1.0 and 0.0) or ``text`` (each cell's text, an empty cell ""), whichever fits every cell."""
    import pandas as pd

    if column.dtype == bool:
        return "boolean", tuple(float(v) for v in column)
    try:
        return "number", tuple(pd.to_numeric(column).astype(float))
    except (ValueError, TypeError):
        pass
    texts = tuple("" if isinstance(v, float) and v != v else str(v) for v in column)     # NaN: an empty cell
    try:                      # what pandas leaves as text but Python reads as a number: "nan", "inf" (refused later)
        return "number", tuple(float(t) for t in texts)
    except ValueError:
        pass
    if all(t.strip().lower() in ("true", "false") for t in texts):
        return "boolean", tuple(float(t.strip().lower() == "true") for t in texts)
    return "text", texts


def missing_column(path: Path, frame: pd.DataFrame, needed: str) -> str | None:
    """Why ``frame`` (read from ``path``) has no column ``needed``, or None: its columns quoted by excerpt, the
    closest first."""
    if needed in frame.columns:
        return None
    names = [str(c) for c in frame.columns]
    return (f"{path} has no column {excerpt(needed)!r} (columns: {excerpt(', '.join(names))})"
            f"{close_matches(needed, _short(names))}")


def _short(names: Sequence[str]) -> list[str]:
    """The names a "did you mean" offers: each an excerpt, so a header made of the whole environment stays short."""
    return [excerpt(name, 40) for name in names[:1000]]
