"""Time as integer ticks of a base step, so that it never drifts.

Every time the master uses is ``start + n * tick`` for an integer ``n``:
one multiplication, never a running sum, so after a million steps the time
is exactly ``start + 1e6 * tick`` as the float product gives it.  Each
instance steps a whole number of ticks (its rate); a step that is not a
whole number of ticks is refused.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from cosim.errors import CosimError

#: How close (relative) a ratio must be to an integer to count as one.
RATIO_TOLERANCE = 1e-9
#: Times are resolved to this (events.py makes them exact rationals at this resolution).
RESOLUTION = 1e-9


def whole_ratio(value: float, unit: float) -> int | None:
    """``value / unit`` if it is a whole number >= 1 (within RATIO_TOLERANCE), else None.

    The loader, the time base and the multi-rate check all ask this one question.
    """
    ratio = value / unit
    n = round(ratio)
    if n < 1 or abs(ratio - n) > RATIO_TOLERANCE * max(1.0, ratio):
        return None
    return n


def steps_in(duration: float, step: float) -> tuple[int, bool]:
    """How many whole steps of ``step`` a run of ``duration`` takes, and whether a shorter last step ends it (a stop
    time that is not a whole number of steps, as FMPy and libcosim take it)."""
    whole = whole_ratio(duration, step)
    if whole is not None:
        return whole, False
    return math.floor(duration / step), True


@dataclass(frozen=True)
class TimeBase:
    tick: float
    start: float = 0.0
    #: ticks whose time is given exactly (a source's breakpoint: see ``events.py``)
    exact: dict[int, float] = field(default_factory=dict)
    #: with split steps, the communication step and its ticks: a grid point's time is ``start + n * step``, the
    #: float it has in a run without them (and in FMPy's), not ``n * per_step * tick``
    step: float | None = None
    per_step: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tick) and self.tick > 0.0):
            raise CosimError(f"base step must be a finite number > 0, got {self.tick!r}")

    def time(self, ticks: int) -> float:
        if self.exact:
            exact = self.exact.get(ticks)
            if exact is not None:
                return exact
        if self.per_step > 1:
            steps, rest = divmod(ticks, self.per_step)
            if not rest:
                return self.start + steps * self.step
        return self.start + ticks * self.tick

    def ticks(self, duration: float, what: str) -> int:
        """``duration`` as a whole number of ticks, or a clear error naming ``what``."""
        n = whole_ratio(duration, self.tick)
        if n is None:
            raise CosimError(f"{what} {duration!r} s is not a whole number (>= 1) of the base step "
                             f"{self.tick!r} s (ratio {duration / self.tick:.12g})")
        return n
