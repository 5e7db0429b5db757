"""Event-exact communication points: the master lands on every breakpoint of its sources.

Rule.  A breakpoint ``t_e`` of a source is the time of a step, a square
wave's edge, a table's sample, and so on.  If it falls inside a
communication step, that step is split: the master steps to ``t_e``
exactly, then on to the grid.  Sources are evaluated at each step's start
and held over it, so a jump at ``t_e`` acts from ``t_e`` on, whatever the
step.  The execution's tick becomes the largest one that holds both the step
and every breakpoint, from their exact rational values (to 1e-9 s
resolution).  Each breakpoint's own float is used as the time at its tick.
Runs whose breakpoints all lie on the grid are not changed at all.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Sequence

import numpy as np

from .errors import CosimError
from .system import SystemSpec

#: Times are made rational with denominators up to this: a resolution of 1e-9 s.
RESOLUTION = 10 ** 9
MAX_TICKS = 2 ** 62


@dataclass(frozen=True)
class Schedule:
    """Communication points as ticks of ``tick``; ``exact`` maps a breakpoint's tick to its float time."""

    tick: float
    points: tuple[int, ...]          # ticks of every communication point after the start, increasing
    exact: dict[int, float]

    def times(self) -> np.ndarray:
        return np.array([0.0, *(self.exact.get(p, p * self.tick) for p in self.points)])


def breakpoints(system: SystemSpec, duration: float) -> tuple[float, ...]:
    """Where a source or a connection's perturbation jumps, inside ``(0, duration)``."""
    signals = [s.signal for s in system.sources] + [c.perturbation for c in system.connections if c.perturbation]
    return tuple(sorted({t for signal in signals for t in signal.breakpoints(0.0, duration)}))


def _rational(x: float) -> Fraction:
    return Fraction(x).limit_denominator(RESOLUTION)


def schedule(duration: float, step: float, events: Sequence[float]) -> Schedule | None:
    """The split schedule, or None when every event is on the grid of ``step`` (nothing to split)."""
    h = _rational(step)
    off_grid = [e for e in events if (_rational(e) / h).denominator != 1]
    if not off_grid:
        return None
    values = [h, *(_rational(e) for e in off_grid)]
    denominator = math.lcm(*(v.denominator for v in values))
    g = math.gcd(*(v.numerator * (denominator // v.denominator) for v in values))
    tick = Fraction(g, denominator)
    end = _rational(duration) / tick
    if end.denominator != 1 or end > MAX_TICKS:
        raise CosimError(f"the breakpoints {', '.join(f'{e:g}' for e in off_grid[:5])} s and the step {step:g} s "
                         f"need a time base finer than the duration allows")
    per_step = int(h / tick)
    event_ticks = {int(_rational(e) / tick): e for e in off_grid}
    points = sorted(set(range(per_step, int(end) + 1, per_step)) | set(event_ticks))
    return Schedule(float(tick), tuple(points), event_ticks)


def regular_grid(duration: float, step: float) -> np.ndarray:
    """The communication points from 0 of a run without split steps, computed as the execution does (``n h``)."""
    return np.arange(round(duration / step) + 1) * step


def communication_times(system: SystemSpec, duration: float, step: float) -> np.ndarray:
    """Every communication point of a fixed-step run, breakpoints included."""
    split = schedule(duration, step, breakpoints(system, duration))
    return split.times() if split else regular_grid(duration, step)
