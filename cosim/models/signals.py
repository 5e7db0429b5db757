"""Time signals for references and disturbances, each with its time derivative.

The controller needs the reference velocity, so every signal gives ``value(t)``
and ``derivative(t)`` in closed form.  A step's derivative is zero (its Dirac
impulse is not representable; a reference step is a setpoint change).
``breakpoints()`` lists the times where a signal jumps, so that a variable-step
solver (the monolithic model) can stop there instead of stepping across.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol


class Signal(Protocol):
    def value(self, t: float) -> float: ...

    def derivative(self, t: float) -> float: ...

    def breakpoints(self) -> tuple[float, ...]: ...


@dataclass(frozen=True)
class Constant:
    level: float

    def value(self, t: float) -> float:
        return self.level

    def derivative(self, t: float) -> float:
        return 0.0

    def breakpoints(self) -> tuple[float, ...]:
        return ()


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

    def breakpoints(self) -> tuple[float, ...]:
        return (self.time,)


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

    def breakpoints(self) -> tuple[float, ...]:
        return ()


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
