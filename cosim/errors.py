"""Errors a user can act on; the CLI prints them without a traceback (exit 2)."""
from __future__ import annotations

import difflib
from typing import Iterable, Sequence


class CosimError(Exception):
    """Base class of every error that the CLI reports as a message.

    Every one pickles as itself, with its message, exit code and facts (a divergence's time and signal, a scenario
    error's key), whatever its ``__init__`` takes: a run's result carries its error home from a worker process, a
    case process or a Dask worker unchanged."""

    exit_code = 2

    def __reduce__(self):
        return _rebuilt, (type(self), self.args, self.__dict__)

    def detached(self) -> CosimError:
        """The error as data (a run's result holds it): its traceback and the exceptions it was raised from let go.
        Its message says the cause already, and a process may pickle the chain too (Dask's tblib does), which a
        parser's error among it cannot survive (lxml's error log does not pickle)."""
        self.__traceback__ = self.__context__ = self.__cause__ = None
        return self


def _rebuilt(kind: type, args: tuple, state: dict) -> CosimError:
    """An error as it was pickled: its class, its message (``args``) and its attributes, without its ``__init__``."""
    error = kind.__new__(kind)
    Exception.__init__(error, *args)
    error.__dict__.update(state)
    return error


class ScenarioError(CosimError):
    """A scenario file is wrong: names the file, the key, the value and what was expected."""

    def __init__(self, file: str, key: str, message: str, line: int | None = None, column: int | None = None) -> None:
        self.file, self.key, self.message, self.line, self.column = file, key, message, line, column
        where = f"line {line}, column {column}: " if line is not None else ""
        super().__init__(f"{file}: {where}{key}: {message}" if key else f"{file}: {where}{message}")

    def located(self, line: int, column: int) -> "ScenarioError":
        return ScenarioError(self.file, self.key, self.message, line, column)


class FmuError(CosimError):
    """An FMU is missing, invalid, or failed a call."""


class SimulationDiverged(CosimError):
    """A run produced non-finite or runaway values; the results so far are kept."""

    exit_code = 3

    def __init__(self, time: float, signal: str, value: float, limit: float) -> None:
        self.time, self.signal, self.value, self.limit = time, signal, value, limit
        super().__init__(f"simulation diverged at t = {time:.6g} s: {signal} = {value:.6g} "
                         f"(|value| > {limit:g} or not finite)")


class RunInterrupted(CosimError):
    """The run was stopped by SIGINT (exit 130) or SIGTERM (exit 143); the results so far are kept."""

    exit_code = 130

    def __init__(self, message: str, exit_code: int = 130) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class RunCrashed(CosimError):
    """The worker that ran the co-simulation died or hung; the rows it recorded are kept."""

    exit_code = 3


class ResultsNotWritten(CosimError):
    """The results could not be written (a full disk, a file size limit): exit 3, and no file says complete."""

    exit_code = 3


#: a message lists at most this many cases by name, then how many more
LISTED = 10


def listed(names: Sequence[str], most: int = LISTED) -> str:
    """``a, b, c`` or, past ``most`` names, ``a, ..., j and 9990 more``: a message names a few of many."""
    shown = ", ".join(names[:most])
    return shown if len(names) <= most else f"{shown} and {len(names) - most} more"


def close_matches(name: str, names: Iterable[str]) -> str:
    """``"; did you mean a, b?"`` with up to three names closest to ``name``, or nothing when none is close.

    Names that ``name`` begins (``x.pos`` for ``x.position``) come first, then difflib's closest, both
    compared without case: a truncated or mis-cased name is the commonest slip.
    """
    names = list(dict.fromkeys(names))
    lowered: dict[str, str] = {}
    for n in names:
        lowered.setdefault(n.lower(), n)
    key = name.lower()
    begun = sorted((n for n in names if n.lower().startswith(key) and n != name), key=len)
    similar = [lowered[n] for n in difflib.get_close_matches(key, list(lowered), n=3)]
    close = list(dict.fromkeys(begun[:3] + similar))[:3] if key else []
    return f"; did you mean {', '.join(close)}?" if close else ""
