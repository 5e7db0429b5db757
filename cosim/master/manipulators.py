"""Manipulators change what the instances get, at step boundaries, as libcosim's do.

The execution calls every manipulator, in its list's order:

1. ``bind(host)`` once, after the names are resolved and before any instance is
   instantiated: resolve the variables it acts on;
2. ``initialize(host)`` once, before the initial exchange of values: act at the
   start time;
3. ``step(host, tick)`` at every step boundary, before the algorithm steps: act for
   the instances due to step at ``tick``;
4. ``save()`` and ``restore(state)`` whenever the execution is saved or restored
   (error-controlled rollback), so that a manipulator with state rolls back exactly.

A manipulator acts through ``host.inputs(name)``: it adds to or replaces
entries of an instance's input vector for its next step (``feeds.py``).  The
execution builds three from the system, in this order, and takes more after them:

* ``SignalSources``: the system's sources, evaluated at each step's start and held
  over it (references, disturbances, a stage parameter that follows a signal);
* ``ConnectionPerturbations``: a signal added to what a connection feeds
  (measurement noise);
* ``PinnedInputs``: inputs pinned by ``Execution.set`` until ``release``; last,
  so a pinned value wins.

A manipulator whose changes need no Python between two FMI calls says so with
``compiled_changes`` (``CompiledChanges``: sources assigned, signals added,
pins), and the compiled loop (``master/kernel``) makes them itself; the three
above do.  One without it keeps the run on the Python path, where it acts as
above at every step.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Protocol, Sequence

from cosim.errors import CosimError
from cosim.master.feeds import InstanceInputs
from cosim.master.system_spec import Connection, Source, VariableRef
from cosim.models.signals import Signal


class ManipulatorHost(Protocol):
    """The execution as a manipulator sees it (``Execution`` is one)."""

    #: ticks per step of each instance: one is due at a tick that is a multiple of its rate
    rates: Mapping[str, int]

    def inputs(self, name: str) -> InstanceInputs: ...

    def input_position(self, ref: VariableRef) -> int: ...

    def time_at(self, tick: int) -> float: ...

    def is_due(self, name: str, tick: int) -> bool: ...

    def source_values(self, tick: int) -> Sequence[float]:
        """The system's sources at ``tick``, in order (evaluated once per tick)."""


class Manipulator(Protocol):
    """Acts on the inputs at step boundaries; the call order is in the module's docstring."""

    def bind(self, host: ManipulatorHost) -> None: ...

    def initialize(self, host: ManipulatorHost) -> None: ...

    def step(self, host: ManipulatorHost, tick: int) -> None: ...

    def save(self) -> Any: ...

    def restore(self, state: Any) -> None: ...


@dataclass(frozen=True)
class CompiledChanges:
    """What a manipulator does to the inputs, in the forms the compiled loop applies without Python: at each step
    start of the instance, first every ``offsets`` signal's value added to what the connection feeds, then every
    ``sources`` input given the system's source (``ManipulatorHost.source_values``), then the ``pins``."""

    #: (instance, input position, source index)
    sources: tuple[tuple[str, int, int], ...] = ()
    #: (instance, input position, signal)
    offsets: tuple[tuple[str, int, Signal], ...] = ()
    #: the pinned inputs, (instance, input position) -> value, as they are when a run of steps starts
    pins: Callable[[], Mapping[tuple[str, int], float]] | None = None


class SignalSources:
    """Each source's value (or derivative) replaces its target's input for the step.

    ``sources`` are the host's, in its order: the values come from ``host.source_values``, which the
    observers get too, so each source is evaluated once per tick."""

    def __init__(self, sources: Sequence[Source]) -> None:
        self._targets = tuple(s.target for s in sources)
        self.fed_inputs: tuple[tuple[str, int], ...] = ()
        #: per instance: its rate, its ``assigned`` entries and the (input position, source index) pairs it gets
        self._resolved: tuple[tuple[int, dict[int, float], tuple[tuple[int, int], ...]], ...] = ()

    def bind(self, host: ManipulatorHost) -> None:
        #: each source's (instance, input position), in the sources' order
        self.fed_inputs = tuple((ref.instance, host.input_position(ref)) for ref in self._targets)
        fed: dict[str, list[tuple[int, int]]] = {}
        for k, (instance, position) in enumerate(self.fed_inputs):
            fed.setdefault(instance, []).append((position, k))
        self._resolved = tuple((host.rates[name], host.inputs(name).assigned, tuple(pairs))
                               for name, pairs in fed.items())

    def initialize(self, host: ManipulatorHost) -> None:
        self.step(host, 0)

    def step(self, host: ManipulatorHost, tick: int) -> None:
        values = host.source_values(tick)
        for rate, assigned, pairs in self._resolved:
            if tick % rate == 0:                  # the instance is due
                for position, k in pairs:
                    assigned[position] = values[k]

    def compiled_changes(self) -> CompiledChanges:
        return CompiledChanges(sources=tuple((instance, position, k)
                                             for k, (instance, position) in enumerate(self.fed_inputs)))

    def save(self) -> None:
        """Nothing to save: the values follow from the time alone."""

    def restore(self, state: None) -> None:
        pass


class ConnectionPerturbations:
    """A signal added to what a connection feeds its target (measurement noise), evaluated at the target's
    step start."""

    def __init__(self, connections: Sequence[Connection]) -> None:
        self._targets = tuple((c.target, c.perturbation) for c in connections if c.perturbation is not None)
        #: (instance, input position, signal) for each perturbed connection, once bound
        self.resolved: tuple[tuple[str, int, Signal], ...] = ()

    def bind(self, host: ManipulatorHost) -> None:
        self.resolved = tuple((ref.instance, host.input_position(ref), signal) for ref, signal in self._targets)

    def initialize(self, host: ManipulatorHost) -> None:
        self.step(host, 0)

    def step(self, host: ManipulatorHost, tick: int) -> None:
        if not self.resolved:
            return
        t = host.time_at(tick)
        for instance, position, signal in self.resolved:
            if host.is_due(instance, tick):
                host.inputs(instance).offsets[position] = signal.value(t)

    def compiled_changes(self) -> CompiledChanges:
        return CompiledChanges(offsets=self.resolved)

    def save(self) -> None:
        """Nothing to save: the values follow from the time alone."""

    def restore(self, state: None) -> None:
        pass


class PinnedInputs:
    """Inputs held at a value set between steps (``Execution.set``) until released."""

    def __init__(self) -> None:
        self._pinned: dict[tuple[str, int], float] = {}

    @property
    def pinned(self) -> dict[tuple[str, int], float]:
        """(instance, input position) -> value, for each pinned input."""
        return dict(self._pinned)

    def pin(self, instance: str, position: int, value: float) -> None:
        self._pinned[(instance, position)] = float(value)

    def release(self, instance: str, position: int, what: str) -> None:
        if self._pinned.pop((instance, position), None) is None:
            raise CosimError(f"{what} is not a pinned input")

    def bind(self, host: ManipulatorHost) -> None:
        pass

    def initialize(self, host: ManipulatorHost) -> None:
        self.step(host, 0)

    def step(self, host: ManipulatorHost, tick: int) -> None:
        if not self._pinned:
            return
        for (instance, position), value in self._pinned.items():
            host.inputs(instance).assigned[position] = value

    def compiled_changes(self) -> CompiledChanges:
        return CompiledChanges(pins=lambda: self._pinned)

    def save(self) -> dict[tuple[str, int], float]:
        return dict(self._pinned)

    def restore(self, state: dict[tuple[str, int], float]) -> None:
        self._pinned = dict(state)
