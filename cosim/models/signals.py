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
from typing import Protocol, Sequence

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


@dataclass(frozen=True)
class Table:
    """Samples ``(times, values)``, interpolated linearly or held (``previous``); constant outside.

    Piecewise-linear points and a CSV column are both tables.
    """

    times: tuple[float, ...]
    values: tuple[float, ...]
    interpolation: str = "linear"

    def __post_init__(self) -> None:
        if len(self.times) != len(self.values) or not self.times:
            raise ValueError("a table needs as many values as times, and at least one")
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            k = next(i for i, (a, b) in enumerate(zip(self.times, self.times[1:])) if b <= a)
            raise ValueError(f"times must increase strictly; sample {k + 2} (t = {self.times[k + 1]!r}) "
                             f"does not come after t = {self.times[k]!r}")
        if not all(math.isfinite(v) for v in (*self.times, *self.values)):
            raise ValueError("times and values must be finite numbers")
        if self.interpolation not in ("linear", "previous"):
            raise ValueError(f"interpolation must be 'linear' or 'previous', got {self.interpolation!r}")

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
        return _inside(self.times, start, end)

    def breakpoint_count(self, start: float, end: float) -> int:
        return max(0, bisect.bisect_left(self.times, end) - bisect.bisect_right(self.times, start))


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
