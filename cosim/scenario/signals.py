"""The signal readers: a ``kind`` and its keys (``SIGNAL_KEYS``, which the JSON Schema uses too) into a ``Signal``."""
from __future__ import annotations

import pandas as pd

from cosim.errors import close_matches
from cosim.models.signals import (
    Chirp,
    Constant,
    Noise,
    Product,
    Ramp,
    Signal,
    Sinusoid,
    Square,
    Step,
    Sum,
    Table,
    Triangle,
    cosine,
)
from cosim.scenario.reader import Reader, describe, is_number

SIGNAL_KEYS: dict[str, tuple[str, ...]] = {
    "constant": ("kind", "value"),
    "step": ("kind", "time", "before", "after"),
    "ramp": ("kind", "slope", "start_time", "initial"),
    "sine": ("kind", "amplitude", "angular_frequency", "phase", "offset"),
    "cosine": ("kind", "amplitude", "angular_frequency", "phase", "offset"),
    "square": ("kind", "amplitude", "period", "duty", "offset", "delay"),
    "triangle": ("kind", "amplitude", "period", "offset", "delay"),
    "chirp": ("kind", "amplitude", "f0", "f1", "sweep_time", "phase", "offset"),
    "points": ("kind", "points", "interpolation"),
    "table": ("kind", "file", "column", "interpolation"),
    "noise": ("kind", "std", "sample_time", "seed", "mean"),
    "sum": ("kind", "terms"),
    "product": ("kind", "factors"),
}
SIGNAL_KINDS = tuple(SIGNAL_KEYS)
MAX_TABLE_ROWS = 10_000_000


def read_signal(r: Reader) -> Signal:
    """The signal in the mapping ``r`` reads: its ``kind`` and that kind's keys."""
    kind = r.string("kind", SIGNAL_KINDS)
    try:
        return _SIGNALS[kind](r)
    except ValueError as exc:          # the signal's own checks (a table's times, ...)
        r.fail(str(exc))


def _constant(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["constant"])
    return Constant(r.number("value"))


def _step(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["step"])
    return Step(r.number("time", minimum=0.0), r.number("before", 0.0), r.number("after"))


def _ramp(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["ramp"])
    return Ramp(r.number("slope"), r.number("start_time", 0.0, minimum=0.0), r.number("initial", 0.0))


def _sinusoid(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["sine"])
    make = Sinusoid if r.data["kind"] == "sine" else cosine
    return make(r.number("amplitude"), r.number("angular_frequency"), r.number("phase", 0.0), r.number("offset", 0.0))


def _square(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["square"])
    duty = r.number("duty", 0.5, positive=True)
    if duty >= 1.0:
        r.fail(f"expected a number between 0 and 1, found {duty:g}", "duty")
    return Square(r.number("amplitude"), r.number("period", positive=True), duty, r.number("offset", 0.0),
                  r.number("delay", 0.0))


def _triangle(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["triangle"])
    return Triangle(r.number("amplitude"), r.number("period", positive=True), r.number("offset", 0.0),
                    r.number("delay", 0.0))


def _chirp(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["chirp"])
    return Chirp(r.number("amplitude"), r.number("f0", minimum=0.0), r.number("f1", minimum=0.0),
                 r.number("sweep_time", positive=True), r.number("phase", 0.0), r.number("offset", 0.0))


def _points(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["points"])
    points = r.data.get("points")
    if (not isinstance(points, list) or not points or not all(
            isinstance(p, list) and len(p) == 2 and all(is_number(v) for v in p) for p in points)):
        r.fail(f"expected a list of [time, value] pairs of numbers, found {describe(points)}", "points")
    return Table(tuple(float(p[0]) for p in points), tuple(float(p[1]) for p in points),
                 r.string("interpolation", ("linear", "previous"), "linear"))


def _table(r: Reader) -> Signal:
    """A column of a CSV file (path relative to the scenario file): a ``time`` column and value columns."""
    r.check_keys(SIGNAL_KEYS["table"])
    name = r.text("file")
    if not name:
        r.fail("required key is missing (expected the path of a CSV file)", "file")
    path = r.path.parent / name
    column = r.text("column")
    if not column:
        r.fail("required key is missing (expected a column name of the CSV file)", "column")
    try:
        frame = pd.read_csv(path, nrows=MAX_TABLE_ROWS + 1)
    except FileNotFoundError:
        r.fail(f"CSV file {path} not found", "file")
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        r.fail(f"cannot read CSV file {path}: {exc}", "file")
    if len(frame) > MAX_TABLE_ROWS:
        r.fail(f"{path} has more than {MAX_TABLE_ROWS} rows", "file")
    for needed in ("time", column):
        if needed not in frame.columns:
            names = list(map(str, frame.columns))
            r.fail(f"{path} has no column {needed!r} (columns: {', '.join(names)}){close_matches(needed, names)}",
                   "column" if needed == column else "file")
    try:
        times = pd.to_numeric(frame["time"]).astype(float)
        values = pd.to_numeric(frame[column]).astype(float)
    except (ValueError, TypeError) as exc:
        r.fail(f"{path}: columns 'time' and {column!r} must hold numbers: {exc}", "file")
    try:
        return Table(tuple(times), tuple(values), r.string("interpolation", ("linear", "previous"), "linear"))
    except ValueError as exc:
        r.fail(f"{path}: {exc}", "file")


def _noise(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["noise"])
    seed = r.data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        r.fail(f"expected a whole number >= 0, found {describe(seed)}", "seed")
    return Noise(r.number("std", minimum=0.0), r.number("sample_time", positive=True), seed, r.number("mean", 0.0))


def _combination(r: Reader) -> Signal:
    key = "terms" if r.data["kind"] == "sum" else "factors"
    r.check_keys(SIGNAL_KEYS[r.data["kind"]])
    parts = r.data.get(key)
    if not isinstance(parts, list) or not parts:
        r.fail(f"expected a list of signal mappings, found {describe(parts)}", key)
    signals = tuple(read_signal(r.at(part, f"{r.key(key)}[{i}]")) for i, part in enumerate(parts))
    return Sum(signals) if key == "terms" else Product(signals)


_SIGNALS = {"constant": _constant, "step": _step, "ramp": _ramp, "sine": _sinusoid, "cosine": _sinusoid,
            "square": _square, "triangle": _triangle, "chirp": _chirp, "points": _points, "table": _table,
            "noise": _noise, "sum": _combination, "product": _combination}
