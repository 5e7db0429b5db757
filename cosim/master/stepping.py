"""How a run steps from its start to its stop time: the master chooses the time base and the algorithm.

``plan_stepping`` takes the system, what its FMUs declare and the run's
settings, and gives a ``Stepping``:

- under ``step_control``: error-controlled steps (``ErrorControlled`` over the
  coupling's fixed steps), on a tick of ``min_step / 2``;
- else the coupling's fixed steps (Jacobi or Gauss-Seidel, multi-rate where
  instances have steps of their own), on the communication step, split at the
  sources' breakpoints between communication points (``events.schedule``: the
  tick becomes one that holds them, each lands exactly).  An FMU that cannot
  vary its step gets no split step (a breakpoint acts at the next communication
  point; ``details`` says so), and instances on steps of their own cannot have
  split steps at all (refused).

``Stepping.run`` then steps an execution made with ``tick``, the algorithm and
``exact_times`` to the end.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from cosim.errors import CosimError
from cosim.master.algorithms import events
from cosim.master.algorithms.base import SteppingAlgorithm
from cosim.master.algorithms.error_control import ErrorControlled, StepControl, StepLog
from cosim.master.algorithms.fixed_step import make_algorithm
from cosim.master.capabilities import breakpoint_note, fixed_step_instances
from cosim.master.execution import Execution
from cosim.master.system_spec import SystemSpec


@dataclass(frozen=True)
class Stepping:
    """The execution's base step and algorithm, the ticks whose time is a breakpoint's own float, and the split
    schedule (None: every communication point on the grid of the base step)."""

    tick: float
    algorithm: SteppingAlgorithm
    exact_times: dict[int, float] = field(default_factory=dict)
    schedule: events.Schedule | None = None
    #: what run.json says of the choice (``breakpoints``: where an FMU kept split steps from being taken)
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def step_log(self) -> StepLog | None:
        """Every accepted and rejected step of an error-controlled run; None for the fixed steps."""
        return self.algorithm.log if isinstance(self.algorithm, ErrorControlled) else None

    def run(self, execution: Execution, end_time: float) -> None:
        """Step ``execution`` from its start to ``end_time``."""
        if self.schedule is not None:
            execution.run_points(self.schedule.points())
        else:
            execution.run_until(end_time)


def plan_stepping(system: SystemSpec, descriptions: Mapping[str, Any], duration: float, step: float,
                  coupling: str, order: Sequence[str] | None = None,
                  step_control: StepControl | None = None) -> Stepping:
    """How ``system`` (its FMUs' modelDescriptions by instance) runs for ``duration``; see the module's docstring."""
    fixed = fixed_step_instances(descriptions)
    algorithm = make_algorithm(coupling, order)
    if step_control is not None:
        return Stepping(step_control.tick, ErrorControlled(algorithm, step_control))
    split = events.schedule(duration, step, events.breakpoints(system, duration))
    details = {"breakpoints": breakpoint_note(fixed)} if fixed else {}
    if split is None:
        return Stepping(step, algorithm, details=details)
    if split.splits and fixed:
        return Stepping(step, algorithm, details=details)      # no split step for an FMU that cannot vary its step
    if split.splits and any(spec.step is not None for spec in system.instances):
        raise CosimError(f"sources jump between communication points (at "
                         f"{', '.join(f'{t:g}' for t in list(split.exact.values())[:3])} s); with instances on "
                         f"their own steps the jumps must lie on the base step's grid")
    return Stepping(split.tick, algorithm, split.exact, split if split.splits else None, details)
