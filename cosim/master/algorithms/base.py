"""What a stepping algorithm is, and what it may ask of the execution that runs it.

An algorithm orders the execution's primitives (let the manipulators act,
set inputs, step, read outputs; roll back): the readable reference of a
step, which the compiled loop (``master/kernel``) reproduces bit for bit
where it takes the steps.  The execution owns the
instances, the exchanged values and time.  The execution calls, in this order:

1. ``bind(host)`` once, after every name is resolved and before any instance
   is instantiated: check the algorithm against the instances, fix the order;
2. ``initialize(host)`` once, after FMI initialization and before the first
   communication point is recorded: prepare (or refuse) what the run needs;
3. ``communication_points(host, tick, end)`` for each ``run_until``: the ticks
   the execution must land on, and record, up to ``end``;
4. ``step(host, tick, ticks)`` for every step: the manipulators act
   (``host.act``) at each step boundary the algorithm takes, and every due
   instance advances from ``tick``, by at most ``ticks`` base ticks; it
   returns the ticks taken.  A fixed-step algorithm takes them all (in a
   multi-rate execution ``ticks`` is 1, and an instance is due when the tick is
   a multiple of its rate; it then steps over its own step); an error-controlled
   one chooses its step, and may try several, rolled back, before it keeps one.

An algorithm may offer its steps to the compiled loop (``master/kernel``):
``block_stepping`` gives their form (``BlockStepping``: every instance on the
base step, in one order, each fed the newest outputs or those of the step's
start), or says why it has none.  The execution asks it there and nowhere
else, so an algorithm of one's own, or a subclass that steps otherwise, is
compiled only if it says how.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Protocol, Sequence

from cosim.master.system_spec import SystemSpec
from cosim.master.timebase import TimeBase


class AlgorithmHost(Protocol):
    """The execution as an algorithm sees it (``Execution`` is one)."""

    system: SystemSpec
    timebase: TimeBase
    #: ticks per step of each instance
    rates: Mapping[str, int]
    #: the least common multiple of the rates: the schedule repeats after it
    macro_ticks: int
    #: the connected outputs, in ``newest_outputs``' order
    output_names: Sequence[str]
    #: the present tick
    tick: int

    def instance_names(self) -> tuple[str, ...]: ...

    def model_description(self, name: str): ...

    def act(self, tick: int) -> None:
        """The manipulators act at the step boundary ``tick`` (for the instances due then)."""

    def set_inputs(self, name: str, start_tick: int, step_ticks: int, latest_tick: int | None) -> None:
        """Feed ``name``'s inputs for its step ``[start_tick, start_tick + step_ticks]`` (one FMI call per type):
        the producers' samples at or before ``latest_tick`` (None: the newest), then the manipulators' changes."""

    def do_step(self, name: str, start_tick: int, step_ticks: int) -> None:
        """One fmi2DoStep of ``name``; a failure names the step's start and length."""

    def read_outputs(self, name: str, end_tick: int) -> None:
        """``name``'s connected outputs (one FMI call per type) into its history, as its sample at ``end_tick``."""

    def newest_outputs(self) -> Any:
        """Every connected output's newest sample, in ``output_names`` order (a NumPy array)."""

    def save(self) -> Any:
        """The whole execution's state (FMU states, histories, manipulators) at the present tick."""

    def restore(self, snapshot: Any) -> None: ...

    def free(self, snapshot: Any) -> None: ...


@dataclass(frozen=True)
class BlockStepping:
    """An algorithm's steps as the compiled loop takes them: every instance on the base step, one after another in
    ``order``, each fed the newest outputs (Gauss-Seidel), or with ``from_start`` those at the step's start
    (Jacobi)."""

    order: tuple[str, ...]
    from_start: bool


class SteppingAlgorithm(Protocol):
    """How the instances advance over one step; the call order is in the module's docstring."""

    name: str

    def bind(self, host: AlgorithmHost) -> None: ...

    def initialize(self, host: AlgorithmHost) -> None: ...

    def communication_points(self, host: AlgorithmHost, tick: int, end: int) -> Iterable[int]: ...

    def step(self, host: AlgorithmHost, tick: int, ticks: int) -> int: ...

    def block_stepping(self, host: AlgorithmHost) -> BlockStepping | str:
        """The steps' form for the compiled loop, or why there is none."""


def due_schedule(host: AlgorithmHost, order: Sequence[str]) -> tuple[tuple[str, ...], ...]:
    """For each tick modulo ``macro_ticks``, the instances due then, in ``order``."""
    return tuple(tuple(name for name in order if phase % host.rates[name] == 0) for phase in range(host.macro_ticks))
