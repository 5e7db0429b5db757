"""Stepping algorithms: how the instances of an execution advance over one step.

An algorithm only orders the execution's primitives (set inputs, step, read
outputs); the execution owns the instances, the exchanged values and time.
``step(execution, tick, ticks)`` advances from ``tick`` by ``ticks`` base
ticks.  In a multi-rate execution ``ticks`` is 1, and an instance steps when
the tick is a multiple of its rate, over its own step.

* Jacobi: every due instance gets its inputs from samples at or before the
  step's start, then all step.  A connection acts with the delay of one
  producer step, and the instances could step in parallel.
* Gauss-Seidel: due instances step one after another in ``order``; each gets
  the newest values, including those of instances that already stepped.  The
  default order comes from the dependency graph (``dependencies.py``).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, Sequence

from .dependencies import declared_dependencies, gauss_seidel_order
from .errors import CosimError

if TYPE_CHECKING:
    from .execution import Execution


class SteppingAlgorithm(Protocol):
    name: str

    def bind(self, execution: "Execution") -> None:
        """Check the algorithm against the execution's instances before the run starts."""

    def step(self, execution: "Execution", tick: int, ticks: int) -> None: ...


def _due(execution: "Execution", order: Sequence[str], tick: int) -> list[str]:
    return [name for name in order if tick % execution.rates[name] == 0]


class Jacobi:
    name = "jacobi"

    def bind(self, execution: "Execution") -> None:
        self.order = tuple(execution.instances)

    def step(self, execution: "Execution", tick: int, ticks: int) -> None:
        due = _due(execution, self.order, tick)
        for name in due:
            execution.set_inputs(name, tick, execution.rates[name] * ticks, latest_tick=tick)
        for name in due:
            execution.do_step(name, tick, execution.rates[name] * ticks)
        for name in due:
            execution.read_outputs(name, tick + execution.rates[name] * ticks)


class GaussSeidel:
    name = "gauss-seidel"

    def __init__(self, order: Sequence[str] | None = None) -> None:
        self.requested = tuple(order) if order else None

    def bind(self, execution: "Execution") -> None:
        names = tuple(execution.instances)
        if self.requested is None:
            dependencies = {n: declared_dependencies(execution.archive(n).model_description) for n in names}
            self.order = gauss_seidel_order(names, execution.system.connections, dependencies)
            return
        if sorted(self.requested) != sorted(names):
            raise CosimError(f"Gauss-Seidel order {list(self.requested)} must name every instance "
                             f"exactly once: {list(names)}")
        self.order = self.requested

    def step(self, execution: "Execution", tick: int, ticks: int) -> None:
        for name in _due(execution, self.order, tick):
            length = execution.rates[name] * ticks
            execution.set_inputs(name, tick, length, latest_tick=None)
            execution.do_step(name, tick, length)
            execution.read_outputs(name, tick + length)


def make_algorithm(coupling: str, order: Sequence[str] | None = None) -> SteppingAlgorithm:
    if coupling == Jacobi.name:
        return Jacobi()
    if coupling == GaussSeidel.name:
        return GaussSeidel(order)
    raise CosimError(f"unknown coupling {coupling!r}; expected 'jacobi' or 'gauss-seidel'")
