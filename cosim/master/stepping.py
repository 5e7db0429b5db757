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
  split steps at all (refused).  A duration that is not a whole number of steps
  ends with a shorter step, to the stop time exactly (its tick's time is given
  exactly), where every FMU can vary its step and none has a step of its own
  (refused otherwise, with the reason); a breakpoint inside that last step acts
  at its end.

``Stepping.run`` then steps an execution made with the algorithm and
``Stepping.timebase`` (the tick, the exact times, the grid) to the end.
"""
from __future__ import annotations

import dataclasses
import itertools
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
from cosim.master.timebase import TimeBase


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
    #: the tick of the stop time after a shorter last step (its time in ``exact_times``), or None
    final: int | None = None
    #: with split steps, the communication step and its ticks (``TimeBase``: a grid point's time is ``n * step``)
    grid: tuple[float, int] | None = None

    def timebase(self, start: float = 0.0) -> TimeBase:
        """The execution's time base for a run from ``start``: the tick, the exact times, the grid."""
        return TimeBase(self.tick, start, dict(self.exact_times), *(self.grid or (None, 1)))

    @property
    def step_log(self) -> StepLog | None:
        """Every accepted and rejected step of an error-controlled run; None for the fixed steps."""
        return self.algorithm.log if isinstance(self.algorithm, ErrorControlled) else None

    def run(self, execution: Execution, end_time: float) -> None:
        """Step ``execution`` from its start to ``end_time``."""
        if self.schedule is not None:
            execution.run_points(itertools.chain(self.schedule.points(), [self.final] if self.final else []))
        else:
            execution.run_until(end_time)


def plan_stepping(system: SystemSpec, descriptions: Mapping[str, Any], duration: float, step: float,
                  coupling: str, order: Sequence[str] | None = None,
                  step_control: StepControl | None = None, start: float = 0.0, stop: float | None = None) -> Stepping:
    """How ``system`` (its FMUs' modelDescriptions by instance) runs for ``duration`` from ``start``; see the
    module's docstring.  The exact times are the run's own (a breakpoint's time as its signal gives it, the stop
    time after a shorter last step ``stop``, default ``start + duration``)."""
    fixed = fixed_step_instances(descriptions)
    algorithm = make_algorithm(coupling, order)
    if step_control is not None:
        return Stepping(step_control.tick, ErrorControlled(algorithm, step_control))
    whole, partial, _ = events.span_of(duration, step)
    if partial:
        _check_shorter_last_step(system, duration, step, fixed)
    split = events.run_schedule(system, duration, step, start)
    details = {"breakpoints": breakpoint_note(fixed)} if fixed else {}
    if split is None or (split.splits and fixed):           # no split step for an FMU that cannot vary its step
        stepping = Stepping(step, algorithm, details=details)
    elif split.splits and any(spec.step is not None for spec in system.instances):
        raise CosimError(f"sources jump between communication points (at "
                         f"{', '.join(f'{t:g}' for t in list(split.exact.values())[:3])} s); with instances on "
                         f"their own steps the jumps must lie on the base step's grid")
    else:
        stepping = Stepping(split.tick, algorithm, split.exact, split if split.splits else None, details,
                            grid=(step, split.per_step) if split.per_step > 1 else None)
    if not partial:
        return stepping
    final = events.final_tick(stepping.schedule, whole)
    stop = start + duration if stop is None else stop
    return dataclasses.replace(stepping, exact_times={**stepping.exact_times, final: stop}, final=final)


def _check_shorter_last_step(system: SystemSpec, duration: float, step: float, fixed: Sequence[str]) -> None:
    """A duration that is no whole number of steps ends with a shorter step: refused where an FMU cannot take it."""
    where = f"the duration {duration:g} s is not a whole number of steps of {step:g} s"
    if fixed:
        raise CosimError(f"{where}, and {', '.join(fixed)} cannot take the shorter last step that would end the run "
                         f"(canHandleVariableCommunicationStepSize=\"false\"): give a duration of whole steps")
    own = [spec.name for spec in system.instances if spec.step is not None]
    if own:
        raise CosimError(f"{where}, and {', '.join(own)} step on steps of their own: with them the duration must be a "
                         f"whole number of every instance's step")
