"""The fixed-step algorithms: Jacobi and Gauss-Seidel, both multi-rate (``base.py`` has the protocol).

Both let the manipulators act at each step's start (``host.act``), and both are the compiled loop's steps
where every instance is on the base step (``block_stepping``).

* Jacobi: every due instance gets its inputs from samples at or before the
  step's start.  A connection acts with the delay of one producer step, and
  the instances could step in parallel.  They step one after another, each
  fed, stepped and read at once: as none sees the
  samples another has just computed, the order changes no value.
* Gauss-Seidel: due instances step one after another in ``order``; each gets
  the newest values, including those of instances that already stepped.  The
  default order comes from the dependency graph (``dependencies.py``).
"""
from __future__ import annotations

from typing import Iterable, Sequence

from cosim.errors import CosimError, close_matches
from cosim.master.algorithms.base import AlgorithmHost, BlockStepping, SteppingAlgorithm, due_schedule
from cosim.master.algorithms.dependencies import declared_dependencies, gauss_seidel_order


class _InstanceSteps:
    """Steps the due instances in ``order``, each fed (from the samples at or before the step's start if
    ``from_start``, else the newest), stepped and read at once.

    Its steps are the compiled loop's too (``block_stepping``) where every instance is on the base step.  A subclass
    that steps otherwise (its own ``step``) is not compiled unless it says how (its own ``block_stepping``)."""

    order: Sequence[str]
    from_start = False

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "step" in vars(cls) and "block_stepping" not in vars(cls):
            cls.block_stepping = _InstanceSteps._own_steps

    def initialize(self, host: AlgorithmHost) -> None:
        self._due = tuple(tuple((name, host.rates[name]) for name in due) for due in due_schedule(host, self.order))

    def communication_points(self, host: AlgorithmHost, tick: int, end: int) -> Iterable[int]:
        """Every base tick: a multi-rate execution records the slow instances' holds between their steps."""
        return range(tick + 1, end + 1)

    def step(self, host: AlgorithmHost, tick: int, ticks: int) -> int:
        host.act(tick)
        latest = tick if self.from_start else None
        for name, rate in self._due[tick % host.macro_ticks]:
            length = rate * ticks
            host.set_inputs(name, tick, length, latest)
            host.do_step(name, tick, length)
            host.read_outputs(name, tick + length)
        return ticks

    def block_stepping(self, host: AlgorithmHost) -> BlockStepping | str:
        if host.macro_ticks != 1:
            return "an instance steps on a step of its own"
        return BlockStepping(tuple(self.order), self.from_start)

    def _own_steps(self, host: AlgorithmHost) -> str:
        return f"the algorithm {type(self).__name__} takes steps of its own (it gives no block_stepping)"


class Jacobi(_InstanceSteps):
    name = "jacobi"
    from_start = True

    def bind(self, host: AlgorithmHost) -> None:
        self.order = host.instance_names()


class GaussSeidel(_InstanceSteps):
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


def make_algorithm(coupling: str, order: Sequence[str] | None = None) -> SteppingAlgorithm:
    if coupling == Jacobi.name:
        return Jacobi()
    if coupling == GaussSeidel.name:
        return GaussSeidel(order)
    raise CosimError(f"unknown coupling {coupling!r}; expected 'jacobi' or 'gauss-seidel'")
