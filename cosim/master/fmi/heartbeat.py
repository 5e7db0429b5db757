"""Where an execution's FMI calls are: for a supervisor in another process, and for run.json.

``FmuInstance`` writes one word into a ``Heartbeat`` before every FMI call
(which instance, which function) and, before each ``fmi2DoStep``, the step's
start time.  Made with ``Heartbeat.shared()`` before a worker is forked, the
structure lies in an anonymous shared mapping, so the supervising process
reads where the worker is while it runs and where it was when it died or hung.
In-process it is a plain structure that costs the same.

``CallStatistics`` counts each instance's FMI calls and their wall time, and
remembers the slowest call and when it happened.
"""
from __future__ import annotations

import ctypes
import mmap
from dataclasses import dataclass

#: the FMI functions an instance calls, numbered from 1 (0: no call yet); "loading" is opening the FMU's library
FUNCTIONS = ("loading", "fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
             "fmi2ExitInitializationMode", "fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2GetInteger",
             "fmi2SetInteger", "fmi2GetBoolean", "fmi2SetBoolean", "fmi2GetString", "fmi2SetString",
             "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2Terminate", "fmi2FreeInstance",
             "fmi2GetBooleanStatus", "fmi2GetRealStatus")
_CODE = {name: number for number, name in enumerate(FUNCTIONS, start=1)}
_PER_INSTANCE = 64
MAX_INSTANCES = 256
_NAMES_BYTES = 16384


class Heartbeat(ctypes.Structure):
    """``call``: instance number * 64 + function number; ``time``: the start of the newest step; ``stop``: the
    signal for which a supervisor asks its worker to stop (0: none)."""

    _fields_ = [("call", ctypes.c_int64), ("time", ctypes.c_double), ("instances", ctypes.c_int64),
                ("stop", ctypes.c_int64), ("names", ctypes.c_char * _NAMES_BYTES)]

    @classmethod
    def shared(cls) -> "Heartbeat":
        """A heartbeat in an anonymous shared mapping: a process forked after this sees the same bytes."""
        memory = mmap.mmap(-1, ctypes.sizeof(cls))
        beat = cls.from_buffer(memory)
        beat._memory = memory                  # the mapping lives as long as the structure
        return beat

    def register(self, name: str) -> int:
        """Number a new instance (its calls are coded with it); the names travel in the structure."""
        number = int(self.instances)
        known = self.names.decode("utf-8").split("\n") if self.instances else []
        encoded = "\n".join([*known, name]).encode("utf-8")
        if number >= MAX_INSTANCES or len(encoded) >= _NAMES_BYTES:
            return MAX_INSTANCES                # calls of further instances are shown without a name
        self.names = encoded
        self.instances = number + 1
        return number

    def code(self, number: int, function: str) -> int:
        return number * _PER_INSTANCE + _CODE[function]

    def where(self) -> "CallSite | None":
        """The newest call: instance name, function and the time of the step it belongs to."""
        call = int(self.call)
        if call <= 0:
            return None
        number, function = divmod(call, _PER_INSTANCE)
        names = self.names.decode("utf-8", "replace").split("\n") if self.instances else []
        name = names[number] if number < len(names) else f"#{number}"
        return CallSite(name, FUNCTIONS[function - 1], float(self.time))


@dataclass(frozen=True)
class CallSite:
    instance: str
    function: str
    time: float

    def describe(self, what: str) -> str:
        """``instance faulty_x <what> in fmi2DoStep at t = 0.05 s``."""
        if self.function == "loading":
            return f"instance {self.instance} {what} while its FMU was loaded"
        return f"instance {self.instance} {what} in {self.function} at t = {self.time:.6g} s"


class CallStatistics:
    """One instance's FMI calls: how many, their total wall time, and the slowest."""

    __slots__ = ("calls", "total", "slowest", "slowest_function", "slowest_time")

    def __init__(self) -> None:
        self.calls = 0
        self.total = 0.0
        self.slowest = 0.0
        self.slowest_function = ""
        self.slowest_time = 0.0

    def add(self, function: str, elapsed: float, time: float) -> None:
        self.calls += 1
        self.total += elapsed
        if elapsed > self.slowest:
            self.slowest, self.slowest_function, self.slowest_time = elapsed, function, time

    def merge(self, calls: int, total: float, slowest: float, function: str, time: float) -> None:
        """Add ``calls`` counted elsewhere (the compiled step loop's), their slowest ``function`` at ``time``."""
        self.calls += calls
        self.total += total
        if slowest > self.slowest:
            self.slowest, self.slowest_function, self.slowest_time = slowest, function, time

    def as_dict(self) -> dict:
        return {"calls": self.calls, "total_s": round(self.total, 6), "slowest_s": round(self.slowest, 6),
                "slowest_call": self.slowest_function or None,
                "slowest_at_s": float(f"{self.slowest_time:.12g}") if self.slowest_function else None}
