"""The valid range of a number, written once: the models check their parameters with it, and a Monte Carlo
sweep checks that a distribution cannot draw outside it (``cosim.scenario.value_ranges``)."""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Range:
    """The numbers from ``low`` to ``high``; an open end excludes its bound (an infinite end is always open)."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    @property
    def bounded(self) -> bool:
        return math.isfinite(self.low) or math.isfinite(self.high)

    def contains(self, value: float) -> bool:
        """Whether a finite ``value`` is in the range."""
        return (math.isfinite(value) and (value > self.low or (value == self.low and not self.low_open))
                and (value < self.high or (value == self.high and not self.high_open)))

    def includes(self, other: "Range") -> bool:
        """Whether every number of ``other`` is in this range."""
        low = other.low > self.low or (other.low == self.low and (other.low_open or not self.low_open
                                                                  or math.isinf(self.low)))
        high = other.high < self.high or (other.high == self.high and (other.high_open or not self.high_open
                                                                       or math.isinf(self.high)))
        return low and high

    def __str__(self) -> str:
        parts = []
        if math.isfinite(self.low):
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if math.isfinite(self.high):
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        return " and ".join(parts) if parts else "any finite number"


ANY = Range()
POSITIVE = Range(0.0, low_open=True)
NON_NEGATIVE = Range(0.0)
FRACTION = Range(0.0, 1.0, low_open=True, high_open=True)


def check(name: str, value: float, valid: Range, why: str = "") -> None:
    """Raises ValueError naming ``name``, the range and ``value`` when the value is not finite or not in it."""
    if not valid.contains(value):
        what = f"a finite number {valid}" if valid.bounded else "finite"
        raise ValueError(f"{name} must be {what}{f' ({why})' if why else ''}, got {value!r}")
