"""An execution owns the FMU instances of a system and the values they exchange.

It loads and instantiates every instance, applies parameters, runs FMI
initialization, and offers the primitives a stepping algorithm orders:
``set_inputs`` (from connected outputs and sources), ``do_step`` and
``read_outputs``.  Time is ``start + n * h`` with an integer step count, so
it does not drift.  After every communication point the observers get the
recorded values and the run is checked for divergence.
"""
from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .algorithms import SteppingAlgorithm
from .errors import CosimError, RunInterrupted, SimulationDiverged
from .fmu_instance import FmuArchive, FmuInstance, RealPort
from .observers import Observer
from .system import SystemSpec, VariableRef


@dataclass
class _InputPlan:
    port: RealPort
    from_outputs: np.ndarray      # positions in the instance's input vector
    output_index: np.ndarray      # indices into the execution's output vector
    from_sources: np.ndarray
    source_index: np.ndarray


class Execution:
    def __init__(self, system: SystemSpec, step_size: float, algorithm: SteppingAlgorithm,
                 start_time: float = 0.0, stop_time: float | None = None,
                 observers: Sequence[Observer] = (), record: Sequence[VariableRef] = (),
                 divergence_limit: float = 1e6) -> None:
        if not (math.isfinite(step_size) and step_size > 0.0):
            raise CosimError(f"communication step must be a finite number > 0, got {step_size!r}")
        self.system = system
        self.step_size = float(step_size)
        self.start_time = float(start_time)
        self.stop_time = stop_time
        self.algorithm = algorithm
        self.observers = list(observers)
        self.record = tuple(record)
        self.divergence_limit = divergence_limit
        self.steps_taken = 0
        self._stop_reason: str | None = None
        self.instances: dict[str, FmuInstance] = {}
        self._archives: dict[Path, FmuArchive] = {}
        self._workdir: Path | None = None

    # -- time ------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.start_time + self.steps_taken * self.step_size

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
        self._workdir = Path(tempfile.mkdtemp(prefix="cosim_"))
        self.algorithm.bind(self.system.instance_names())
        for spec in self.system.instances:
            key = Path(spec.fmu).resolve()
            if key not in self._archives:
                self._archives[key] = FmuArchive.open(key, self._workdir)
            self.instances[spec.name] = FmuInstance(spec.name, self._archives[key])
        self._resolve()
        for spec in self.system.instances:
            instance = self.instances[spec.name]
            instance.instantiate()
            instance.set_values(spec.parameters)
            instance.setup(self.start_time, self.stop_time)
            instance.enter_initialization_mode()
        self._evaluate_sources(self.start_time)
        for _ in range(len(self.instances)):     # settles chains of direct feedthrough
            self._exchange_all()
        for instance in self.instances.values():
            instance.exit_initialization_mode()
        self._exchange_all()
        self._communication_point()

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
        """Turn names into ports and index arrays, once."""
        outputs: dict[str, list[str]] = {name: [] for name in self.instances}
        for c in self.system.connections:
            self._check_causality(c.source, "output", "connection source")
            if c.source.variable not in outputs[c.source.instance]:
                outputs[c.source.instance].append(c.source.variable)
        self._output_ports = {name: self.instances[name].port(names) for name, names in outputs.items()}
        offsets, total = {}, 0
        for name, names in outputs.items():
            offsets[name] = total
            total += len(names)
        self._output_slices = {name: slice(offsets[name], offsets[name] + len(outputs[name])) for name in outputs}
        self.outputs = np.zeros(total)
        self.output_names = [f"{name}.{v}" for name, names in outputs.items() for v in names]

        fed: dict[VariableRef, str] = {}
        inputs: dict[str, list[str]] = {name: [] for name in self.instances}
        feeds: dict[str, list[tuple[str, int]]] = {name: [] for name in self.instances}
        for c in self.system.connections:
            self._register_feed(fed, inputs, feeds, c.target, f"connection from {c.source}",
                                ("output", offsets[c.source.instance] + outputs[c.source.instance].index(c.source.variable)))
        for i, s in enumerate(self.system.sources):
            self._register_feed(fed, inputs, feeds, s.target, f"source {s.name!r}", ("source", i))
        self._inputs: dict[str, _InputPlan] = {}
        for name in self.instances:
            kinds = feeds[name]
            self._inputs[name] = _InputPlan(
                port=self.instances[name].port(inputs[name]),
                from_outputs=np.array([k for k, (what, _) in enumerate(kinds) if what == "output"], dtype=int),
                output_index=np.array([i for what, i in kinds if what == "output"], dtype=int),
                from_sources=np.array([k for k, (what, _) in enumerate(kinds) if what == "source"], dtype=int),
                source_index=np.array([i for what, i in kinds if what == "source"], dtype=int))
        self.source_values = np.zeros(len(self.system.sources))
        self.source_names = [s.name for s in self.system.sources]
        self._record_ports = []
        for ref in self.record:
            self._instance(ref, "recorded variable")
            self._record_ports.append(self.instances[ref.instance].port([ref.variable]))
        self.columns = self.output_names + self.source_names + [str(r) for r in self.record]
        for observer in self.observers:
            observer.start(self.columns)

    def _register_feed(self, fed, inputs, feeds, target: VariableRef, what: str, feed) -> None:
        self._check_causality(target, "input", f"{what} to")
        if target in fed:
            raise CosimError(f"input {target} has two sources: {fed[target]} and {what}")
        fed[target] = what
        inputs[target.instance].append(target.variable)
        feeds[target.instance].append(feed)

    # -- primitives for the stepping algorithms ---------------------------------------------
    def set_inputs(self, name: str) -> None:
        plan = self._inputs[name]
        if not plan.port.names:
            return
        values = plan.port.values
        values[plan.from_outputs] = self.outputs[plan.output_index]
        values[plan.from_sources] = self.source_values[plan.source_index]
        plan.port.flush()

    def do_step(self, name: str, time: float, step_size: float) -> None:
        try:
            self.instances[name].do_step(time, step_size)
        except CosimError as exc:
            raise type(exc)(f"at t = {time:.6g} s (step {step_size:g} s): {exc}") from None

    def read_outputs(self, name: str) -> None:
        self.outputs[self._output_slices[name]] = self._output_ports[name].read()

    def _exchange_all(self) -> None:
        for name in self.instances:
            self.set_inputs(name)
            self.read_outputs(name)

    def _evaluate_sources(self, time: float) -> None:
        for i, source in enumerate(self.system.sources):
            self.source_values[i] = source.value(time)

    def _communication_point(self) -> None:
        time = self.time
        recorded = [port.read()[0] for port in self._record_ports]
        values = np.concatenate((self.outputs, self.source_values, recorded))
        for observer in self.observers:
            observer.observe(time, values)
        bad = ~np.isfinite(values) | (np.abs(values) > self.divergence_limit)
        if bad.any():
            k = int(np.argmax(bad))
            raise SimulationDiverged(time, self.columns[k], float(values[k]), self.divergence_limit)

    # -- running ---------------------------------------------------------------------------
    def step(self) -> float:
        """Take one communication step; returns the new time."""
        self.algorithm.step(self, self.time, self.step_size)
        self.steps_taken += 1
        self._evaluate_sources(self.time)
        self._communication_point()
        return self.time

    def run_until(self, end_time: float) -> None:
        """Step until ``end_time`` (the last step ends within 1e-9 steps of it)."""
        steps = round((end_time - self.start_time) / self.step_size)
        if abs(self.start_time + steps * self.step_size - end_time) > 1e-9 * self.step_size + 1e-12 * abs(end_time):
            raise CosimError(f"end time {end_time!r} is not a whole number of communication steps "
                             f"{self.step_size!r} from {self.start_time!r}")
        while self.steps_taken < steps:
            if self._stop_reason is not None:
                raise RunInterrupted(f"{self._stop_reason} at t = {self.time:.6g} s")
            self.step()

    def request_stop(self, reason: str) -> None:
        """Ask ``run_until`` to stop before its next step (safe from a signal handler)."""
        self._stop_reason = reason

    def close(self) -> None:
        for instance in self.instances.values():
            instance.close()
        self.instances.clear()
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None
