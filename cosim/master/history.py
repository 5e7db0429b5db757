"""The values an instance has exchanged, and how a consumer's input is approximated from them.

Each instance keeps its last few output samples, stamped with the tick at
which they hold.  A connection feeds its consumer one value per consumer
step, held constant over the step (FMI 2.0 co-simulation; pythonfmu FMUs
refuse input derivatives).  The value comes from the newest usable samples
(Jacobi: those at or before the step's start; Gauss-Seidel: all computed so
far), by one of three approximations:

* order 0, zero-order hold: the newest sample;
* order 1, linear extrapolation through the newest two samples;
* order 2, the quadratic through the newest three.

A polynomial of order >= 1 is replaced by its mean over the consumer's step:
the constant with the same integral over the step (for a line, its value at
the midpoint).  Held over a step, that constant makes the step's integral of
the input as accurate as the polynomial: an integrator fed this way gains
one order per degree (tested on a split harmonic oscillator).  With fewer
samples than the order needs (at the start), the order drops.
"""
from __future__ import annotations

import bisect
from typing import Sequence

import numpy as np

ZERO_ORDER_HOLD, LINEAR, QUADRATIC = 0, 1, 2
APPROXIMATIONS = {"zoh": ZERO_ORDER_HOLD, "linear": LINEAR, "quadratic": QUADRATIC}
#: Samples kept: three for the quadratic, plus one a slow producer may hold ahead of a Jacobi consumer.
DEPTH = 4


class OutputHistory:
    """The newest ``DEPTH`` output samples of one instance, newest last.

    Plain lists: a sample is one list of floats (the port's buffer copied), never changed after it is pushed,
    so a snapshot copies the lists of samples and ticks only."""

    def __init__(self, width: int) -> None:
        self.width = width
        self.ticks: list[int] = []
        self.samples: list[list[float]] = []

    @property
    def count(self) -> int:
        return len(self.ticks)

    def push(self, tick: int, values: Sequence[float]) -> None:
        """A new sample; ``values`` is copied (``values[:]``: a ctypes buffer's slice is a list)."""
        if len(self.ticks) == DEPTH:
            del self.ticks[0], self.samples[0]
        self.ticks.append(tick)
        self.samples.append(list(values[:]))

    def replace_newest(self, values: Sequence[float]) -> None:
        """The newest sample holds other values at the same time (initialization)."""
        self.samples[-1] = list(values[:])

    def usable(self, latest_tick: int | None) -> int:
        """How many of the oldest samples hold at or before ``latest_tick`` (None: all)."""
        if latest_tick is None or self.ticks[-1] <= latest_tick:
            return len(self.ticks)
        return bisect.bisect_right(self.ticks, latest_tick)

    def newest(self, latest_tick: int | None = None) -> list[float]:
        return self.samples[self.usable(latest_tick) - 1]

    def snapshot(self) -> tuple[list[int], list[list[float]]]:
        return self.ticks[:], self.samples[:]

    def restore(self, snapshot: tuple[list[int], list[list[float]]]) -> None:
        ticks, samples = snapshot
        self.ticks[:] = ticks
        self.samples[:] = samples


def lagrange_weights(ticks: np.ndarray, at: float) -> np.ndarray:
    """Weights ``w`` with ``p(at) = w @ values`` for the polynomial through ``(ticks, values)``."""
    x = ticks.astype(float)
    w = np.ones(len(x))
    for j in range(len(x)):
        for k in range(len(x)):
            if k != j:
                w[j] *= (at - x[k]) / (x[j] - x[k])
    return w


#: Two-point Gauss-Legendre nodes on [0, 1]: the mean of a polynomial of degree <= 3, exactly.
_GAUSS = (0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0))


def mean_weights(ticks: np.ndarray, start: float, length: float) -> np.ndarray:
    """Weights for the mean over ``[start, start + length]`` of the polynomial through the samples."""
    return 0.5 * sum(lagrange_weights(ticks, start + node * length) for node in _GAUSS)


def approximate(history: OutputHistory, columns: Sequence[int], order: int, latest_tick: int | None,
                start_tick: int, step_ticks: int) -> list[float]:
    """The values of ``columns`` to hold over a consumer's step ``[start_tick, start_tick + step_ticks]``."""
    n = history.usable(latest_tick)
    used = min(order + 1, n)
    if used <= 1 or step_ticks == 0:
        newest = history.samples[n - 1]
        return [newest[c] for c in columns]
    weights = mean_weights(np.array(history.ticks[n - used:n], dtype=np.int64), start_tick, step_ticks)
    return (weights @ np.array(history.samples[n - used:n])[:, list(columns)]).tolist()
