"""Event-exact communication points: the master lands on every breakpoint of its sources.

Rule.  A breakpoint ``t_e`` of a source is the time of a step, a square
wave's edge, a table's sample, and so on.  If it falls inside a
communication step, that step is split: the master steps to ``t_e``
exactly, then on to the grid.  Sources are evaluated at each step's start
and held over it, so a jump at ``t_e`` acts from ``t_e`` on, whatever the
step.  The execution's tick becomes the largest one that holds both the step
and every breakpoint, from their exact rational values (to 1e-9 s
resolution).  Each breakpoint's own float is used as the time at its tick.
A breakpoint on the grid keeps the grid; only the time at its tick is the
breakpoint's own float (``5 * 3e-4`` is 0.0014999999999999998, and a jump at
0.0015 must act there).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Sequence

import numpy as np

from cosim.errors import CosimError
from cosim.master.system import SystemSpec

#: Times are made rational with denominators up to this: a resolution of 1e-9 s.
DENOMINATOR = 10 ** 9
MAX_TICKS = 2 ** 62


@dataclass(frozen=True)
class Schedule:
    """Communication points as ticks of ``tick``; ``exact`` maps a breakpoint's tick to its float time.

    ``points`` is None when every breakpoint lies on the grid: the run steps as
    usual, and only the times at the breakpoints' ticks are their own floats.
    """

    tick: float
    points: tuple[int, ...] | None   # ticks of every communication point after the start, increasing
    exact: dict[int, float]
    duration: float

    def times(self) -> np.ndarray:
        points = self.points if self.points is not None else range(1, round(self.duration / self.tick) + 1)
        return np.array([0.0, *(self.exact.get(p, p * self.tick) for p in points)])


def breakpoints(system: SystemSpec, duration: float) -> tuple[float, ...]:
    """Where a source or a connection's perturbation jumps, inside ``(0, duration)``."""
    signals = [s.signal for s in system.sources] + [c.perturbation for c in system.connections if c.perturbation]
    return tuple(sorted({t for signal in signals for t in signal.breakpoints(0.0, duration)}))


def _rational(x: float) -> Fraction:
    return Fraction(x).limit_denominator(DENOMINATOR)


def schedule(duration: float, step: float, events: Sequence[float]) -> Schedule | None:
    """How to land on ``events``, or None without events.

    An event on the grid of ``step`` keeps the grid, with the event's own float
    as the time at its tick: ``5 * 3e-4`` is 0.0014999999999999998, and a
    jump at 0.0015 must act there.  Events off the grid split steps.
    """
    if not events:
        return None
    h = _rational(step)
    on_grid = {int(_rational(e) / h): e for e in events if (_rational(e) / h).denominator == 1}
    off_grid = [e for e in events if (_rational(e) / h).denominator != 1]
    if not off_grid:
        return Schedule(step, None, on_grid, duration)
    values = [h, *(_rational(e) for e in off_grid)]
    denominator = math.lcm(*(v.denominator for v in values))
    g = math.gcd(*(v.numerator * (denominator // v.denominator) for v in values))
    tick = Fraction(g, denominator)
    end = _rational(duration) / tick
    if end.denominator != 1 or end > MAX_TICKS:
        raise CosimError(f"the breakpoints {', '.join(f'{e:g}' for e in off_grid[:5])} s and the step {step:g} s "
                         f"need a time base finer than the duration allows")
    per_step = int(h / tick)
    event_ticks = {int(_rational(e) / tick): e for e in events}
    points = sorted(set(range(per_step, int(end) + 1, per_step)) | set(event_ticks))
    return Schedule(float(tick), tuple(points), event_ticks, duration)


def regular_grid(duration: float, step: float) -> np.ndarray:
    """The communication points from 0 of a run without split steps, computed as the execution does (``n h``)."""
    return np.arange(round(duration / step) + 1) * step


def communication_times(system: SystemSpec, duration: float, step: float) -> np.ndarray:
    """Every communication point of a fixed-step run, breakpoints included."""
    split = schedule(duration, step, breakpoints(system, duration))
    return split.times() if split is not None else regular_grid(duration, step)
