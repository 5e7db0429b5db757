"""The fixed-step algorithms: Jacobi and Gauss-Seidel, both multi-rate (``base.py`` has the protocol).

* Jacobi: every due instance gets its inputs from samples at or before the
  step's start, then all step.  A connection acts with the delay of one
  producer step, and the instances could step in parallel.
* Gauss-Seidel: due instances step one after another in ``order``; each gets
  the newest values, including those of instances that already stepped.  The
  default order comes from the dependency graph (``dependencies.py``).
"""
from __future__ import annotations

from typing import Sequence

from cosim.errors import CosimError, close_matches
from cosim.master.algorithms.base import AlgorithmHost, SteppingAlgorithm, due_schedule
from cosim.master.algorithms.dependencies import declared_dependencies, gauss_seidel_order


class Jacobi:
    name = "jacobi"

    def bind(self, host: AlgorithmHost) -> None:
        self.order = host.instance_names()

    def initialize(self, host: AlgorithmHost) -> None:
        self._due = due_schedule(host, self.order)

    def step(self, host: AlgorithmHost, tick: int, ticks: int) -> None:
        due = self._due[tick % host.macro_ticks]
        for name in due:
            host.set_inputs(name, tick, host.rates[name] * ticks, latest_tick=tick)
        for name in due:
            host.do_step(name, tick, host.rates[name] * ticks)
        for name in due:
            host.read_outputs(name, tick + host.rates[name] * ticks)


class GaussSeidel:
    name = "gauss-seidel"

    def __init__(self, order: Sequence[str] | None = None) -> None:
        self.requested = tuple(order) if order else None

    def bind(self, host: AlgorithmHost) -> None:
        names = host.instance_names()
        if self.requested is None:
            dependencies = {n: declared_dependencies(host.model_description(n)) for n in names}
            self.order = gauss_seidel_order(names, host.system.connections, dependencies)
            return
        if sorted(self.requested) != sorted(names):
            strangers = "".join(f"; {n!r} is no instance{close_matches(n, names)}"
                                for n in self.requested if n not in names)
            raise CosimError(f"Gauss-Seidel order {list(self.requested)} must name every instance "
                             f"exactly once: {list(names)}{strangers}")
        self.order = self.requested

    def initialize(self, host: AlgorithmHost) -> None:
        steps = {name: host.instance_step(name) for name in self.order}
        self._due = tuple(tuple((steps[name], host.rates[name]) for name in due) for due in due_schedule(host, self.order))

    def step(self, host: AlgorithmHost, tick: int, ticks: int) -> None:
        for step, rate in self._due[tick % host.macro_ticks]:
            step(tick, rate * ticks)


def make_algorithm(coupling: str, order: Sequence[str] | None = None) -> SteppingAlgorithm:
    if coupling == Jacobi.name:
        return Jacobi()
    if coupling == GaussSeidel.name:
        return GaussSeidel(order)
    raise CosimError(f"unknown coupling {coupling!r}; expected 'jacobi' or 'gauss-seidel'")
