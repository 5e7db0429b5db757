"""The signal readers: a ``kind`` and its keys (``SIGNAL_KEYS``, which the JSON Schema uses too) into a ``Signal``."""
from __future__ import annotations

from cosim.input_limits import excerpt
from cosim.models.ranges import FRACTION, NON_NEGATIVE, POSITIVE, Range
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
from cosim.scenario.csv_tables import TableError, missing_column, read_csv_table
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
#: (kind, key) -> the key's valid values, where not every finite number is (the readers check with it)
SIGNAL_RANGES: dict[tuple[str, str], Range] = {
    ("step", "time"): NON_NEGATIVE, ("ramp", "start_time"): NON_NEGATIVE, ("square", "period"): POSITIVE,
    ("square", "duty"): FRACTION, ("triangle", "period"): POSITIVE, ("chirp", "f0"): NON_NEGATIVE,
    ("chirp", "f1"): NON_NEGATIVE, ("chirp", "sweep_time"): POSITIVE, ("noise", "std"): NON_NEGATIVE,
    ("noise", "sample_time"): POSITIVE,
}


def read_signal(r: Reader) -> Signal:
    """The signal in the mapping ``r`` reads: its ``kind`` and that kind's keys."""
    kind = r.string("kind", SIGNAL_KINDS)
    try:
        return _SIGNALS[kind](r)
    except ValueError as exc:          # the signal's own checks (a table's times, ...)
        r.fail(str(exc))


def _number(r: Reader, kind: str, name: str, default: float | None = None) -> float:
    return r.number(name, default, valid=SIGNAL_RANGES[kind, name])


def _constant(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["constant"])
    return Constant(r.number("value"))


def _step(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["step"])
    return Step(_number(r, "step", "time"), r.number("before", 0.0), r.number("after"))


def _ramp(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["ramp"])
    return Ramp(r.number("slope"), _number(r, "ramp", "start_time", 0.0), r.number("initial", 0.0))


def _sinusoid(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["sine"])
    make = Sinusoid if r.data["kind"] == "sine" else cosine
    return make(r.number("amplitude"), r.number("angular_frequency"), r.number("phase", 0.0), r.number("offset", 0.0))


def _square(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["square"])
    return Square(r.number("amplitude"), _number(r, "square", "period"), _number(r, "square", "duty", 0.5),
                  r.number("offset", 0.0), r.number("delay", 0.0))


def _triangle(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["triangle"])
    return Triangle(r.number("amplitude"), _number(r, "triangle", "period"), r.number("offset", 0.0),
                    r.number("delay", 0.0))


def _chirp(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["chirp"])
    return Chirp(r.number("amplitude"), _number(r, "chirp", "f0"), _number(r, "chirp", "f1"),
                 _number(r, "chirp", "sweep_time"), r.number("phase", 0.0), r.number("offset", 0.0))


def _points(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["points"])
    points = r.data.get("points")
    if (not isinstance(points, list) or not points or not all(
            isinstance(p, list) and len(p) == 2 and all(is_number(v) for v in p) for p in points)):
        r.fail(f"expected a list of [time, value] pairs of numbers, found {describe(points)}", "points")
    return Table(tuple(float(p[0]) for p in points), tuple(float(p[1]) for p in points),
                 r.string("interpolation", ("linear", "previous"), "linear"))


def _table(r: Reader) -> Signal:
    """A column of a CSV file (path relative to the scenario file): a ``time`` column and value columns, read by
    ``csv_tables`` (a regular file within the table limit)."""
    import pandas as pd

    r.check_keys(SIGNAL_KEYS["table"])
    name = r.text("file")
    if not name:
        r.fail("required key is missing (expected the path of a CSV file)", "file")
    path = r.path.parent / name
    column = r.text("column")
    if not column:
        r.fail("required key is missing (expected a column name of the CSV file)", "column")
    try:
        frame = read_csv_table(path)
    except TableError as exc:
        r.fail(str(exc), "file")
    for needed in ("time", column):
        problem = missing_column(path, frame, needed)
        if problem:
            r.fail(problem, "column" if needed == column else "file")
    try:
        times = pd.to_numeric(frame["time"]).astype(float)
        values = pd.to_numeric(frame[column]).astype(float)
    except (ValueError, TypeError) as exc:
        r.fail(f"{path}: columns 'time' and {column!r} must hold numbers: {excerpt(str(exc))}", "file")
    try:
        return Table(tuple(times), tuple(values), r.string("interpolation", ("linear", "previous"), "linear"))
    except ValueError as exc:
        r.fail(f"{path}: {exc}", "file")


def _noise(r: Reader) -> Signal:
    r.check_keys(SIGNAL_KEYS["noise"])
    seed = r.data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        r.fail(f"expected a whole number >= 0, found {describe(seed)}", "seed")
    return Noise(_number(r, "noise", "std"), _number(r, "noise", "sample_time"), seed, r.number("mean", 0.0))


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
