"""What an execution needs of an instance, and of whatever makes the instances.

The execution talks to its instances through these protocols only, so the
master's unit tests run on an in-process mock (``tests/master/mock_instance.py``)
with no FMU built, and ``fmi.fmu_loader.FmuLoader`` is the real factory: FMUs
through fmpy.  The lifecycle the execution drives, in this order:
``instantiate``, ``set_values`` (parameters and start values), ``setup``,
``enter_initialization_mode``, port reads and writes, ``exit_initialization_mode``;
then per step port writes, ``do_step``, port reads; ``get_state``, ``set_state``
and ``free_state`` for rollback; ``close`` once, whatever happened before.
"""
from __future__ import annotations

from typing import Any, Mapping, MutableSequence, Protocol, Sequence

from cosim.errors import CosimError
from cosim.master.system_spec import InstanceSpec
from cosim.master.texts import TextTable


def with_step_time(error: CosimError, at: float, length: float) -> CosimError:
    """``error`` as a step's failure says it: the step's start and length first."""
    return type(error)(f"at t = {at:.6g} s (step {length:g} s): {error}")


class InstanceTerminated(Exception):
    """An instance ended the run (FMI 2.0: fmi2Discard, then fmi2Terminated true, and no error logged).

    Not a failure: the run ends at the step's start ``time``, or where the instance says it got inside the step
    (fmi2LastSuccessfulTime), its outputs recorded there: ``reached`` (``Execution`` sets it)."""

    def __init__(self, instance: str, time: float, reached: float | None = None, held: bool = False) -> None:
        super().__init__(instance, time)
        #: ``held``: the last sample holds the other instances' outputs from the step's start
        self.instance, self.time, self.reached, self.held = instance, time, reached, held

    def __str__(self) -> str:
        said = f"instance {self.instance} ended the run at t = {self.time if self.reached is None else self.reached:.6g} s"
        if self.reached is None or self.reached == self.time:
            return f"{said} (fmi2Terminated)"
        others = " (the other instances' outputs held from the step's start)" if self.held else ""
        return (f"{said} (fmi2Terminated), in the step from {self.time:.6g} s: its last sample is recorded "
                f"there{others}")


class Port(Protocol):
    """A fixed list of variables of one instance, read or written in one call per type, as float64 values
    (a String as its text's code in the run's ``TextTable``).

    Its buffer is a sequence of floats whose elements are cheap to read and write one by one and whose
    slice ``[:]`` is a copy (a ctypes array of doubles, ``fmi.port.doubles``)."""

    names: tuple[str, ...]
    #: the buffer that ``flush`` sends and ``read`` fills; fill it in place
    values: MutableSequence[float]

    def read(self) -> MutableSequence[float]:
        """The current values (the buffer, which the next read overwrites)."""

    def flush(self) -> None: ...


class Instance(Protocol):
    name: str

    @property
    def model_description(self) -> Any:
        """fmpy's ``ModelDescription``: variables, output dependencies, co-simulation capabilities."""

    def variable(self, name: str) -> Any:
        """The model variable called ``name``; an ``FmuError`` with the closest names if there is none."""

    def port(self, names: Sequence[str], texts: TextTable | None = None) -> Port:
        """A port over ``names``; ``texts``: the run's table, which codes its String values."""

    def instantiate(self) -> None: ...

    def set_values(self, values: Mapping[str, float | int | bool | str]) -> None: ...

    def setup(self, start_time: float, stop_time: float | None) -> None: ...

    def enter_initialization_mode(self) -> None: ...

    def exit_initialization_mode(self) -> None: ...

    def do_step(self, time: float, step: float) -> None:
        """Step from ``time`` by ``step``; ``InstanceTerminated`` if the instance ends the run there."""

    def get_value(self, name: str) -> float | str:
        """A number as a float, a String's text."""

    def last_successful_time(self) -> float | None:
        """After ``InstanceTerminated``: how far the ended step got (fmi2LastSuccessfulTime), None if unknown."""

    def get_state(self) -> Any: ...

    def set_state(self, state: Any) -> None: ...

    def free_state(self, state: Any) -> None: ...

    def close(self) -> None: ...


class InstanceFactory(Protocol):
    """Makes the instances of one execution; the execution closes it after closing them."""

    def open(self, spec: InstanceSpec) -> Instance: ...

    def close(self) -> None: ...
