"""What fills each instance's inputs before it steps: the connections' feeds, then the manipulators' changes.

Each instance has one input vector (a port: one FMI call sends it).  Before
the instance steps, ``InstanceInputs.fill`` writes into it, in this order:

1. each ``ConnectionFeed``: the producer's samples, approximated over the step
   (``history.approximate``);
2. ``offsets``: values added to what a connection feeds (measurement noise);
3. ``assigned``: values that replace the entry (a source's signal, a pinned input).

The manipulators (``manipulators.py``) set ``offsets`` and ``assigned`` at
step boundaries; the execution clears both for every instance due to step
before they act, so each entry holds for exactly one step of its instance.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.master.history import OutputHistory, approximate
from cosim.master.instances import Port


@dataclass(frozen=True)
class ConnectionFeed:
    """Inputs of one consumer fed by one producer with one approximation order."""

    producer: str
    order: int
    positions: np.ndarray       # into the consumer's input vector
    columns: np.ndarray         # into the producer's output vector


@dataclass
class InstanceInputs:
    port: Port
    feeds: list[ConnectionFeed]
    #: input position -> a value added to the connection's
    offsets: dict[int, float] = field(default_factory=dict)
    #: input position -> the value it gets instead
    assigned: dict[int, float] = field(default_factory=dict)

    def position(self, variable: str) -> int | None:
        return self.port.names.index(variable) if variable in self.port.names else None

    def clear(self) -> None:
        """Forget the manipulators' changes (at a step boundary, before they act again)."""
        self.offsets.clear()
        self.assigned.clear()

    def fill(self, histories: dict[str, OutputHistory], latest_tick: int | None, start_tick: int,
             step_ticks: int) -> None:
        """Write the inputs for the step ``[start_tick, start_tick + step_ticks]`` and send them."""
        if not self.port.names:
            return
        values = self.port.values
        for feed in self.feeds:
            values[feed.positions] = approximate(histories[feed.producer], feed.columns, feed.order,
                                                 latest_tick, start_tick, step_ticks)
        for position, offset in self.offsets.items():
            values[position] += offset
        for position, value in self.assigned.items():
            values[position] = value
        self.port.flush()
