"""Error-controlled communication steps with rollback (step doubling): an algorithm of its own (``ErrorControlled``).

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
from typing import TYPE_CHECKING, Iterable

import numpy as np

from cosim.errors import CosimError
from cosim.master.algorithms.base import AlgorithmHost, SteppingAlgorithm

if TYPE_CHECKING:
    import pandas as pd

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


def check_rollback(host: AlgorithmHost, algorithm: SteppingAlgorithm) -> None:
    """Refuse error control unless every FMU can save and restore its state, and does so faithfully: a
    save/step/restore/step round trip of two ticks with ``algorithm``'s steps must give the same outputs."""
    if any(rate != 1 for rate in host.rates.values()):
        raise CosimError("error-controlled steps need one communication step for all instances "
                         "(no instance_steps)")
    for flag, need in (("canGetAndSetFMUstate", "fmi2GetFMUstate/fmi2SetFMUstate"),
                       ("canHandleVariableCommunicationStepSize", "variable communication steps")):
        missing = [name for name in host.instance_names() if not getattr(host.model_description(name).coSimulation,
                                                                          flag)]
        if missing:
            raise CosimError(f"error-controlled steps need {need}; {', '.join(missing)} "
                             f"do(es) not declare {flag}")
    tick = host.tick
    snapshot = host.save()
    try:
        algorithm.step(host, tick, 2)
        first = host.newest_outputs()
        host.restore(snapshot)
        algorithm.step(host, tick, 2)
        second = host.newest_outputs()
        host.restore(snapshot)
    finally:
        host.free(snapshot)
    if not np.array_equal(first, second):
        k = int(np.argmax(first != second))
        raise CosimError(f"error-controlled steps refused: a save/step/restore/step round trip does not "
                         f"reproduce {host.output_names[k]} ({first[k]!r} then {second[k]!r})")


def _even(ticks: float, low: int, high: int) -> int:
    return max(low, min(high, 2 * int(ticks // 2)))


class ErrorControlled:
    """Error-controlled steps (the module's docstring) over the fixed steps of ``inner``: each attempt is one of its
    steps of ``H`` and two of ``H/2``, from a saved state.  The execution's base step must be ``control.tick``;
    ``log`` records every accepted and rejected step."""

    def __init__(self, inner: SteppingAlgorithm, control: StepControl) -> None:
        self.inner = inner
        self.control = control
        self.name = inner.name
        self.log = StepLog()
        self._low = 2
        self._high = max(self._low, _even(control.max_step / control.tick + 1e-9, self._low, 1 << 62))
        self._ticks = _even(control.first_step / control.tick + 1e-9, self._low, self._high)

    def bind(self, host: AlgorithmHost) -> None:
        self.inner.bind(host)

    def initialize(self, host: AlgorithmHost) -> None:
        """The inner algorithm's set-up, then the round trip every attempt relies on (``check_rollback``)."""
        self.inner.initialize(host)
        check_rollback(host, self.inner)

    def communication_points(self, host: AlgorithmHost, tick: int, end: int) -> Iterable[int]:
        """The end only: every accepted step on the way is a communication point of its own."""
        if end % 2:
            raise CosimError(f"the duration must be a whole number of min_step {self.control.min_step:g} s")
        return (end,)

    def block_stepping(self, host: AlgorithmHost) -> str:
        return "error-controlled steps are chosen one at a time, each from the last"

    def step(self, host: AlgorithmHost, tick: int, ticks: int) -> int:
        """One accepted step of at most ``ticks`` (as large as the error allows): tried, rolled back and retried
        smaller until its error estimate is within tolerance, or it is at ``min_step``."""
        ticks -= ticks % 2                            # a step halves exactly: a whole, even number of ticks
        if ticks < self._low:
            raise CosimError(f"an error-controlled step takes at least {self._low} ticks (min_step), not {ticks}")
        control, inner = self.control, self.inner
        size = min(self._ticks, ticks)
        start_time = host.timebase.time(tick)
        snapshot = host.save()
        try:
            while True:
                inner.step(host, tick, size)
                big = host.newest_outputs().copy()
                host.restore(snapshot)
                inner.step(host, tick, size // 2)
                inner.step(host, tick + size // 2, size // 2)
                small = host.newest_outputs()
                scale = control.atol + control.rtol * np.maximum(np.abs(small), np.abs(big))
                error = float(np.max(np.abs(small - big) / scale)) if small.size else 0.0
                if not math.isfinite(error):
                    error = math.inf
                factor = (MAX_FACTOR if error == 0.0
                          else min(MAX_FACTOR, max(MIN_FACTOR, control.safety / math.sqrt(error))))
                if error <= 1.0 or size == self._low:
                    self.log.add(start_time, size * control.tick, error, True, error > 1.0)
                    break
                self.log.add(start_time, size * control.tick, error, False)
                host.restore(snapshot)
                size = _even(size * factor, self._low, self._high)
        finally:
            host.free(snapshot)
        self._ticks = _even(size * factor, self._low, self._high)
        return size
