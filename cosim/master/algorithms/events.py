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

import dataclasses
import math
from dataclasses import dataclass
from decimal import Decimal
from fractions import Fraction
from typing import Iterator, Sequence

import numpy as np

from cosim.errors import CosimError
from cosim.master.system_spec import SystemSpec
from cosim.master.timebase import TimeBase, steps_in

#: Times are made rational with denominators up to this: a resolution of 1e-9 s.
DENOMINATOR = 10 ** 9
MAX_TICKS = 2 ** 62


@dataclass(frozen=True)
class Schedule:
    """Communication points as ticks of ``tick``; ``exact`` maps a breakpoint's tick to its float time.

    Without ``splits`` every breakpoint lies on the grid: the run steps as
    usual, and only the times at the breakpoints' ticks are their own floats.
    With them, ``points()`` gives every communication point after the start,
    the grid (every ``per_step`` ticks up to ``end``) merged with the
    off-grid breakpoints' ticks (``extra``), one at a time: a long run with a
    few breakpoints costs no memory per step.
    """

    tick: float
    exact: dict[int, float]
    duration: float
    per_step: int = 1
    end: int = 0
    extra: np.ndarray | None = None   # the off-grid breakpoints' ticks, sorted; None: no split steps
    #: the communication step: a grid point's time is ``n * step`` (as without breakpoints, and as FMPy's
    #: ``start + n * h``), whatever tick the breakpoints ask for
    step: float = 0.0

    @property
    def splits(self) -> bool:
        return self.extra is not None

    def points(self) -> Iterator[int]:
        """Every communication point's tick after the start, increasing."""
        if self.extra is None:
            yield from range(1, round(self.duration / self.tick) + 1)
            return
        extra, k = self.extra.tolist(), 0
        for grid in range(self.per_step, self.end + 1, self.per_step):
            while k < len(extra) and extra[k] < grid:
                yield extra[k]
                k += 1
            yield grid
        yield from extra[k:]

    def times(self) -> np.ndarray:
        base = TimeBase(self.tick, 0.0, self.exact, self.step or None, self.per_step)
        return np.array([0.0, *(base.time(p) for p in self.points())])


def breakpoints(system: SystemSpec, duration: float, start: float = 0.0) -> tuple[float, ...]:
    """Where a source or a connection's perturbation jumps, inside ``(start, start + duration)``."""
    signals = [s.signal for s in system.sources] + [c.perturbation for c in system.connections if c.perturbation]
    return tuple(sorted({t for signal in signals for t in signal.breakpoints(start, start + duration)}))


Rational = tuple[int, int]


def rational(x: float) -> Rational:
    """``x`` as (numerator, denominator): the decimal it is written as (``repr``) if that has a denominator up to
    DENOMINATOR, else the nearest fraction with one.

    A time is the decimal a person wrote: 9.79996913 is 979996913/10**8, not the fraction nearest its binary
    float (that one has a denominator of its own, and thousands of such times together need a tick no run can
    hold).
    """
    numerator, denominator = Decimal(repr(x)).as_integer_ratio()
    if denominator > DENOMINATOR:
        nearest = Fraction(x).limit_denominator(DENOMINATOR)
        numerator, denominator = nearest.numerator, nearest.denominator
    return numerator, denominator


class TickFinder:
    """The largest tick that holds a run's step and every off-grid event given to ``add``, kept as they come.

    The tick is ``g / d`` in integers; an event costs a gcd (and an lcm when its denominator is new), and
    ``add`` refuses the events as soon as the run would last more than MAX_TICKS ticks: it never builds the
    huge numbers thousands of unrelated denominators make.
    """

    def __init__(self, duration: float, step: float) -> None:
        self.duration, self.step = duration, step
        self._duration, self._step = rational(duration), rational(step)
        self._g, self._d = self._step

    def grid_tick(self, event: Rational) -> int | None:
        """The event's number of steps from the start, or None if it is off the grid of the step."""
        (n, d), (hn, hd) = event, self._step
        whole, rest = divmod(n * hd, d * hn)
        return None if rest else whole

    def add(self, off_grid: Sequence[tuple[float, Rational]]) -> None:
        """Make the tick hold the events of ``off_grid`` (each with its rational), or a CosimError naming them."""
        g, d = self._g, self._d
        dn, dd = self._duration
        for _, (n, e_d) in off_grid:
            if d % e_d:
                common = d // math.gcd(d, e_d) * e_d
                g, d = g * (common // d), common
            g = math.gcd(g, n * (d // e_d))
            if dn * d > MAX_TICKS * dd * g:           # duration / tick > MAX_TICKS
                self._refuse(off_grid)
        reduce = math.gcd(g, d)
        self._g, self._d = g // reduce, d // reduce

    def end(self, last_added: Sequence[tuple[float, Rational]]) -> int:
        """The duration in ticks; the events ``last_added`` are named if it is not a whole number."""
        whole, rest = divmod(self._duration[0] * self._d, self._duration[1] * self._g)
        if rest:
            self._refuse(last_added)
        return whole

    @property
    def tick(self) -> float:
        return float(Fraction(self._g, self._d))

    @property
    def per_step(self) -> int:
        return self.tick_of(self._step)

    def tick_of(self, event: Rational) -> int:
        """An event's tick (one the tick holds)."""
        return event[0] * self._d // (event[1] * self._g)

    def _refuse(self, events: Sequence[tuple[float, Rational]]) -> None:
        raise CosimError(f"the breakpoints {', '.join(f'{e:g}' for e, _ in events[:5])} s and the step "
                         f"{self.step:g} s need a time base finer than the duration allows")


def schedule(duration: float, step: float, events: Sequence[float]) -> Schedule | None:
    """How to land on ``events``, or None without events.

    An event on the grid of ``step`` keeps the grid, with the event's own float
    as the time at its tick: ``5 * 3e-4`` is 0.0014999999999999998, and a
    jump at 0.0015 must act there.  Events off the grid split steps.  The cost
    is O(n log n) in the events: the grid and the events' ticks are merged as
    the run goes (``Schedule.points``), and nothing is made per tick.
    """
    if not events:
        return None
    finder = TickFinder(duration, step)
    rationals = [rational(e) for e in events]
    grid_ticks = [finder.grid_tick(r) for r in rationals]
    off_grid = [(e, r) for e, r, n in zip(events, rationals, grid_ticks) if n is None]
    if not off_grid:
        return Schedule(step, {n: e for e, n in zip(events, grid_ticks)}, duration)
    finder.add(off_grid)
    end = finder.end(off_grid)
    event_ticks = {finder.tick_of(r): e for e, r in zip(events, rationals)}
    ticks = np.fromiter(event_ticks, dtype=np.int64, count=len(event_ticks))
    extra = np.unique(ticks[ticks % finder.per_step != 0])
    return Schedule(finder.tick, event_ticks, duration, finder.per_step, end, extra, step)


def regular_grid(duration: float, step: float) -> np.ndarray:
    """The communication points from 0 of a run without split steps, computed as the execution does (``n h``)."""
    return np.arange(round(duration / step) + 1) * step


def span_of(duration: float, step: float) -> tuple[int, bool, float]:
    """A run's whole steps, whether a shorter last step ends it (a duration off the grid), and the span of the
    whole steps: what its schedule's grid covers (``step`` <= ``duration``, so at least one whole step)."""
    whole, partial = steps_in(duration, step)
    return whole, partial, (whole * step if partial else duration)


def run_schedule(system: SystemSpec, duration: float, step: float, start: float = 0.0) -> Schedule | None:
    """The schedule of a fixed-step run from ``start`` (None: the grid alone): every breakpoint of the run lands,
    one in a shorter last step too, and each breakpoint's tick has the breakpoint's own time (the schedule counts
    from 0: a breakpoint enters it as its time from the start)."""
    _, _, span = span_of(duration, step)
    since_start = {t - start: t for t in breakpoints(system, duration, start)}
    split = schedule(span, step, tuple(since_start))
    if split is None:
        return None
    return dataclasses.replace(split, exact={tick: since_start.get(t, start + t) for tick, t in split.exact.items()})


def final_tick(split: Schedule | None, whole: int) -> int:
    """The tick of the stop time after a shorter last step: past the last whole step and every breakpoint."""
    if split is None or not split.splits:
        return whole + 1
    return max(split.end, int(split.extra[-1]) if len(split.extra) else 0) + 1


def communication_times(system: SystemSpec, duration: float, step: float) -> np.ndarray:
    """Every communication point of a fixed-step run, breakpoints included, and the stop time after a shorter last
    step where the duration is not a whole number of steps (``stepping.py``)."""
    _, partial, span = span_of(duration, step)
    split = run_schedule(system, duration, step)
    times = split.times() if split is not None else regular_grid(span, step)
    return np.append(times, duration) if partial else times
