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
"""
from __future__ import annotations

from typing import Any, Protocol, Sequence

from cosim.errors import CosimError
from cosim.master.feeds import InstanceInputs
from cosim.master.system import Connection, Source, VariableRef
from cosim.models.signals import Signal


class ManipulatorHost(Protocol):
    """The execution as a manipulator sees it (``Execution`` is one)."""

    def inputs(self, name: str) -> InstanceInputs: ...

    def input_position(self, ref: VariableRef) -> int: ...

    def time_at(self, tick: int) -> float: ...

    def is_due(self, name: str, tick: int) -> bool: ...


class Manipulator(Protocol):
    """Acts on the inputs at step boundaries; the call order is in the module's docstring."""

    def bind(self, host: ManipulatorHost) -> None: ...

    def initialize(self, host: ManipulatorHost) -> None: ...

    def step(self, host: ManipulatorHost, tick: int) -> None: ...

    def save(self) -> Any: ...

    def restore(self, state: Any) -> None: ...


class _TargetedSignals:
    """Signals that act on resolved input positions, each evaluated at its instance's step start."""

    def __init__(self, targets: Sequence[tuple[VariableRef, Any]]) -> None:
        self._targets = tuple(targets)
        self._resolved: tuple[tuple[str, int, Any], ...] = ()

    def bind(self, host: ManipulatorHost) -> None:
        self._resolved = tuple((ref.instance, host.input_position(ref), what) for ref, what in self._targets)

    def initialize(self, host: ManipulatorHost) -> None:
        self.step(host, 0)

    def step(self, host: ManipulatorHost, tick: int) -> None:
        t = host.time_at(tick)
        for instance, position, what in self._resolved:
            if host.is_due(instance, tick):
                self._apply(host.inputs(instance), position, what, t)

    def _apply(self, inputs: InstanceInputs, position: int, what: Any, t: float) -> None:
        raise NotImplementedError

    def save(self) -> None:
        """Nothing to save: the values follow from the time alone."""

    def restore(self, state: None) -> None:
        pass


class SignalSources(_TargetedSignals):
    """Each source's value (or derivative) replaces its target's input for the step."""

    def __init__(self, sources: Sequence[Source]) -> None:
        super().__init__([(s.target, s) for s in sources])

    def _apply(self, inputs: InstanceInputs, position: int, source: Source, t: float) -> None:
        inputs.assigned[position] = source.value(t)


class ConnectionPerturbations(_TargetedSignals):
    """A signal added to what a connection feeds its target (measurement noise)."""

    def __init__(self, connections: Sequence[Connection]) -> None:
        super().__init__([(c.target, c.perturbation) for c in connections if c.perturbation is not None])

    def _apply(self, inputs: InstanceInputs, position: int, signal: Signal, t: float) -> None:
        inputs.offsets[position] = signal.value(t)


class PinnedInputs:
    """Inputs held at a value set between steps (``Execution.set``) until released."""

    def __init__(self) -> None:
        self._pinned: dict[tuple[str, int], float] = {}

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
        for (instance, position), value in self._pinned.items():
            host.inputs(instance).assigned[position] = value

    def save(self) -> dict[tuple[str, int], float]:
        return dict(self._pinned)

    def restore(self, state: dict[tuple[str, int], float]) -> None:
        self._pinned = dict(state)
