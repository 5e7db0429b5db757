"""Fixed-step explicit Runge-Kutta integration of one stage axis over one communication step.

An axis is ``theta' = v``, ``v' = a(v)`` (the acceleration depends on the
velocity only, ``stage.acceleration_at``).  The FMU slaves hold their inputs
constant over a communication step (FMI 2.0 co-simulation without input
derivatives), so the step is integrated with ``substeps`` equal internal steps
of at most ``max_step``.  Written for this system over plain floats: the stage
FMU runs it for both axes every step, and tuples and generic helpers cost
twice the arithmetic.  The stages of each method are those of the general
method on the state ``(theta, v)``, in the same order of operations.
"""
from __future__ import annotations

import math
from typing import Callable

Acceleration = Callable[[float], float]

#: Integrator codes, as exposed by the FMU parameter ``integrator``.
EULER = 1
HEUN = 2
RK4 = 4
METHODS = {EULER: "explicit Euler", HEUN: "Heun (RK2)", RK4: "classical Runge-Kutta (RK4)"}


def rk_step(a: Acceleration, x: float, v: float, h: float, method: int) -> tuple[float, float]:
    """One step of the chosen explicit method for ``x' = v, v' = a(v)``: the new ``(x, v)``."""
    if method == RK4:
        half = 0.5 * h
        a1 = a(v)
        v2 = v + half * a1
        a2 = a(v2)
        v3 = v + half * a2
        a3 = a(v3)
        v4 = v + h * a3
        a4 = a(v4)
        sixth = h / 6.0
        return x + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4), v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    if method == HEUN:
        a1 = a(v)
        v2 = v + h * a1
        return x + 0.5 * h * (v + v2), v + 0.5 * h * (a1 + a(v2))
    if method == EULER:
        return x + h * v, v + h * a(v)
    raise ValueError(f"unknown integrator {method!r}; expected one of {sorted(METHODS)}")


def substep_count(h: float, max_step: float) -> int:
    """Number of equal internal steps so that none is longer than ``max_step``."""
    if not (max_step > 0.0):
        raise ValueError(f"max_step must be > 0, got {max_step!r}")
    # A relative slack keeps h = n * max_step from rounding up to n + 1 steps.
    return max(1, math.ceil(h / max_step * (1.0 - 1e-12)))


def integrate(a: Acceleration, x: float, v: float, h: float, max_step: float, method: int) -> tuple[float, float]:
    """Integrate ``x' = v, v' = a(v)`` from ``(x, v)`` over ``h`` with equal steps of at most ``max_step``."""
    n = substep_count(h, max_step)
    dt = h / n
    for _ in range(n):
        x, v = rk_step(a, x, v, dt, method)
    return x, v
