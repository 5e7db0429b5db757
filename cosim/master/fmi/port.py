"""A fixed set of variables of one instance, read or written with one FMI call per type.

The master holds every value as a float64 (histories, feeds, observers), so a port
converts at the FMI boundary: an Integer is exact below 2**53; a value sent to an
Integer variable is rounded to the nearest integer (halves to even, as ``numpy.rint``); a
Boolean reads as 0 or 1, and a value sent to a Boolean is true when it is not 0.  A String is
carried as its text's code in the run's ``TextTable`` (``texts.py``): read as the code of the
FMU's text, written as the text of the code.
"""
from __future__ import annotations

import ctypes
from typing import Callable, Protocol, Sequence

from cosim.master.texts import TextTable


class PortOwner(Protocol):
    """What a port needs of its instance: each variable's type and value reference, and checked FMI calls."""

    def reference(self, name: str) -> tuple[str, int]:
        """(``Real``, ``Integer``, ``Boolean`` or ``String``, value reference); an error for any other type."""

    def caller(self, function: str) -> Callable[..., None]:
        """A checked call of the FMI function ``function`` (statuses, statistics, heartbeat)."""


def doubles(n: int) -> ctypes.Array:
    """A buffer of ``n`` C doubles: FMI reads into it and sends it as it is, and Python reads or writes one
    element of it for a fraction of what a NumPy element costs; ``buffer[:]`` copies it into a list."""
    return (ctypes.c_double * n)()


class RealPort:
    """Reads or writes a fixed list of Real variables of one instance in one call."""

    def __init__(self, instance: PortOwner, names: Sequence[str], refs: Sequence[int] | None = None) -> None:
        self.instance = instance
        self.names = tuple(names)
        refs = [instance.reference(n)[1] for n in self.names] if refs is None else refs
        self._n = len(refs)
        #: the value references, as FMI takes them
        self.references = (ctypes.c_uint * self._n)(*refs)
        #: the buffer that ``read`` fills and ``flush`` sends
        self.values = doubles(self._n)
        self._get = instance.caller("fmi2GetReal")
        self._set = instance.caller("fmi2SetReal")

    def read(self) -> ctypes.Array:
        """The current values (the buffer, which the next read overwrites)."""
        if self._n:
            self._get(self.references, self._n, self.values)
        return self.values

    def flush(self) -> None:
        if self._n:
            self._set(self.references, self._n, self.values)


class _IntegerGroup:
    """The Integer (or Boolean: fmi2Boolean is an int) variables of a mixed port."""

    def __init__(self, instance: PortOwner, kind: str, positions: list[int], refs: list[int]) -> None:
        self.kind = kind
        self.positions = positions
        self.n = len(refs)
        self.vr = (ctypes.c_uint * self.n)(*refs)
        self.buffer = (ctypes.c_int * self.n)()
        self.get = instance.caller(f"fmi2Get{kind}")
        self.set = instance.caller(f"fmi2Set{kind}")

    def read_into(self, values: ctypes.Array) -> None:
        self.get(self.vr, self.n, self.buffer)
        boolean = self.kind == "Boolean"
        for position, value in zip(self.positions, self.buffer):
            values[position] = float(value != 0) if boolean else float(value)

    def send_from(self, values: ctypes.Array) -> None:
        """Halves round to even (as ``numpy.rint``); a Boolean is true when its value is not 0."""
        boolean = self.kind == "Boolean"
        for k, position in enumerate(self.positions):
            self.buffer[k] = int(values[position] != 0) if boolean else round(values[position])
        self.set(self.vr, self.n, self.buffer)


class _StringGroup:
    """The String variables of a mixed port: texts at the FMU, their codes in the port's float64 buffer."""

    def __init__(self, instance: PortOwner, positions: list[int], refs: list[int], texts: TextTable) -> None:
        self.positions = positions
        self.n = len(refs)
        self.vr = (ctypes.c_uint * self.n)(*refs)
        self.buffer = (ctypes.c_char_p * self.n)()      # ctypes keeps the bytes it is given alive
        self.texts = texts
        self.get = instance.caller("fmi2GetString")
        self.set = instance.caller("fmi2SetString")

    def read_into(self, values: ctypes.Array) -> None:
        self.get(self.vr, self.n, self.buffer)
        for position, text in zip(self.positions, self.buffer):
            values[position] = self.texts.code((text or b"").decode("utf-8", "replace"))

    def send_from(self, values: ctypes.Array) -> None:
        for k, position in enumerate(self.positions):
            self.buffer[k] = self.texts.text(values[position]).encode("utf-8")
        self.set(self.vr, self.n, self.buffer)


class TypedPort:
    """A port over Real, Integer, Boolean and String variables: one FMI call per type, values as float64
    (a String's as its code)."""

    def __init__(self, instance: PortOwner, names: Sequence[str], references: Sequence[tuple[str, int]],
                 texts: TextTable | None = None) -> None:
        self.instance = instance
        self.names = tuple(names)
        self._real_positions = [k for k, (kind, _) in enumerate(references) if kind == "Real"]
        self._real = RealPort(instance, [self.names[k] for k in self._real_positions],
                              [references[k][1] for k in self._real_positions])
        self._groups = [_IntegerGroup(instance, kind, [k for k, (t, _) in enumerate(references) if t == kind],
                                      [vr for t, vr in references if t == kind])
                        for kind in ("Integer", "Boolean") if any(t == kind for t, _ in references)]
        strings = [k for k, (kind, _) in enumerate(references) if kind == "String"]
        if strings:
            if texts is None:
                raise ValueError("a port over String variables needs the run's TextTable")
            self._groups.append(_StringGroup(instance, strings, [references[k][1] for k in strings], texts))
        self.values = doubles(len(self.names))

    def read(self) -> ctypes.Array:
        if self._real_positions:
            for position, value in zip(self._real_positions, self._real.read()):
                self.values[position] = value
        for group in self._groups:
            group.read_into(self.values)
        return self.values

    def flush(self) -> None:
        if self._real_positions:
            for k, position in enumerate(self._real_positions):
                self._real.values[k] = self.values[position]
            self._real.flush()
        for group in self._groups:
            group.send_from(self.values)


def make_port(instance: PortOwner, names: Sequence[str], texts: TextTable | None = None) -> RealPort | TypedPort:
    """The fast all-Real port, or a typed one when any variable is Integer, Boolean or String (``texts``:
    the run's table of String values)."""
    references = [instance.reference(n) for n in names]
    if all(kind == "Real" for kind, _ in references):
        return RealPort(instance, names, [vr for _, vr in references])
    return TypedPort(instance, names, references, texts)
