"""Time signals for references and disturbances, each with its time derivative.

The controller needs the reference velocity, so every signal gives ``value(t)``
and ``derivative(t)`` in closed form (a table: the slope of its segment).  A
jump's derivative is zero: its Dirac impulse is not representable, and a
reference step is a setpoint change.  ``breakpoints(start, end)`` lists the
times in ``(start, end)`` where a signal or its derivative jumps.  A
variable-step solver (the monolithic model) stops there instead of stepping
across, and the master lands a communication point on each one.
``breakpoint_count(start, end)`` says how many there are without listing them
(at most one more at either end), so the scenario loader can refuse a run of
too many before any is made.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import numpy as np


class Signal(Protocol):
    """A function of time: the master may evaluate it at any time, more than once, and before the step that
    uses the value (the compiled step loop evaluates a block's values before the block)."""

    def value(self, t: float) -> float: ...

    def derivative(self, t: float) -> float: ...

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]: ...

    #: every kind here has it; the master does not need it (a signal of your own may leave it out)
    def breakpoint_count(self, start: float, end: float) -> int: ...


def _inside(times, start: float, end: float) -> tuple[float, ...]:
    return tuple(t for t in times if start < t < end)


def _periodic(first: float, period: float, offsets: Sequence[float], start: float, end: float) -> tuple[float, ...]:
    """``first + k period + offset`` for every integer k and offset, inside ``(start, end)``."""
    k = math.floor((start - first) / period) - 1
    times = []
    while first + k * period <= end:
        times += [t for t in (first + k * period + o for o in offsets) if start < t < end]
        k += 1
    return tuple(sorted(times))


def _periodic_count(first: float, period: float, offsets: Sequence[float], start: float, end: float) -> int:
    """How many times ``_periodic`` gives, to within one per offset, without listing them (2**62 per offset if
    more: a count no run can take)."""
    count = 0
    for o in offsets:
        low, high = (start - first - o) / period, (end - first - o) / period
        count += (max(0, math.ceil(high) - math.floor(low) - 1) if max(abs(low), abs(high)) < 2.0 ** 62
                  else 2 ** 62)
    return count


@dataclass(frozen=True)
class Constant:
    level: float

    def value(self, t: float) -> float:
        return self.level

    def derivative(self, t: float) -> float:
        return 0.0

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return ()

    def breakpoint_count(self, start: float, end: float) -> int:
        return 0


@dataclass(frozen=True)
class Step:
    """``before`` for ``t < time``, ``after`` from ``time`` on."""

    time: float
    before: float
    after: float

    def value(self, t: float) -> float:
        return self.after if t >= self.time else self.before

    def derivative(self, t: float) -> float:
        return 0.0

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return _inside((self.time,), start, end)

    def breakpoint_count(self, start: float, end: float) -> int:
        return len(self.breakpoints(start, end))


@dataclass(frozen=True)
class Ramp:
    """``initial`` until ``start_time``, then rising by ``slope`` per second."""

    slope: float
    start_time: float = 0.0
    initial: float = 0.0

    def value(self, t: float) -> float:
        return self.initial + self.slope * max(0.0, t - self.start_time)

    def derivative(self, t: float) -> float:
        return self.slope if t >= self.start_time else 0.0

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return _inside((self.start_time,), start, end)

    def breakpoint_count(self, start: float, end: float) -> int:
        return len(self.breakpoints(start, end))


@dataclass(frozen=True)
class Sinusoid:
    """``offset + amplitude * sin(angular_frequency * t + phase)``.

    A cosine is the same signal with ``phase + pi/2``.
    """

    amplitude: float
    angular_frequency: float
    phase: float = 0.0
    offset: float = 0.0

    def value(self, t: float) -> float:
        return self.offset + self.amplitude * math.sin(self.angular_frequency * t + self.phase)

    def derivative(self, t: float) -> float:
        return self.amplitude * self.angular_frequency * math.cos(self.angular_frequency * t + self.phase)

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return ()

    def breakpoint_count(self, start: float, end: float) -> int:
        return 0


@dataclass(frozen=True)
class Square:
    """``offset + amplitude`` for the first ``duty`` of each period from ``delay``, ``offset - amplitude`` after."""

    amplitude: float
    period: float
    duty: float = 0.5
    offset: float = 0.0
    delay: float = 0.0

    def _phase(self, t: float) -> float:
        return ((t - self.delay) / self.period) % 1.0

    def value(self, t: float) -> float:
        return self.offset + (self.amplitude if self._phase(t) < self.duty else -self.amplitude)

    def derivative(self, t: float) -> float:
        return 0.0

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return _periodic(self.delay, self.period, (0.0, self.duty * self.period), start, end)

    def breakpoint_count(self, start: float, end: float) -> int:
        return _periodic_count(self.delay, self.period, (0.0, self.duty * self.period), start, end)


@dataclass(frozen=True)
class Triangle:
    """From ``offset - amplitude`` up to ``offset + amplitude`` in half a period and back, from ``delay``."""

    amplitude: float
    period: float
    offset: float = 0.0
    delay: float = 0.0

    def _phase(self, t: float) -> float:
        return ((t - self.delay) / self.period) % 1.0

    def value(self, t: float) -> float:
        p = self._phase(t)
        rise = 4.0 * p - 1.0 if p < 0.5 else 3.0 - 4.0 * p
        return self.offset + self.amplitude * rise

    def derivative(self, t: float) -> float:
        slope = 4.0 * self.amplitude / self.period
        return slope if self._phase(t) < 0.5 else -slope

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return _periodic(self.delay, self.period, (0.0, 0.5 * self.period), start, end)

    def breakpoint_count(self, start: float, end: float) -> int:
        return _periodic_count(self.delay, self.period, (0.0, 0.5 * self.period), start, end)


@dataclass(frozen=True)
class Chirp:
    """``offset + amplitude sin(phi(t))``, the frequency rising linearly from ``f0`` to ``f1`` [Hz] over ``sweep_time``.

    After ``sweep_time`` the frequency stays at ``f1``.
    """

    amplitude: float
    f0: float
    f1: float
    sweep_time: float
    phase: float = 0.0
    offset: float = 0.0

    def _phi(self, t: float) -> tuple[float, float]:
        """Phase and its rate at ``t``."""
        rate = (self.f1 - self.f0) / self.sweep_time
        if t <= self.sweep_time:
            return (self.phase + 2.0 * math.pi * (self.f0 * t + 0.5 * rate * t * t),
                    2.0 * math.pi * (self.f0 + rate * t))
        at_end = self.phase + 2.0 * math.pi * (self.f0 * self.sweep_time + 0.5 * rate * self.sweep_time ** 2)
        return at_end + 2.0 * math.pi * self.f1 * (t - self.sweep_time), 2.0 * math.pi * self.f1

    def value(self, t: float) -> float:
        return self.offset + self.amplitude * math.sin(self._phi(t)[0])

    def derivative(self, t: float) -> float:
        phi, rate = self._phi(t)
        return self.amplitude * math.cos(phi) * rate

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return ()

    def breakpoint_count(self, start: float, end: float) -> int:
        return 0


def time_order_problem(times: Sequence[float], first: int = 1, row: str = "sample") -> str | None:
    """What is wrong with a table's times, or None: they must not go back, and at most two samples share a time
    (an event row: the value before that time, then the value from it).  ``first``: the number of the first
    sample as its reader counts (a CSV file's first row is its line 2), ``row``: what a sample is called there."""
    for k in range(1, len(times)):
        if times[k] < times[k - 1]:
            return (f"times must not go back: {row} {k + first} (t = {times[k]!r}) comes after {row} "
                    f"{k + first - 1} (t = {times[k - 1]!r})")
        if k >= 2 and times[k] == times[k - 2]:
            return (f"{row}s {k + first - 2}, {k + first - 1} and {k + first} share t = {times[k]!r}: at most two "
                    f"{row}s may share a time (the value before it, then the value from it)")
    return None


def _check_samples(times: Sequence[float], values: Sequence, what: str) -> None:
    """A table's samples: as many ``what`` as times, at least one, finite times in order (``time_order_problem``)."""
    if len(times) != len(values) or not times:
        raise ValueError(f"a table needs as many {what} as times, and at least one")
    if not all(math.isfinite(t) for t in times):
        raise ValueError(f"times and {what} must be finite numbers")
    problem = time_order_problem(times)
    if problem:
        raise ValueError(problem)


@dataclass(frozen=True)
class Table:
    """Samples ``(times, values)``, interpolated linearly or held (``previous``); constant outside.

    Piecewise-linear points and a CSV column are both tables.  Two samples at one time are an event: the first
    holds (or is reached) up to that time, the second from it on, under either interpolation.  Its breakpoints
    (``lands_on``) are every sample's time (``rows``: where the value or its slope changes), or only where the
    value jumps (``jumps``: an event, or a change of a held value), where FMPy lands its communication points.
    """

    times: tuple[float, ...]
    values: tuple[float, ...]
    interpolation: str = "linear"
    lands_on: str = "rows"
    _jumps: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_samples(self.times, self.values, "values")
        if not all(math.isfinite(v) for v in self.values):
            raise ValueError("times and values must be finite numbers")
        if self.interpolation not in ("linear", "previous"):
            raise ValueError(f"interpolation must be 'linear' or 'previous', got {self.interpolation!r}")
        if self.lands_on not in ("rows", "jumps"):
            raise ValueError(f"breakpoints must be 'rows' or 'jumps', got {self.lands_on!r}")
        if self.lands_on == "jumps":
            object.__setattr__(self, "_jumps", _jump_times(self.times, self.values, self.interpolation == "previous"))

    def _segment(self, t: float) -> int:
        """Index k with times[k] <= t < times[k + 1] (-1 before the first sample)."""
        return bisect.bisect_right(self.times, t) - 1

    def value(self, t: float) -> float:
        k = self._segment(t)
        if k < 0:
            return self.values[0]
        if k >= len(self.times) - 1 or self.interpolation == "previous":
            return self.values[k]
        t0, t1 = self.times[k], self.times[k + 1]
        return self.values[k] + (self.values[k + 1] - self.values[k]) * (t - t0) / (t1 - t0)

    def derivative(self, t: float) -> float:
        k = self._segment(t)
        if self.interpolation == "previous" or k < 0 or k >= len(self.times) - 1:
            return 0.0
        return (self.values[k + 1] - self.values[k]) / (self.times[k + 1] - self.times[k])

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return _inside(self._landings, start, end)

    def breakpoint_count(self, start: float, end: float) -> int:
        times = self._landings
        return max(0, bisect.bisect_left(times, end) - bisect.bisect_right(times, start))

    @property
    def _landings(self) -> tuple[float, ...]:
        return self._jumps if self.lands_on == "jumps" else self.times


def _jump_times(times: Sequence[float], values: Sequence, held: bool) -> tuple[float, ...]:
    """Where a table's value jumps: two samples at one time, or (``held``) a sample that changes the value."""
    return tuple(dict.fromkeys(times[k] for k in range(1, len(times))
                               if times[k] == times[k - 1] or (held and values[k] != values[k - 1])))


@dataclass(frozen=True)
class TextSteps:
    """Texts ``(times, texts)`` for a String input, each held from its time (the first before it); two at one
    time are an event, as in ``Table``.  A text is no number: the master sends it as the code its run gives it
    (``coded``), and refuses it for a numeric input."""

    times: tuple[float, ...]
    texts: tuple[str, ...]
    _jumps: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_samples(self.times, self.texts, "texts")
        object.__setattr__(self, "_jumps", _jump_times(self.times, self.texts, held=True))

    def coded(self, code: Callable[[str], float]) -> Table:
        """The numeric table of each text's ``code``, held, landing where the text changes."""
        return Table(self.times, tuple(code(text) for text in self.texts), "previous", "jumps")

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        """Where the text changes (a held text jumps only there)."""
        return _inside(self._jumps, start, end)

    def breakpoint_count(self, start: float, end: float) -> int:
        return max(0, bisect.bisect_left(self._jumps, end) - bisect.bisect_right(self._jumps, start))


@dataclass(frozen=True)
class Noise:
    """Gaussian noise, ``mean`` and ``std``, a new value every ``sample_time`` and held between.

    Sample k is drawn from a generator seeded with ``(seed, k)``, so a value
    does not depend on which times were asked before: reruns, rollbacks and
    other step sizes see the same noise.
    """

    std: float
    sample_time: float
    seed: int = 0
    mean: float = 0.0
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def _sample(self, k: int) -> float:
        if k not in self._cache:
            if len(self._cache) > 4096:
                self._cache.clear()
            self._cache[k] = float(np.random.default_rng([self.seed, k + 2 ** 62]).standard_normal())
        return self._cache[k]

    def value(self, t: float) -> float:
        return self.mean + self.std * self._sample(math.floor(t / self.sample_time + 1e-9))

    def derivative(self, t: float) -> float:
        return 0.0

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return _periodic(0.0, self.sample_time, (0.0,), start, end)

    def breakpoint_count(self, start: float, end: float) -> int:
        return _periodic_count(0.0, self.sample_time, (0.0,), start, end)


@dataclass(frozen=True)
class Sum:
    terms: tuple[Signal, ...]

    def value(self, t: float) -> float:
        return sum(s.value(t) for s in self.terms)

    def derivative(self, t: float) -> float:
        return sum(s.derivative(t) for s in self.terms)

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return tuple(sorted({b for s in self.terms for b in s.breakpoints(start, end)}))

    def breakpoint_count(self, start: float, end: float) -> int:
        return sum(s.breakpoint_count(start, end) for s in self.terms)


@dataclass(frozen=True)
class Product:
    factors: tuple[Signal, ...]

    def value(self, t: float) -> float:
        return math.prod(s.value(t) for s in self.factors)

    def derivative(self, t: float) -> float:
        values = [s.value(t) for s in self.factors]
        return sum(s.derivative(t) * math.prod(values[:i] + values[i + 1:]) for i, s in enumerate(self.factors))

    def breakpoints(self, start: float, end: float) -> tuple[float, ...]:
        return tuple(sorted({b for s in self.factors for b in s.breakpoints(start, end)}))

    def breakpoint_count(self, start: float, end: float) -> int:
        return sum(s.breakpoint_count(start, end) for s in self.factors)


def cosine(amplitude: float, angular_frequency: float, phase: float = 0.0, offset: float = 0.0) -> Sinusoid:
    return Sinusoid(amplitude, angular_frequency, phase + 0.5 * math.pi, offset)


def circle(radius: float, angular_speed: float, phase: float = 0.0,
           centre: tuple[float, float] = (0.0, 0.0)) -> tuple[Sinusoid, Sinusoid]:
    """The section-4 contour ``X = R cos(phi)``, ``Y = R sin(phi)``, ``phi = phase + angular_speed t``.

    The paper's ``phi_i = phi_{i-1} + delta_phi`` per command sample is the same
    contour with ``angular_speed = delta_phi / sample_time``.
    """
    return (cosine(radius, angular_speed, phase, centre[0]),
            Sinusoid(radius, angular_speed, phase, centre[1]))
