"""A fixed set of variables of one instance, read or written with one FMI call per type.

The master holds every value as a float64 (histories, feeds, observers), so a port
converts at the FMI boundary: an Integer is exact below 2**53; a value sent to an
Integer variable is rounded to the nearest integer (halves to even, ``numpy.rint``); a
Boolean reads as 0 or 1, and a value sent to a Boolean is true when it is not 0.  A String is
carried as its text's code in the run's ``TextTable`` (``texts.py``): read as the code of the
FMU's text, written as the text of the code.
"""
from __future__ import annotations

import ctypes
from typing import Protocol, Sequence

import numpy as np

from cosim.master.texts import TextTable


class PortOwner(Protocol):
    """What a port needs of its instance: each variable's type and value reference, and checked FMI calls."""

    def reference(self, name: str) -> tuple[str, int]:
        """(``Real``, ``Integer``, ``Boolean`` or ``String``, value reference); an error for any other type."""

    def call(self, function: str, *args) -> None: ...


class RealPort:
    """Reads or writes a fixed list of Real variables of one instance in one call."""

    def __init__(self, instance: PortOwner, names: Sequence[str], refs: Sequence[int] | None = None) -> None:
        self.instance = instance
        self.names = tuple(names)
        refs = [instance.reference(n)[1] for n in self.names] if refs is None else refs
        self._n = len(refs)
        self._vr = (ctypes.c_uint * self._n)(*refs)
        self._buffer = np.zeros(self._n)
        self._ptr = self._buffer.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def read(self) -> np.ndarray:
        """The current values (a view that the next read overwrites)."""
        if self._n:
            self.instance.call("fmi2GetReal", self._vr, self._n, self._ptr)
        return self._buffer

    @property
    def values(self) -> np.ndarray:
        """The buffer that ``flush`` sends; fill it in place."""
        return self._buffer

    def flush(self) -> None:
        if self._n:
            self.instance.call("fmi2SetReal", self._vr, self._n, self._ptr)


class _IntegerGroup:
    """The Integer (or Boolean: fmi2Boolean is an int) variables of a mixed port."""

    def __init__(self, kind: str, positions: list[int], refs: list[int]) -> None:
        self.kind = kind
        self.positions = np.array(positions, dtype=int)
        self.n = len(refs)
        self.vr = (ctypes.c_uint * self.n)(*refs)
        self.buffer = (ctypes.c_int * self.n)()

    def to_fmu(self, values: np.ndarray) -> None:
        chosen = values[self.positions]
        converted = (chosen != 0) if self.kind == "Boolean" else np.rint(chosen)
        for k, value in enumerate(converted.tolist()):
            self.buffer[k] = int(value)


class _StringGroup:
    """The String variables of a mixed port: texts at the FMU, their codes in the port's float64 buffer."""

    def __init__(self, positions: list[int], refs: list[int], texts: TextTable) -> None:
        self.positions = np.array(positions, dtype=int)
        self.n = len(refs)
        self.vr = (ctypes.c_uint * self.n)(*refs)
        self.buffer = (ctypes.c_char_p * self.n)()      # ctypes keeps the bytes it is given alive
        self.texts = texts

    def codes(self) -> list[float]:
        return [self.texts.code((b or b"").decode("utf-8", "replace")) for b in self.buffer]

    def to_fmu(self, values: np.ndarray) -> None:
        for k, code in enumerate(values[self.positions].tolist()):
            self.buffer[k] = self.texts.text(code).encode("utf-8")


class TypedPort:
    """A port over Real, Integer, Boolean and String variables: one FMI call per type, values as float64
    (a String's as its code)."""

    def __init__(self, instance: PortOwner, names: Sequence[str], references: Sequence[tuple[str, int]],
                 texts: TextTable | None = None) -> None:
        self.instance = instance
        self.names = tuple(names)
        real = [k for k, (kind, _) in enumerate(references) if kind == "Real"]
        self._real = RealPort(instance, [self.names[k] for k in real], [references[k][1] for k in real])
        self._real_positions = np.array(real, dtype=int)
        self._groups = [_IntegerGroup(kind, [k for k, (t, _) in enumerate(references) if t == kind],
                                      [vr for t, vr in references if t == kind])
                        for kind in ("Integer", "Boolean") if any(t == kind for t, _ in references)]
        strings = [k for k, (kind, _) in enumerate(references) if kind == "String"]
        if strings and texts is None:
            raise ValueError("a port over String variables needs the run's TextTable")
        self._strings = _StringGroup(strings, [references[k][1] for k in strings], texts) if strings else None
        self._buffer = np.zeros(len(self.names))

    def read(self) -> np.ndarray:
        if len(self._real_positions):
            self._buffer[self._real_positions] = self._real.read()
        for group in self._groups:
            self.instance.call(f"fmi2Get{group.kind}", group.vr, group.n, group.buffer)
            self._buffer[group.positions] = np.array(group.buffer[:], dtype=float) if group.kind == "Integer" \
                else (np.array(group.buffer[:]) != 0).astype(float)
        if self._strings is not None:
            self.instance.call("fmi2GetString", self._strings.vr, self._strings.n, self._strings.buffer)
            self._buffer[self._strings.positions] = self._strings.codes()
        return self._buffer

    @property
    def values(self) -> np.ndarray:
        return self._buffer

    def flush(self) -> None:
        if len(self._real_positions):
            self._real.values[:] = self._buffer[self._real_positions]
            self._real.flush()
        for group in self._groups:
            group.to_fmu(self._buffer)
            self.instance.call(f"fmi2Set{group.kind}", group.vr, group.n, group.buffer)
        if self._strings is not None:
            self._strings.to_fmu(self._buffer)
            self.instance.call("fmi2SetString", self._strings.vr, self._strings.n, self._strings.buffer)


def make_port(instance: PortOwner, names: Sequence[str], texts: TextTable | None = None) -> RealPort | TypedPort:
    """The fast all-Real port, or a typed one when any variable is Integer, Boolean or String (``texts``:
    the run's table of String values)."""
    references = [instance.reference(n) for n in names]
    if all(kind == "Real" for kind, _ in references):
        return RealPort(instance, names, [vr for _, vr in references])
    return TypedPort(instance, names, references, texts)
