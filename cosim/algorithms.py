"""Stepping algorithms: how one communication step of an execution is taken.

An algorithm only orders the execution's primitives (set inputs, step, read
outputs); the execution owns the instances and the exchanged values.

* Jacobi: every instance gets its inputs from the outputs of the last
  communication point, then all step.  A connection therefore acts with the
  delay of one step, and instances could step in parallel.
* Gauss-Seidel: instances step one after another in ``order``; each gets the
  outputs of those that already stepped to ``t + h``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, Sequence

from .errors import CosimError

if TYPE_CHECKING:
    from .execution import Execution


class SteppingAlgorithm(Protocol):
    name: str

    def bind(self, instance_names: Sequence[str]) -> None:
        """Check the algorithm against the instances before the run starts."""

    def step(self, execution: "Execution", time: float, step_size: float) -> None: ...


class Jacobi:
    name = "jacobi"

    def bind(self, instance_names: Sequence[str]) -> None:
        self.order = tuple(instance_names)

    def step(self, execution: "Execution", time: float, step_size: float) -> None:
        for name in self.order:
            execution.set_inputs(name)
        for name in self.order:
            execution.do_step(name, time, step_size)
        for name in self.order:
            execution.read_outputs(name)


class GaussSeidel:
    name = "gauss-seidel"

    def __init__(self, order: Sequence[str] | None = None) -> None:
        self.requested = tuple(order) if order else None

    def bind(self, instance_names: Sequence[str]) -> None:
        if self.requested is None:
            self.order = tuple(instance_names)
            return
        if sorted(self.requested) != sorted(instance_names):
            raise CosimError(f"Gauss-Seidel order {list(self.requested)} must name every instance "
                             f"exactly once: {list(instance_names)}")
        self.order = self.requested

    def step(self, execution: "Execution", time: float, step_size: float) -> None:
        for name in self.order:
            execution.set_inputs(name)
            execution.do_step(name, time, step_size)
            execution.read_outputs(name)


def make_algorithm(coupling: str, order: Sequence[str] | None = None) -> SteppingAlgorithm:
    if coupling == Jacobi.name:
        return Jacobi()
    if coupling == GaussSeidel.name:
        return GaussSeidel(order)
    raise CosimError(f"unknown coupling {coupling!r}; expected 'jacobi' or 'gauss-seidel'")
