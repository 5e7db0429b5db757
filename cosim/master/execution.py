"""An execution owns the FMU instances of a system and the values they exchange.

It loads and instantiates every instance, applies parameters, runs FMI
initialization, and offers the primitives a stepping algorithm orders:
``set_inputs`` (from the producers' output histories and the sources),
``do_step`` and ``read_outputs``.  Time is integer ticks of the base step
(``timebase.py``); each instance steps a whole number of ticks, its rate
(multi-rate).  After every communication point the observers get the
recorded values and the run is checked for divergence.

Between steps a program may read any variable (``get``), pin an input to a
value or set a tunable parameter (``set``), and release a pinned input
(``release``).  ``save``/``restore`` roll the whole execution back (FMU
states and the master's histories), for error-controlled stepping.
"""
from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from cosim.errors import CosimError, RunInterrupted, SimulationDiverged
from cosim.master.algorithms.base import SteppingAlgorithm
from cosim.master.fmi.instance import FmuArchive, FmuInstance, RealPort
from cosim.master.history import OutputHistory, approximate
from cosim.master.observers import Observer
from cosim.master.system import SystemSpec, VariableRef
from cosim.master.timebase import TimeBase


@dataclass
class _Feed:
    """Inputs of one consumer fed by one producer with one approximation order."""

    producer: str
    order: int
    positions: np.ndarray       # into the consumer's input vector
    columns: np.ndarray         # into the producer's output vector


@dataclass
class _InputPlan:
    port: RealPort
    feeds: list[_Feed]
    source_positions: np.ndarray
    sources: list               # Source objects, in the order of source_positions
    pinned: dict[int, float]    # position -> value set through ``Execution.set``
    perturbations: list         # (position, signal) added to a connection's value


@dataclass
class Snapshot:
    """Everything needed to roll an execution back to a communication point."""

    tick: int
    fmu_states: dict
    histories: dict


class Execution:
    def __init__(self, system: SystemSpec, step_size: float, algorithm: SteppingAlgorithm,
                 start_time: float = 0.0, stop_time: float | None = None,
                 observers: Sequence[Observer] = (), record: Sequence[VariableRef] = (),
                 divergence_limit: float = 1e6, exact_times: dict[int, float] | None = None) -> None:
        self.timebase = TimeBase(float(step_size), float(start_time), dict(exact_times or {}))
        self.system = system
        self.stop_time = stop_time
        self.algorithm = algorithm
        self.observers = list(observers)
        self.record = tuple(record)
        self.divergence_limit = divergence_limit
        self.tick = 0
        self._stop_reason: str | None = None
        self.instances: dict[str, FmuInstance] = {}
        self._archives: dict[Path, FmuArchive] = {}
        self._workdir: Path | None = None
        #: ticks per step of each instance
        self.rates = {spec.name: (1 if spec.step is None else self.timebase.ticks(spec.step, f"instance {spec.name!r}: step"))
                      for spec in system.instances}
        self.macro_ticks = math.lcm(*self.rates.values()) if self.rates else 1

    # -- time ------------------------------------------------------------------------------
    @property
    def step_size(self) -> float:
        return self.timebase.tick

    @property
    def start_time(self) -> float:
        return self.timebase.start

    @property
    def time(self) -> float:
        return self.timebase.time(self.tick)

    # -- set-up ----------------------------------------------------------------------------
    def __enter__(self) -> "Execution":
        try:
            self.initialize()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def initialize(self) -> None:
        if self.stop_time is not None:
            self._check_end(self.stop_time)
        self._workdir = Path(tempfile.mkdtemp(prefix="cosim_"))
        for spec in self.system.instances:
            key = Path(spec.fmu).resolve()
            if key not in self._archives:
                self._archives[key] = FmuArchive.open(key, self._workdir)
            self.instances[spec.name] = FmuInstance(spec.name, self._archives[key])
        self._resolve()                          # names checked before the algorithm orders anything
        self.algorithm.bind(self)
        for spec in self.system.instances:
            instance = self.instances[spec.name]
            instance.instantiate()
            instance.set_values(spec.parameters)
            instance.setup(self.start_time, self.stop_time)
            instance.enter_initialization_mode()
        for name in self.instances:             # a first sample at t0 for every history
            self._histories[name].push(0, self._output_ports[name].read())
        for _ in range(len(self.instances)):     # settles chains of direct feedthrough
            self._exchange_all()
        for instance in self.instances.values():
            instance.exit_initialization_mode()
        self._exchange_all()
        self.algorithm.initialize(self)
        self.communicate()

    def instance_names(self) -> tuple[str, ...]:
        return tuple(self.instances)

    def model_description(self, name: str):
        return self.instances[name].archive.model_description

    def _instance(self, ref: VariableRef, role: str) -> FmuInstance:
        try:
            return self.instances[ref.instance]
        except KeyError:
            raise CosimError(f"{role} {ref}: no instance named {ref.instance!r} "
                             f"(instances: {', '.join(self.instances)})") from None

    def _check_causality(self, ref: VariableRef, expected: str, role: str) -> None:
        variable = self._instance(ref, role).archive.variable(ref.variable, ref.instance)
        if variable.causality != expected:
            raise CosimError(f"{role} {ref}: variable has causality {variable.causality!r}, expected {expected!r}")

    def _resolve(self) -> None:
        """Turn names into ports, histories and index arrays, once."""
        outputs: dict[str, list[str]] = {name: [] for name in self.instances}
        for c in self.system.connections:
            self._check_causality(c.source, "output", "connection source")
            if c.source.variable not in outputs[c.source.instance]:
                outputs[c.source.instance].append(c.source.variable)
        self._output_ports = {name: self.instances[name].port(names) for name, names in outputs.items()}
        self._histories = {name: OutputHistory(len(names)) for name, names in outputs.items()}
        self.output_names = [f"{name}.{v}" for name, names in outputs.items() for v in names]

        fed: dict[VariableRef, str] = {}
        inputs: dict[str, list[str]] = {name: [] for name in self.instances}
        feeds: dict[str, list[tuple]] = {name: [] for name in self.instances}
        for c in self.system.connections:
            self._register_feed(fed, inputs, feeds, c.target, f"connection from {c.source}",
                                ("output", c.source.instance, outputs[c.source.instance].index(c.source.variable),
                                 c.approximation, c.perturbation))
        for s in self.system.sources:
            self._register_feed(fed, inputs, feeds, s.target, f"source {s.name!r}", ("source", s))
        self._inputs: dict[str, _InputPlan] = {}
        for name in self.instances:
            groups: dict[tuple[str, int], tuple[list[int], list[int]]] = {}
            source_positions, sources, perturbations = [], [], []
            for position, feed in enumerate(feeds[name]):
                if feed[0] == "output":
                    _, producer, column, order, perturbation = feed
                    if perturbation is not None:
                        perturbations.append((position, perturbation))
                    group = groups.setdefault((producer, order), ([], []))
                    group[0].append(position)
                    group[1].append(column)
                else:
                    source_positions.append(position)
                    sources.append(feed[1])
            self._inputs[name] = _InputPlan(
                port=self.instances[name].port(inputs[name]),
                feeds=[_Feed(p, o, np.array(pos, dtype=int), np.array(col, dtype=int))
                       for (p, o), (pos, col) in groups.items()],
                source_positions=np.array(source_positions, dtype=int), sources=sources, pinned={},
                perturbations=perturbations)
        self.source_names = [s.name for s in self.system.sources]
        self._record_ports = []
        for ref in self.record:
            self._instance(ref, "recorded variable")
            self._record_ports.append(self.instances[ref.instance].port([ref.variable]))
        self.columns = self.output_names + self.source_names + [str(r) for r in self.record]
        for observer in self.observers:
            observer.start(self.columns)

    def _register_feed(self, fed, inputs, feeds, target: VariableRef, what: str, feed) -> None:
        variable = self._instance(target, f"{what} to").archive.variable(target.variable, target.instance)
        tunable = variable.causality == "parameter" and variable.variability == "tunable"
        if feed[0] == "output" or not tunable:   # a source may also drive a tunable parameter
            self._check_causality(target, "input", f"{what} to")
        if target in fed:
            raise CosimError(f"input {target} has two sources: {fed[target]} and {what}")
        fed[target] = what
        inputs[target.instance].append(target.variable)
        feeds[target.instance].append(feed)

    def _check_end(self, end_time: float) -> int:
        ticks = self.timebase.ticks(end_time - self.start_time, "end time minus start time")
        if ticks % self.macro_ticks:
            steps = {n: r * self.step_size for n, r in self.rates.items()}
            raise CosimError(f"end time {end_time!r} s is not a whole number of every instance's step "
                             f"({', '.join(f'{n} {h:g} s' for n, h in steps.items())})")
        return ticks

    # -- primitives for the stepping algorithms ---------------------------------------------
    def set_inputs(self, name: str, start_tick: int, step_ticks: int, latest_tick: int | None) -> None:
        """Feed ``name``'s inputs for its step ``[start_tick, start_tick + step_ticks]``.

        ``latest_tick``: the newest sample time a producer's value may come from
        (Jacobi: the step's start); None takes the newest computed (Gauss-Seidel).
        """
        plan = self._inputs[name]
        if not plan.port.names:
            return
        values = plan.port.values
        for feed in plan.feeds:
            values[feed.positions] = approximate(self._histories[feed.producer], feed.columns, feed.order,
                                                 latest_tick, start_tick, step_ticks)
        if plan.sources or plan.perturbations:
            t = self.timebase.time(start_tick)
            values[plan.source_positions] = [s.value(t) for s in plan.sources]
            for position, signal in plan.perturbations:
                values[position] += signal.value(t)
        for position, value in plan.pinned.items():
            values[position] = value
        plan.port.flush()

    def do_step(self, name: str, start_tick: int, step_ticks: int) -> None:
        time, step = self.timebase.time(start_tick), step_ticks * self.step_size
        try:
            self.instances[name].do_step(time, step)
        except CosimError as exc:
            raise type(exc)(f"at t = {time:.6g} s (step {step:g} s): {exc}") from None

    def read_outputs(self, name: str, end_tick: int) -> None:
        self._histories[name].push(end_tick, self._output_ports[name].read())

    def _exchange_all(self) -> None:
        """Initialization: inputs from the newest values, outputs re-read at t0."""
        for name in self.instances:
            self.set_inputs(name, 0, 0, None)
            self._histories[name].replace_newest(self._output_ports[name].read())

    def newest_outputs(self) -> np.ndarray:
        """Every connected output's newest sample, in ``output_names`` order."""
        return np.concatenate([h.newest() for h in self._histories.values()])

    def communicate(self) -> None:
        """Tell the observers the values at the present tick and check them for divergence."""
        time = self.time
        outputs = [self._histories[name].newest(self.tick) for name in self._histories]
        sources = [s.value(time) for s in self.system.sources]
        recorded = [port.read()[0] for port in self._record_ports]
        values = np.concatenate((*outputs, sources, recorded))
        for observer in self.observers:
            observer.observe(time, values)
        bad = ~np.isfinite(values) | (np.abs(values) > self.divergence_limit)
        if bad.any():
            k = int(np.argmax(bad))
            raise SimulationDiverged(time, self.columns[k], float(values[k]), self.divergence_limit)

    # -- between steps ---------------------------------------------------------------------
    def get(self, ref: VariableRef | str) -> float:
        ref = _ref(ref)
        return self._instance(ref, "variable").get_value(ref.variable)

    def set(self, ref: VariableRef | str, value: float) -> None:
        """Pin an input to ``value`` (until ``release``), or set a parameter of the instance now."""
        ref = _ref(ref)
        instance = self._instance(ref, "variable")
        plan = self._inputs[ref.instance]
        if ref.variable in plan.port.names:
            plan.pinned[plan.port.names.index(ref.variable)] = float(value)
        else:
            instance.set_values({ref.variable: value})

    def release(self, ref: VariableRef | str) -> None:
        ref = _ref(ref)
        plan = self._inputs[self._instance(ref, "variable").name]
        if ref.variable not in plan.port.names or plan.port.names.index(ref.variable) not in plan.pinned:
            raise CosimError(f"{ref} is not a pinned input")
        del plan.pinned[plan.port.names.index(ref.variable)]

    def save(self) -> Snapshot:
        return Snapshot(self.tick, {n: i.get_state() for n, i in self.instances.items()},
                        {n: h.snapshot() for n, h in self._histories.items()})

    def restore(self, snapshot: Snapshot) -> None:
        for name, state in snapshot.fmu_states.items():
            self.instances[name].set_state(state)
        for name, history in snapshot.histories.items():
            self._histories[name].restore(history)
        self.tick = snapshot.tick

    def free(self, snapshot: Snapshot) -> None:
        for name, state in snapshot.fmu_states.items():
            self.instances[name].free_state(state)
        snapshot.fmu_states.clear()

    # -- running ---------------------------------------------------------------------------
    def advance(self, ticks: int = 1) -> None:
        """Advance every instance by ``ticks`` (multi-rate: one tick, each instance when due); no observers."""
        if ticks != 1 and self.macro_ticks != 1:
            raise CosimError(f"a step of {ticks} ticks with instances on their own steps: multi-rate runs "
                             f"advance one base tick at a time")
        self.algorithm.step(self, self.tick, ticks)
        self.tick += ticks

    def step(self) -> float:
        """Take one base step and communicate; returns the new time."""
        self.advance(1)
        self.communicate()
        return self.time

    def run_until(self, end_time: float) -> None:
        """Step until ``end_time`` (a whole number of every instance's step from the start)."""
        end = self._check_end(end_time)
        while self.tick < end:
            if self._stop_reason is not None:
                raise RunInterrupted(f"{self._stop_reason} at t = {self.time:.6g} s")
            self.step()

    def run_points(self, points: Sequence[int]) -> None:
        """Step to each of ``points`` (increasing ticks) in turn and communicate there: uneven steps."""
        for point in points:
            if self._stop_reason is not None:
                raise RunInterrupted(f"{self._stop_reason} at t = {self.time:.6g} s")
            self.advance(point - self.tick)
            self.communicate()

    def request_stop(self, reason: str) -> None:
        """Ask ``run_until`` to stop before its next step (safe from a signal handler)."""
        self._stop_reason = reason

    @property
    def stop_requested(self) -> str | None:
        return self._stop_reason

    def close(self) -> None:
        if self.instances:                   # the observers started: tell them the run is over
            for observer in self.observers:
                observer.finish()
        for instance in self.instances.values():
            instance.close()
        self.instances.clear()
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None


def _ref(ref: VariableRef | str) -> VariableRef:
    if isinstance(ref, VariableRef):
        return ref
    instance, _, variable = ref.partition(".")
    if not variable:
        raise CosimError(f"expected 'instance.variable', got {ref!r}")
    return VariableRef(instance, variable)
