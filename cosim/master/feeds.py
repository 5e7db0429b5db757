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

from cosim.master.history import OutputHistory, approximate
from cosim.master.instances import Port


@dataclass(frozen=True)
class ConnectionFeed:
    """Inputs of one consumer fed by one producer with one approximation order."""

    history: OutputHistory      # the producer's
    order: int
    positions: tuple[int, ...]  # into the consumer's input vector
    columns: tuple[int, ...]    # into the producer's output vector

    @property
    def pairs(self) -> tuple[tuple[int, int], ...]:
        return tuple(zip(self.positions, self.columns))


@dataclass
class InstanceInputs:
    port: Port
    feeds: list[ConnectionFeed]
    #: input position -> a value added to the connection's
    offsets: dict[int, float] = field(default_factory=dict)
    #: input position -> the value it gets instead
    assigned: dict[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        #: the zero-order holds as (history, (position, column) pairs): the common case, filled inline
        self.held = [(feed.history, feed.pairs) for feed in self.feeds if feed.order == 0]
        #: the feeds of order 1 or 2 (``history.approximate``)
        self.approximated = [feed for feed in self.feeds if feed.order != 0]
        self._sent = bool(self.port.names)

    def position(self, variable: str) -> int | None:
        return self.port.names.index(variable) if variable in self.port.names else None

    def clear(self) -> None:
        """Forget the manipulators' changes (at a step boundary, before they act again)."""
        if self.offsets:
            self.offsets.clear()
        if self.assigned:
            self.assigned.clear()

    def fill(self, latest_tick: int | None, start_tick: int, step_ticks: int) -> None:
        """Write the inputs for the step ``[start_tick, start_tick + step_ticks]`` and send them."""
        if self._sent:
            self.write(latest_tick, start_tick, step_ticks)
            self.port.flush()

    def write(self, latest_tick: int | None, start_tick: int, step_ticks: int) -> None:
        """Write the inputs for the step ``[start_tick, start_tick + step_ticks]`` into the port's buffer."""
        values = self.port.values
        for history, pairs in self.held:
            ticks = history.ticks
            sample = history.samples[-1 if latest_tick is None or ticks[-1] <= latest_tick
                                      else history.usable(latest_tick) - 1]
            for position, column in pairs:
                values[position] = sample[column]
        for feed in self.approximated:
            for position, value in zip(feed.positions, approximate(feed.history, feed.columns, feed.order,
                                                                   latest_tick, start_tick, step_ticks)):
                values[position] = value
        for position, offset in self.offsets.items():
            values[position] += offset
        for position, value in self.assigned.items():
            values[position] = value
