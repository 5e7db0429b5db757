"""A fixed set of Real variables of one instance, read or written in one FMI call."""
from __future__ import annotations

import ctypes
from typing import Protocol, Sequence

import numpy as np


class PortOwner(Protocol):
    """What a port needs of its instance: value references by name, and checked FMI calls."""

    def real_reference(self, name: str) -> int: ...

    def call(self, function: str, *args) -> None: ...


class RealPort:
    """Reads or writes a fixed list of Real variables of one instance in one call."""

    def __init__(self, instance: PortOwner, names: Sequence[str]) -> None:
        self.instance = instance
        self.names = tuple(names)
        refs = [instance.real_reference(n) for n in self.names]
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
