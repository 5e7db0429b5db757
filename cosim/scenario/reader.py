"""Typed access to a scenario file's mappings, with errors that name the file, the sweep case and the key path."""
from __future__ import annotations

import difflib
import math
import reprlib
from pathlib import Path
from typing import Any

from cosim.errors import ScenarioError
from cosim.models.ranges import NON_NEGATIVE, POSITIVE, Range


class Reader:
    """One mapping of a scenario file: ``path`` is the file, ``case`` the sweep case it is read for (or None),
    ``key_path`` where the mapping stands in the file (``references.x.terms[1]``)."""

    def __init__(self, path: Path, data: Any, key_path: str = "", case: str | None = None) -> None:
        self.path, self.key_path, self.case = Path(path), key_path, case
        if not isinstance(data, dict):
            self.fail(f"expected a mapping, found {describe(data)}")
        self.data = data

    @property
    def file(self) -> str:
        """The name errors give: the path, and for a sweep case its label."""
        return str(self.path) if self.case is None else f"{self.path} (sweep case {self.case})"

    def key(self, name: str) -> str:
        return f"{self.key_path}.{name}" if self.key_path else name

    def fail(self, message: str, name: str | None = None) -> None:
        raise ScenarioError(self.file, self.key(name) if name else self.key_path, message)

    def at(self, data: Any, key_path: str) -> "Reader":
        """A reader of ``data``, standing at ``key_path`` in the same file."""
        return Reader(self.path, data, key_path, self.case)

    def child(self, name: str) -> "Reader":
        return self.at(self.data.get(name, {}), self.key(name))

    def check_keys(self, allowed: tuple[str, ...] | list[str]) -> None:
        for k in self.data:
            if not isinstance(k, str):
                self.fail(f"keys must be strings, found {describe(k)}")
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; valid keys: {', '.join(allowed)}"
                self.fail(f"unknown key{hint}", k)

    def has(self, name: str) -> bool:
        return name in self.data

    def number(self, name: str, default: float | None = None, *, positive: bool = False,
               minimum: float | None = None, valid: Range | None = None) -> float:
        """The number at ``name`` (``default`` when absent; required when None), in ``valid`` (or > 0 with
        ``positive``, >= ``minimum``)."""
        if name not in self.data:
            if default is None:
                self.fail("required key is missing (expected a number)", name)
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(f"expected a number, found {describe(value)}", name)
        value = float(value)
        if not math.isfinite(value):
            self.fail(f"expected a finite number, found {value}", name)
        valid = valid or (POSITIVE if positive else NON_NEGATIVE if minimum == 0.0
                          else Range(minimum) if minimum is not None else None)
        if valid is not None and not valid.contains(value):
            self.fail(f"expected a number {valid}, found {value:g}", name)
        return value

    def string(self, name: str, choices: tuple[str, ...], default: str | None = None) -> str:
        if name not in self.data:
            if default is None:
                self.fail(f"required key is missing (expected one of {', '.join(choices)})", name)
            return default
        value = self.data[name]
        if value not in choices:
            self.fail(f"expected one of {', '.join(choices)}, found {describe(value)}", name)
        return value

    def text(self, name: str, default: str = "") -> str:
        value = self.data.get(name, default)
        if not isinstance(value, str):
            self.fail(f"expected a string, found {describe(value)}", name)
        return value


#: how a value is quoted in a message: a few of its elements, a few levels deep (a list that aliases expand a
#: billion times is quoted as fast as a short one)
_QUOTED = reprlib.Repr()
_QUOTED.maxlevel, _QUOTED.maxlist, _QUOTED.maxdict, _QUOTED.maxstring, _QUOTED.maxother = 3, 30, 30, 60, 60


def describe(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    kind = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a mapping"}.get(type(value), type(value).__name__)
    text = _QUOTED.repr(value) if isinstance(value, (list, dict)) else repr(value[:61] if isinstance(value, str)
                                                                            else value)
    return f"{kind} {text[:60] + '...' if len(text) > 60 else text}"


def is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
