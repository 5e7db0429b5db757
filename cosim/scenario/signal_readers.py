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
    TextSteps,
    Triangle,
    cosine,
    time_order_problem,
)
from cosim.scenario.csv_tables import TableError, column_values, missing_column, read_csv_table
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
    "points": ("kind", "points", "interpolation", "breakpoints"),
    "table": ("kind", "file", "column", "interpolation", "breakpoints"),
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


def read_signal(r: Reader, texts: bool = False) -> Signal | TextSteps:
    """The signal in the mapping ``r`` reads: its ``kind`` and that kind's keys.  ``texts``: whether a table of
    texts (``TextSteps``: ``points`` with text values, a ``table`` column that is neither numbers nor
    true/false) may stand here: a system's source may feed a String input with one, a reference may not."""
    kind = r.string("kind", SIGNAL_KINDS)
    try:
        signal = _SIGNALS[kind](r)
    except ValueError as exc:          # the signal's own checks (a table's times, ...)
        r.fail(str(exc))
    if isinstance(signal, TextSteps) and not texts:
        first = next((text for text in signal.texts if not _reads_as_number(text)), signal.texts[0])
        held = "these points hold" if kind == "points" else "this column holds"
        r.fail(f"{held} texts ({excerpt(repr(first))} is no number); numbers are expected here (only a system's "
               f"source to a String input takes texts)", "points" if kind == "points" else "column")
    return signal


def _reads_as_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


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


def _points(r: Reader) -> Signal | TextSteps:
    """[time, value] pairs: numbers, or texts held from their times (``TextSteps``)."""
    r.check_keys(SIGNAL_KEYS["points"])
    points = r.data.get("points")
    pairs = isinstance(points, list) and points and all(isinstance(p, list) and len(p) == 2 and is_number(p[0])
                                                         for p in points)
    numbers = pairs and all(is_number(p[1]) for p in points)
    if not numbers and not (pairs and all(isinstance(p[1], str) for p in points)):
        r.fail(f"expected a list of [time, value] pairs, each value a number (or each a text, for a String input), "
               f"found {describe(points)}", "points")
    times = tuple(float(p[0]) for p in points)
    problem = time_order_problem(times, row="point")
    if problem:
        r.fail(problem, "points")
    if not numbers:
        _held(r)
        _lands_on(r)                  # a text lands where it changes, whatever is asked
        return TextSteps(times, tuple(p[1] for p in points))
    return Table(times, tuple(float(p[1]) for p in points), r.string("interpolation", ("linear", "previous"), "linear"),
                 _lands_on(r))


def _lands_on(r: Reader) -> str:
    """Where the master lands a communication point: each row's time (``rows``), or only where the value jumps
    (``jumps``: as FMPy lands them)."""
    return r.string("breakpoints", ("rows", "jumps"), "rows")


def _held(r: Reader) -> None:
    """Texts and true/false are held from their times: a table of them takes no linear interpolation."""
    if r.data.get("interpolation", "previous") != "previous":
        r.fail(f"texts and true/false values are held from their times: expected previous, found "
               f"{describe(r.data['interpolation'])}", "interpolation")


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
        times = tuple(pd.to_numeric(frame["time"]).astype(float))
    except (ValueError, TypeError) as exc:
        r.fail(f"{path}: column 'time' must hold numbers: {excerpt(str(exc))}", "file")
    problem = time_order_problem(times, first=2, row="row")     # the header is row 1, as an editor counts
    if problem:
        r.fail(f"{path}: {problem}", "file")
    kind, values = column_values(frame[column])
    try:
        if kind == "text":
            _held(r)
            _lands_on(r)              # a text lands where it changes, whatever is asked
            return TextSteps(times, values)
        if kind == "boolean":
            _held(r)
        default = "previous" if kind == "boolean" else "linear"
        return Table(times, values, r.string("interpolation", ("linear", "previous"), default), _lands_on(r))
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
