"""Fixed-step explicit Runge-Kutta integration over one communication step.

The FMU slaves hold their inputs constant over a communication step (FMI 2.0
co-simulation without input derivatives), so the step is integrated with
``substeps`` equal internal steps of at most ``max_step``.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

State = tuple[float, ...]
RightHandSide = Callable[[State], State]

#: Integrator codes, as exposed by the FMU parameter ``integrator``.
EULER = 1
HEUN = 2
RK4 = 4
METHODS = {EULER: "explicit Euler", HEUN: "Heun (RK2)", RK4: "classical Runge-Kutta (RK4)"}


def _axpy(y: Sequence[float], h: float, k: Sequence[float]) -> State:
    return tuple(a + h * b for a, b in zip(y, k))


def rk_step(f: RightHandSide, y: State, h: float, method: int) -> State:
    """One step of the chosen explicit method for the autonomous ``y' = f(y)``."""
    k1 = f(y)
    if method == EULER:
        return _axpy(y, h, k1)
    if method == HEUN:
        k2 = f(_axpy(y, h, k1))
        return tuple(a + 0.5 * h * (b + c) for a, b, c in zip(y, k1, k2))
    if method == RK4:
        k2 = f(_axpy(y, 0.5 * h, k1))
        k3 = f(_axpy(y, 0.5 * h, k2))
        k4 = f(_axpy(y, h, k3))
        return tuple(a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e)
                     for a, b, c, d, e in zip(y, k1, k2, k3, k4))
    raise ValueError(f"unknown integrator {method!r}; expected one of {sorted(METHODS)}")


def substep_count(h: float, max_step: float) -> int:
    """Number of equal internal steps so that none is longer than ``max_step``."""
    if not (max_step > 0.0):
        raise ValueError(f"max_step must be > 0, got {max_step!r}")
    # A relative slack keeps h = n * max_step from rounding up to n + 1 steps.
    return max(1, math.ceil(h / max_step * (1.0 - 1e-12)))


def integrate(f: RightHandSide, y: State, h: float, max_step: float, method: int) -> State:
    """Integrate ``y' = f(y)`` over ``h`` with equal steps of at most ``max_step``."""
    n = substep_count(h, max_step)
    dt = h / n
    for _ in range(n):
        y = rk_step(f, y, dt, method)
    return y
