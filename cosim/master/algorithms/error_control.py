"""Error-controlled communication steps with rollback (step doubling).

From a communication point the whole execution is saved (every FMU's state
through fmi2GetFMUstate, and the master's histories).  It then takes one
step of ``H``, is restored, and takes two steps of ``H/2``.  The difference
of the two results, scaled per value by ``atol + rtol |y|``, estimates the
local error.  If its largest entry is at most 1, the two half steps are
kept (the better result) and the step grows.  Otherwise the execution is
restored and the step is retried smaller.  The new step is
``H * safety * err^(-1/2)``: the local error of first-order coupling goes
as ``H^2``.  It is clipped to a factor of 0.2 to 5 and to the range
``[min_step, max_step]``.

Steps are whole numbers of ticks of ``min_step / 2``, so every step halves
exactly and time stays integer ticks.  A step already at ``min_step`` is
accepted even over tolerance; the step log marks it so.  The step log
records every accepted and rejected step: time, step, error estimate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from cosim.errors import CosimError, RunInterrupted

if TYPE_CHECKING:
    import pandas as pd

    from cosim.master.execution import Execution

MIN_FACTOR, MAX_FACTOR = 0.2, 5.0


@dataclass(frozen=True)
class StepControl:
    rtol: float
    atol: float
    min_step: float
    max_step: float
    safety: float = 0.9
    initial_step: float | None = None

    def __post_init__(self) -> None:
        for name in ("rtol", "atol", "min_step", "max_step", "safety"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.max_step < self.min_step:
            raise ValueError(f"max_step {self.max_step:g} is smaller than min_step {self.min_step:g}")
        if self.safety >= 1.0:
            raise ValueError(f"safety must be below 1, got {self.safety:g}")
        if self.initial_step is not None and not self.min_step <= self.initial_step <= self.max_step:
            raise ValueError(f"initial_step {self.initial_step:g} must lie in [min_step, max_step]")

    @property
    def tick(self) -> float:
        """The execution's base step: half the smallest step."""
        return 0.5 * self.min_step

    @property
    def first_step(self) -> float:
        return self.initial_step or self.min_step

    @property
    def bounds(self) -> str:
        return f"{self.min_step:g} to {self.max_step:g} s"

    def describe(self) -> str:
        """The communication step as configured, for a person: the bounds and the first step, not the tick."""
        return f"error-controlled, {self.bounds} (first {self.first_step:g} s)"

    def describe_tick(self) -> str:
        return f"{self.tick:g} s (min_step / 2: every step is a whole, even number of ticks)"


class StepLog:
    def __init__(self) -> None:
        self.rows: list[tuple[float, float, float, bool, bool]] = []

    def add(self, time: float, step: float, error: float, accepted: bool, at_min_step: bool = False) -> None:
        self.rows.append((time, step, error, accepted, at_min_step))

    def to_dataframe(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.rows, columns=["time", "step", "error", "accepted", "at_min_step"])

    @property
    def accepted(self) -> int:
        return sum(1 for r in self.rows if r[3])

    @property
    def rejected(self) -> int:
        return sum(1 for r in self.rows if not r[3])


def check_rollback(execution: "Execution") -> None:
    """Refuse error control unless every FMU can save and restore its state, and does so faithfully."""
    if any(rate != 1 for rate in execution.rates.values()):
        raise CosimError("error-controlled steps need one communication step for all instances "
                         "(no instance_steps)")
    for flag, need in (("canGetAndSetFMUstate", "fmi2GetFMUstate/fmi2SetFMUstate"),
                       ("canHandleVariableCommunicationStepSize", "variable communication steps")):
        missing = [name for name, i in execution.instances.items()
                   if not getattr(i.model_description.coSimulation, flag)]
        if missing:
            raise CosimError(f"error-controlled steps need {need}; {', '.join(missing)} "
                             f"do(es) not declare {flag}")
    snapshot = execution.save()
    try:
        execution.advance(2)
        first = execution.newest_outputs()
        execution.restore(snapshot)
        execution.advance(2)
        second = execution.newest_outputs()
        execution.restore(snapshot)
    finally:
        execution.free(snapshot)
    if not np.array_equal(first, second):
        k = int(np.argmax(first != second))
        raise CosimError(f"error-controlled steps refused: a save/step/restore/step round trip does not "
                         f"reproduce {execution.output_names[k]} ({first[k]!r} then {second[k]!r})")


def _even(ticks: float, low: int, high: int) -> int:
    return max(low, min(high, 2 * int(ticks // 2)))


def run_error_controlled(execution: "Execution", control: StepControl, end_time: float,
                         log: StepLog, should_stop: Callable[[], str | None] = lambda: None) -> None:
    """Step ``execution`` (whose base step is ``control.tick``) to ``end_time`` under error control.

    Call ``check_rollback`` first: this loop relies on faithful save and restore.
    Breakpoints of the sources are not landed on: steps are whole ticks of min_step / 2.
    """
    end = execution.timebase.ticks(end_time - execution.start_time, "end time minus start time")
    low = 2
    high = max(low, _even(control.max_step / control.tick + 1e-9, low, 1 << 62))
    ticks = _even(control.first_step / control.tick + 1e-9, low, high)
    if end % 2:
        raise CosimError(f"the duration must be a whole number of min_step {control.min_step:g} s")
    while execution.tick < end:
        reason = should_stop()
        if reason is not None:
            raise RunInterrupted(f"{reason} at t = {execution.time:.6g} s")
        ticks = min(ticks, end - execution.tick)
        start_time = execution.time
        snapshot = execution.save()
        try:
            while True:
                execution.advance(ticks)
                big = execution.newest_outputs().copy()
                execution.restore(snapshot)
                execution.advance(ticks // 2)
                execution.advance(ticks // 2)
                small = execution.newest_outputs()
                scale = control.atol + control.rtol * np.maximum(np.abs(small), np.abs(big))
                error = float(np.max(np.abs(small - big) / scale)) if small.size else 0.0
                if not math.isfinite(error):
                    error = math.inf
                factor = MAX_FACTOR if error == 0.0 else min(MAX_FACTOR, max(MIN_FACTOR, control.safety / math.sqrt(error)))
                if error <= 1.0 or ticks == low:
                    log.add(start_time, ticks * control.tick, error, True, error > 1.0)
                    break
                log.add(start_time, ticks * control.tick, error, False)
                execution.restore(snapshot)
                ticks = _even(ticks * factor, low, high)
        finally:
            execution.free(snapshot)
        execution.communicate()
        ticks = _even(ticks * factor, low, high)
