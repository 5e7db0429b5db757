"""What a stepping algorithm is, and what it may ask of the execution that runs it.

An algorithm only orders the execution's primitives (set inputs, step, read
outputs, or the three for one instance at once: ``instance_step``); the
execution owns the instances, the exchanged values and time.
The execution calls, in this order:

1. ``bind(host)`` once, after every name is resolved and before any instance
   is instantiated: check the algorithm against the instances, fix the order;
2. ``initialize(host)`` once, after FMI initialization and before the first
   step: prepare what the run needs;
3. ``step(host, tick, ticks)`` for every step: advance every due instance from
   ``tick`` by ``ticks`` base ticks.  In a multi-rate execution ``ticks`` is 1,
   and an instance is due when the tick is a multiple of its rate; it then
   steps over its own step.
"""
from __future__ import annotations

from typing import Callable, Mapping, Protocol, Sequence

from cosim.master.system_spec import SystemSpec


class AlgorithmHost(Protocol):
    """The execution as an algorithm sees it (``Execution`` is one)."""

    system: SystemSpec
    #: ticks per step of each instance
    rates: Mapping[str, int]
    #: the least common multiple of the rates: the schedule repeats after it
    macro_ticks: int

    def instance_names(self) -> tuple[str, ...]: ...

    def model_description(self, name: str): ...

    def set_inputs(self, name: str, start_tick: int, step_ticks: int, latest_tick: int | None) -> None: ...

    def do_step(self, name: str, start_tick: int, step_ticks: int) -> None: ...

    def read_outputs(self, name: str, end_tick: int) -> None: ...

    def instance_step(self, name: str, from_start: bool = False) -> Callable[[int, int], None]:
        """``step(tick, ticks)``: ``set_inputs`` (the newest values, or with ``from_start`` the newest at or
        before ``tick``), ``do_step`` and ``read_outputs`` at once."""


class SteppingAlgorithm(Protocol):
    """How the instances advance over one step; the call order is in the module's docstring."""

    name: str

    def bind(self, host: AlgorithmHost) -> None: ...

    def initialize(self, host: AlgorithmHost) -> None: ...

    def step(self, host: AlgorithmHost, tick: int, ticks: int) -> None: ...


def due_schedule(host: AlgorithmHost, order: Sequence[str]) -> tuple[tuple[str, ...], ...]:
    """For each tick modulo ``macro_ticks``, the instances due then, in ``order``."""
    return tuple(tuple(name for name in order if phase % host.rates[name] == 0) for phase in range(host.macro_ticks))
