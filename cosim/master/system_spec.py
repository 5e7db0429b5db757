"""What a co-simulation consists of, independent of how it is stepped.

A ``SystemSpec`` lists FMU instances (with parameter values), connections
from an output of one instance to an input of another, and sources: signals
the master evaluates and sets on inputs.  It holds names only; ``Execution``
resolves them against the FMUs.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from cosim.models.signals import Signal, TextSteps


@dataclass(frozen=True)
class VariableRef:
    instance: str
    variable: str

    def __str__(self) -> str:
        return f"{self.instance}.{self.variable}"


@dataclass(frozen=True)
class InstanceSpec:
    name: str
    fmu: Path
    parameters: dict[str, float | int] = field(default_factory=dict)
    #: its own communication step [s], a whole multiple of the execution's base step (None: the base step)
    step: float | None = None


@dataclass(frozen=True)
class Connection:
    source: VariableRef
    target: VariableRef
    #: how the target's value is approximated from the source's samples: 0 hold, 1 linear, 2 quadratic
    approximation: int = 0
    #: a signal added to the value the target gets (measurement noise), evaluated at the target's step start
    perturbation: Signal | None = None


@dataclass(frozen=True)
class Source:
    """A master-side signal feeding an input; ``derivative`` feeds its time derivative."""

    name: str
    target: VariableRef
    signal: Signal | TextSteps
    derivative: bool = False

    @property
    def gives_texts(self) -> bool:
        """A table of texts, for a String input: it feeds the codes of its texts."""
        return isinstance(self.signal, TextSteps)

    def function(self, code: Callable[[str], float] | None = None) -> Callable[[float], float]:
        """What the master evaluates at each step's start, as a function of time: the signal's value (or its
        derivative); a table of texts' codes in the run's ``texts.TextTable`` (``code``)."""
        if self.gives_texts:
            if code is None:
                raise TypeError(f"source {self.name!r} gives texts: its values are codes of the run's text table")
            return self.signal.coded(code).value
        return self.signal.derivative if self.derivative else self.signal.value

    def value(self, t: float) -> float:
        return self.function()(t)


@dataclass(frozen=True)
class SystemSpec:
    instances: tuple[InstanceSpec, ...]
    connections: tuple[Connection, ...]
    sources: tuple[Source, ...]

    def instance_names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.instances)

    @property
    def text_sources(self) -> tuple[str, ...]:
        """The sources that give texts (a String input's table), whose columns hold codes."""
        return tuple(s.name for s in self.sources if s.gives_texts)
