"""An execution owns the instances of a system and the values they exchange, as libcosim's does.

It opens and instantiates every instance (through an instance factory: FMUs
by default, a mock in the master's unit tests), applies parameters, runs FMI
initialization, and offers the primitives a stepping algorithm orders:
``act`` (the manipulators at a step boundary), ``set_inputs`` (from the
producers' output histories and the manipulators' changes), ``do_step`` and
``read_outputs``, ``save`` and ``restore``.  Time is integer ticks of the
base step (``timebase.py``); each instance steps a whole number of ticks, its
rate (multi-rate).

One step (``step``), as libcosim's ``execution::impl::step()``: the
algorithm steps the instances (the manipulators acting at the step
boundaries it takes: one for the fixed steps, each attempt's for error
control), the observers are told the new communication point (and the run
is checked for divergence).  ``run_until`` communicates at the points the
algorithm lands on; the fixed steps run in C where the compiled loop can take
them (``kernel/``: the algorithm, the manipulators and the observers each say
whether and how), with the same numbers.

Between steps a program may read any variable (``get``), pin an input to a
value or set a tunable parameter (``set``), and release a pinned input
(``release``).  ``save``/``restore`` roll the whole execution back (FMU
states, the master's histories, the manipulators' state), for
error-controlled stepping.
"""
from __future__ import annotations

import ctypes
import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from cosim.errors import CosimError, RunInterrupted, SimulationDiverged, close_matches
from cosim.master.algorithms.base import SteppingAlgorithm
from cosim.master.connections import connection_problem
from cosim.master.feeds import ConnectionFeed, InstanceInputs
from cosim.master.fmi.fmu_loader import FmuLoader
from cosim.master.fmi.port import doubles
from cosim.master.history import OutputHistory
from cosim.master.instances import Instance, InstanceFactory, InstanceTerminated, with_step_time
from cosim.master.kernel import library
from cosim.master.kernel.steps import STOPPED, CompiledSteps, SteppingParts
from cosim.master.manipulators import ConnectionPerturbations, Manipulator, PinnedInputs, SignalSources
from cosim.master.observers import Observer
from cosim.master.system_spec import SystemSpec, VariableRef
from cosim.master.texts import TextTable, text_columns
from cosim.master.timebase import RESOLUTION, TimeBase


@dataclass
class Snapshot:
    """Everything needed to roll an execution back to a communication point."""

    tick: int
    fmu_states: dict
    histories: dict
    manipulators: list


class Execution:
    def __init__(self, system: SystemSpec, step_size: float, algorithm: SteppingAlgorithm,
                 start_time: float = 0.0, stop_time: float | None = None,
                 observers: Sequence[Observer] = (), record: Sequence[VariableRef] = (),
                 divergence_limit: float = 1e6, exact_times: dict[int, float] | None = None,
                 manipulators: Sequence[Manipulator] = (), instance_factory: InstanceFactory | None = None,
                 texts: TextTable | None = None, timebase: TimeBase | None = None) -> None:
        """``manipulators`` act after the system's own (sources, perturbations) and before pinned inputs;
        ``instance_factory`` makes the instances (default: ``FmuLoader``); the execution closes it;
        ``texts``: the table that codes String values (``texts.py``; default: a new one in memory); ``timebase``:
        the run's time as ``Stepping.timebase`` gives it (its exact times and grid), instead of ``step_size``,
        ``start_time`` and ``exact_times``."""
        self.timebase = timebase or TimeBase(float(step_size), float(start_time), dict(exact_times or {}))
        self.system = system
        self.stop_time = stop_time
        self.algorithm = algorithm
        self.observers = list(observers)
        self.record = tuple(record)
        self.divergence_limit = divergence_limit
        self.texts = texts if texts is not None else TextTable()
        #: the columns that hold String codes (``texts.TextSeries`` decodes them)
        self.text_columns: tuple[str, ...] = ()
        #: the positions of the numeric columns when some are String codes (which cannot diverge), else None
        self._numeric_positions: list[int] | None = None
        #: a value is diverged outside [-bound, bound]: not finite, or beyond the limit
        self._bound = divergence_limit if divergence_limit < math.inf else sys.float_info.max
        self.tick = 0
        self._stop_reason: str | None = None
        #: 1 once a stop is asked for: the compiled loop reads it before each step
        self._stop_flag = ctypes.c_int64(0)
        #: the compiled loop, once made; ``compiled_refusal``: why it is not used (None: it is, or not asked yet)
        self._compiled: CompiledSteps | None = None
        #: the declared pins the compiled loop is given before each run of steps (``CompiledChanges.pins``)
        self._compiled_pins: list = []
        self.compiled_refusal: str | None = None
        self._stepped_compiled = False
        self.instances: dict[str, Instance] = {}
        self._factory = instance_factory or FmuLoader()
        self._pins = PinnedInputs()
        self._signal_sources = SignalSources(system.sources)
        self._perturbations = ConnectionPerturbations(system.connections)
        self.manipulators: list[Manipulator] = [self._signal_sources, self._perturbations,
                                                *manipulators, self._pins]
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
        self.initialize()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def initialize(self) -> None:
        """Open, instantiate and initialize every instance; on any failure everything is closed again
        (instances freed, temporary folders removed) before the error goes on."""
        try:
            self._initialize()
        except BaseException:
            self.close()
            raise

    def _initialize(self) -> None:
        if self.stop_time is not None:
            self._check_end(self.stop_time)
        for spec in self.system.instances:
            self.instances[spec.name] = self._factory.open(spec)
        self._resolve()                          # names checked before the algorithm orders anything
        self.algorithm.bind(self)
        for manipulator in self.manipulators:
            manipulator.bind(self)
        for spec in self.system.instances:
            instance = self.instances[spec.name]
            instance.instantiate()
            instance.set_values(spec.parameters)
            instance.setup(self.start_time, self.stop_time)
            instance.enter_initialization_mode()
        for name in self.instances:             # a first sample at t0 for every history
            self._histories[name].push(0, self._output_ports[name].read())
        for manipulator in self.manipulators:
            manipulator.initialize(self)
        for _ in range(len(self.instances)):     # settles chains of direct feedthrough
            self._exchange_all()
        for instance in self.instances.values():
            instance.exit_initialization_mode()
        self._exchange_all()
        self.algorithm.initialize(self)
        self.communicate()

    def _instance(self, ref: VariableRef, role: str) -> Instance:
        try:
            return self.instances[ref.instance]
        except KeyError:
            raise CosimError(f"{role} {ref}: no instance named {ref.instance!r} "
                             f"(instances: {', '.join(self.instances)})"
                             f"{close_matches(ref.instance, self.instances)}") from None

    def _variables_where(self, instance: str, fits: Callable[[Any], bool]) -> list[str]:
        """The names of ``instance``'s variables that ``fits`` accepts: the candidates a refusal offers."""
        return [v.name for v in self.instances[instance].model_description.modelVariables if fits(v)]

    def _check_causality(self, ref: VariableRef, expected: str, role: str) -> None:
        variable = self._instance(ref, role).variable(ref.variable)
        if variable.causality != expected:
            fitting = self._variables_where(ref.instance, lambda v: v.causality == expected)
            raise CosimError(f"{role} {ref}: variable has causality {variable.causality!r}, expected {expected!r}"
                             f"{close_matches(ref.variable, fitting)}")

    def _resolve(self) -> None:
        """Turn names into ports, histories and index arrays, once."""
        outputs: dict[str, list[str]] = {name: [] for name in self.instances}
        for c in self.system.connections:
            self._check_causality(c.source, "output", "connection source")
            if c.source.variable not in outputs[c.source.instance]:
                outputs[c.source.instance].append(c.source.variable)
        self._output_ports = {name: self.instances[name].port(names, self.texts) for name, names in outputs.items()}
        self._histories = {name: OutputHistory(len(names)) for name, names in outputs.items()}
        self.output_names = [f"{name}.{v}" for name, names in outputs.items() for v in names]

        fed: dict[VariableRef, str] = {}
        inputs: dict[str, list[str]] = {name: [] for name in self.instances}
        #: consumer -> (producer, order) -> (input positions, output columns), in order of appearance
        groups: dict[str, dict[tuple[str, int], tuple[list[int], list[int]]]] = {n: {} for n in self.instances}
        for c in self.system.connections:
            self._register_input(fed, inputs, c.target, f"connection from {c.source}", tunable_allowed=False)
            self._check_types(c)
            group = groups[c.target.instance].setdefault((c.source.instance, c.approximation), ([], []))
            group[0].append(len(inputs[c.target.instance]) - 1)
            group[1].append(outputs[c.source.instance].index(c.source.variable))
        for s in self.system.sources:        # a source may also drive a tunable parameter
            self._register_input(fed, inputs, s.target, f"source {s.name!r}", tunable_allowed=True,
                                 texts=s.gives_texts)
        self._inputs = {name: InstanceInputs(
            self.instances[name].port(inputs[name], self.texts),
            [ConnectionFeed(self._histories[producer], order, tuple(positions), tuple(columns))
             for (producer, order), (positions, columns) in groups[name].items()])
            for name in self.instances}
        self._clearing = [(self._inputs[name], self.rates[name]) for name in self.instances]
        self.source_names = [s.name for s in self.system.sources]
        self._source_functions = [s.function(self.texts.code) for s in self.system.sources]
        self._sources_tick: int | None = None
        self._sources_now: list[float] = []
        self.columns = self.output_names + self.source_names
        self._record_ports = []
        self._record_owners: list[str] = []         # each record port's instance
        for ref in self.record:
            self._instance(ref, "recorded variable")
            if str(ref) not in self.columns:         # a connected output or a repeat is recorded once
                self._record_ports.append(self.instances[ref.instance].port([ref.variable], self.texts))
                self._record_owners.append(ref.instance)
                self.columns.append(str(ref))
        self.text_columns = text_columns(self.columns, {n: i.model_description for n, i in self.instances.items()},
                                         self.system.text_sources)
        if self.text_columns:
            self._numeric_positions = [k for k, c in enumerate(self.columns) if c not in self.text_columns]
        #: the row the observers get: a NumPy view of a C buffer that each communication point fills
        self._cells = doubles(len(self.columns))
        self._row = np.ctypeslib.as_array(self._cells) if self.columns else np.zeros(0)
        self._history_list = list(self._histories.values())
        for observer in self.observers:
            observer.start(self.columns)

    def _check_types(self, c) -> None:
        problem = connection_problem(c, *(self._instance(ref, "connection").variable(ref.variable)
                                          for ref in (c.source, c.target)))
        if problem:
            raise CosimError(problem)

    def _register_input(self, fed: dict[VariableRef, str], inputs: dict[str, list[str]], target: VariableRef,
                        what: str, tunable_allowed: bool, texts: bool = False) -> None:
        """``texts``: the source is a table of texts (``TextSteps``), which feeds a String variable only, as a
        numeric signal feeds any other."""
        variable = self._instance(target, f"{what} to").variable(target.variable)
        if tunable_allowed and (variable.type == "String") != texts:
            raise CosimError(f"{what} to {target}: variable is {variable.type}, and the source gives texts; a text "
                             f"feeds a String variable only" if texts else
                             f"{what} to {target}: variable is String; a numeric signal feeds a Real, Integer or "
                             f"Boolean variable (give the source a table of texts: points with text values, or a "
                             f"CSV column of texts; set a String as a parameter, or connect a String output to it)")
        if tunable_allowed and not _feedable(variable):
            fitting = self._variables_where(target.instance, _feedable)
            raise CosimError(f"{what} to {target}: variable has causality {variable.causality!r} and variability "
                             f"{variable.variability!r}; a source feeds an input or a tunable parameter"
                             f"{close_matches(target.variable, fitting)}")
        if not tunable_allowed:
            self._check_causality(target, "input", f"{what} to")
        if target in fed:
            raise CosimError(f"input {target} has two sources: {fed[target]} and {what}")
        fed[target] = what
        inputs[target.instance].append(target.variable)

    def _check_end(self, end_time: float) -> int:
        """``end_time`` as a tick: a whole number of every instance's step from the start, or a tick whose time is
        given exactly (a stop time after a shorter last step, ``stepping.py``)."""
        exact = next((tick for tick, t in self.timebase.exact.items() if t == end_time), None)
        if exact is not None:
            return exact
        ticks = self.timebase.ticks(end_time - self.start_time, "end time minus start time")
        if ticks % self.macro_ticks:
            steps = {n: r * self.step_size for n, r in self.rates.items()}
            raise CosimError(f"end time {end_time!r} s is not a whole number of every instance's step "
                             f"({', '.join(f'{n} {h:g} s' for n, h in steps.items())})")
        return ticks

    # -- what algorithms and manipulators see (``AlgorithmHost``, ``ManipulatorHost``) --------
    def instance_names(self) -> tuple[str, ...]:
        return tuple(self.instances)

    def model_description(self, name: str) -> Any:
        return self.instances[name].model_description

    def inputs(self, name: str) -> InstanceInputs:
        return self._inputs[name]

    def input_position(self, ref: VariableRef) -> int:
        self._instance(ref, "manipulated input")
        return self._fed_position(ref, "an input that the master feeds")

    def _fed_position(self, ref: VariableRef, what: str) -> int:
        """``ref``'s position among its instance's fed inputs; refused, with the fed inputs close to it, if none."""
        inputs = self._inputs[ref.instance]
        position = inputs.position(ref.variable)
        if position is None:
            raise CosimError(f"{ref} is not {what}{close_matches(ref.variable, inputs.port.names)}")
        return position

    def time_at(self, tick: int) -> float:
        return self.timebase.time(tick)

    def source_values(self, tick: int) -> list[float]:
        """Every source's value at ``tick``, in ``system.sources`` order: evaluated once per tick, for the
        instances due then (``SignalSources``) and the observers alike."""
        if tick != self._sources_tick:
            t = self.timebase.time(tick)
            self._sources_now = [value(t) for value in self._source_functions]
            self._sources_tick = tick
        return self._sources_now

    def is_due(self, name: str, tick: int) -> bool:
        return tick % self.rates[name] == 0

    def set_inputs(self, name: str, start_tick: int, step_ticks: int, latest_tick: int | None) -> None:
        """Feed ``name``'s inputs for its step ``[start_tick, start_tick + step_ticks]``.

        ``latest_tick``: the newest sample time a producer's value may come from
        (Jacobi: the step's start); None takes the newest computed (Gauss-Seidel).
        """
        self._inputs[name].fill(latest_tick, start_tick, step_ticks)

    def do_step(self, name: str, start_tick: int, step_ticks: int) -> None:
        """``name``'s fmi2DoStep from the grid's time at ``start_tick`` to its time at ``start_tick + step_ticks``,
        the difference of the two as the step (as FMPy gives it: an FMU that adds up its steps lands on the next
        communication point, not a rounding unit off it)."""
        time = self.timebase.time(start_tick)
        length = self.timebase.time(start_tick + step_ticks) - time
        try:
            self.instances[name].do_step(time, length)
        except CosimError as exc:
            raise with_step_time(exc, time, length) from None

    def read_outputs(self, name: str, end_tick: int) -> None:
        self._histories[name].push(end_tick, self._output_ports[name].read())

    def _exchange_all(self) -> None:
        """Initialization: inputs from the newest values, outputs re-read at t0."""
        for name in self.instances:
            self.set_inputs(name, 0, 0, None)
            self._histories[name].replace_newest(self._output_ports[name].read())

    def newest_outputs(self) -> np.ndarray:
        """Every connected output's newest sample, in ``output_names`` order."""
        return np.array([value for history in self._history_list for value in history.newest()], dtype=float)

    # -- one step: manipulators, the algorithm, the observers -------------------------------
    def step(self, ticks: int = 1) -> float:
        """Take one step of ``ticks`` base ticks and tell the observers; returns the new time."""
        self.advance(ticks)
        self.communicate()
        return self.time

    def advance(self, ticks: int = 1) -> None:
        """The algorithm's step of at most ``ticks`` base ticks (the manipulators acting at its boundaries); no
        observer."""
        if ticks != 1 and self.macro_ticks != 1:
            raise CosimError(f"a step of {ticks} ticks with instances on their own steps: multi-rate runs "
                             f"advance one base tick at a time")
        self.tick += self.algorithm.step(self, self.tick, ticks)

    def act(self, tick: int) -> None:
        """The manipulators act at the step boundary ``tick``: the changes of every instance due then are
        forgotten first, so each holds for exactly one step of its instance."""
        for inputs, rate in self._clearing:
            if tick % rate == 0:
                inputs.clear()
        for manipulator in self.manipulators:
            manipulator.step(self, tick)

    def communicate(self) -> None:
        """Tell the observers the values at the present tick and check them for divergence."""
        tick = self.tick
        time = self.timebase.time(tick)
        values: list[float] = []
        for history in self._history_list:
            values += history.samples[-1] if history.ticks[-1] <= tick else history.newest(tick)
        values += self.source_values(tick)
        for port in self._record_ports:
            values.append(port.read()[0])
        self._cells[:] = values
        for observer in self.observers:
            observer.observe(time, self._row)
        bound = self._bound
        if self._numeric_positions is not None:
            values = [values[k] for k in self._numeric_positions]
        # at once: a NaN makes the sum NaN, which fails the test; ``_diverged`` looks at each value
        if values and not (-bound <= min(values) and max(values) <= bound and -math.inf < sum(values) < math.inf):
            self._diverged(time, values)

    def _diverged(self, time: float, values: list[float]) -> None:
        """Raise for the first value outside the bound, if any; ``values``: the numeric columns' values (all
        columns' when none is a String)."""
        columns = self.columns if self._numeric_positions is None else [self.columns[k]
                                                                        for k in self._numeric_positions]
        k = next((k for k, value in enumerate(values) if not -self._bound <= value <= self._bound), None)
        if k is not None:                    # else every value is within the bound: their sum overflowed
            raise SimulationDiverged(time, columns[k], float(values[k]), self.divergence_limit)

    # -- between steps ---------------------------------------------------------------------
    def get(self, ref: VariableRef | str) -> float | str:
        """A variable's value now: a number as a float, a String's text."""
        ref = _ref(ref)
        return self._instance(ref, "variable").get_value(ref.variable)

    def set(self, ref: VariableRef | str, value: float | str) -> None:
        """Pin a fed input to ``value`` (until ``release``), or set a tunable parameter or unfed input now;
        a String variable takes a text."""
        ref = _ref(ref)
        instance = self._instance(ref, "variable")
        variable = instance.variable(ref.variable)
        if (variable.type == "String") != isinstance(value, str):
            raise CosimError(f"{ref}: variable is {variable.type}; expected "
                             f"{'a text' if variable.type == 'String' else 'a number'}, found {value!r}")
        position = self._inputs[ref.instance].position(ref.variable)
        if position is not None:
            self._pins.pin(ref.instance, position, self.texts.code(value) if isinstance(value, str) else value)
            return
        if not _feedable(variable):
            fitting = self._variables_where(ref.instance, _feedable)
            raise CosimError(f"{ref}: variable has causality {variable.causality!r} and variability "
                             f"{variable.variability!r}; between steps only an input or a tunable parameter can "
                             f"be set{close_matches(ref.variable, fitting)}")
        instance.set_values({ref.variable: value})

    def release(self, ref: VariableRef | str) -> None:
        ref = _ref(ref)
        self._instance(ref, "variable")
        position = self._fed_position(ref, "a pinned input")
        self._pins.release(ref.instance, position, str(ref))

    def save(self) -> Snapshot:
        return Snapshot(self.tick, {n: i.get_state() for n, i in self.instances.items()},
                        {n: h.snapshot() for n, h in self._histories.items()},
                        [m.save() for m in self.manipulators])

    def restore(self, snapshot: Snapshot) -> None:
        for name, state in snapshot.fmu_states.items():
            self.instances[name].set_state(state)
        for name, history in snapshot.histories.items():
            self._histories[name].restore(history)
        for manipulator, state in zip(self.manipulators, snapshot.manipulators):
            manipulator.restore(state)
        self.tick = snapshot.tick

    def free(self, snapshot: Snapshot) -> None:
        for name, state in snapshot.fmu_states.items():
            self.instances[name].free_state(state)
        snapshot.fmu_states.clear()

    # -- running ---------------------------------------------------------------------------
    def run_until(self, end_time: float) -> None:
        """Step until ``end_time`` (a whole number of every instance's step from the start), communicating at the
        points the algorithm lands on (every base tick for the fixed steps; every accepted step under error
        control)."""
        end = self._check_end(end_time)
        self._run(self.algorithm.communication_points(self, self.tick, end))

    def run_points(self, points: Iterable[int]) -> None:
        """Step to each of ``points`` (increasing ticks) in turn and communicate there: uneven steps."""
        self._run(list(points))

    def _run(self, points: Sequence[int]) -> None:
        """Step to each of ``points`` and communicate there and at every point the algorithm lands on before it:
        in C where the compiled loop can (``kernel/steps.py``: an observer gets the rows a block at a time), else,
        and from where a signal raised in it, in Python.  An instance that ends the run inside a step has its last
        sample recorded (``_last_sample``); one that ends it on the last point has completed the run."""
        try:
            self._run_steps(points)
        except InstanceTerminated as ended:
            end = next((point for point in points if point > self.tick), None)
            if end is None or not self._last_sample(ended, end, points[-1]):
                raise

    def _run_steps(self, points: Sequence[int]) -> None:
        compiled = self._compiled_steps()
        if compiled is not None:
            compiled.set_pins({key: value for pins in self._compiled_pins for key, value in pins().items()})
            try:
                ended, reached = compiled.run(self.tick, points)
            finally:
                self.tick = compiled.tick
            if ended == STOPPED:
                raise self._interrupted()
            points = points[reached:]
        for point in points:
            while self.tick < point:
                if self._stop_reason is not None:
                    raise self._interrupted()
                self.advance(point - self.tick)
                self.communicate()

    def _last_sample(self, ended: InstanceTerminated, end: int, last: int) -> bool:
        """After ``ended`` stopped its step from the present tick (towards ``end``, the next point, or the end of
        its own step on a step of its own): where its fmi2LastSuccessfulTime lies inside the step, the observers
        get a row there (as FMPy samples it; an ``output_interval`` does not thin it out): its outputs read then,
        the sources at that time, every other instance's outputs held from the step's start (not with a recorded
        variable of another instance, whose value there is unknown: the run then ends at the step's start).  True
        where an instance alone in its system reached the stop time (``last``, the last point asked for): the run
        is complete; else False, ``ended`` saying where its last sample is."""
        name = ended.instance
        step_end = end if self.macro_ticks == 1 else self.tick + self.rates[name]
        start, stop = self.time, self.timebase.time(step_end)
        reached = self.instances[name].last_successful_time()
        if (ended.time != start or reached is None or not start < reached <= stop + RESOLUTION
                or any(owner != name for owner in self._record_owners)):
            return False
        alone = len(self.instances) == 1            # else the others' values at the stop time are not known here
        completed = alone and stop - reached <= RESOLUTION * max(1.0, abs(stop))
        at = stop if completed else reached
        values: list[float] = []
        for other, history in self._histories.items():
            if other == name:
                values += self._output_ports[other].read()[:]
            else:
                values += history.samples[-1] if history.ticks[-1] <= self.tick else history.newest(self.tick)
        values += [value(at) for value in self._source_functions]
        for port in self._record_ports:
            values.append(port.read()[0])
        self._cells[:] = values
        for observer in self.observers:
            getattr(observer, "observe_last", observer.observe)(at, self._row)
        if completed and step_end >= last:
            return True
        ended.reached, ended.held = at, not alone
        return False

    def _interrupted(self) -> RunInterrupted:
        return RunInterrupted(f"{self._stop_reason} at t = {self.time:.6g} s")

    def request_stop(self, reason: str) -> None:
        """Ask ``run_until`` to stop before its next step (safe from a signal handler)."""
        self._stop_reason = reason
        self._stop_flag.value = 1

    @property
    def stepping(self) -> str:
        """How the steps were taken, for run.json: ``compiled``, or ``python`` and why."""
        if self._stepped_compiled:
            return "compiled"
        return f"python ({self.compiled_refusal or 'steps taken one at a time, not by run_until or run_points'})"

    def _compiled_steps(self) -> CompiledSteps | None:
        """The compiled loop for this execution, made on first use; None where it cannot step it (the reason in
        ``compiled_refusal``)."""
        if self._compiled is None and self.compiled_refusal is None and self.instances:
            parts = self._stepping_parts()
            self.compiled_refusal = parts if isinstance(parts, str) else parts.refusal()
            if self.compiled_refusal is None:
                self._compiled = CompiledSteps(parts, self._stop_flag)
                self._stepped_compiled = True
        return self._compiled

    def _stepping_parts(self) -> SteppingParts | str:
        """What the compiled loop needs, as the algorithm and the manipulators declare it; or why one of them
        cannot be stepped so."""
        unavailable = library.unavailable()            # first: a run without the library says so, whatever else
        if unavailable:
            return unavailable
        form = self.algorithm.block_stepping(self)
        if isinstance(form, str):
            return form
        changes = []
        for manipulator in self.manipulators:
            declared = getattr(manipulator, "compiled_changes", None)
            if declared is None:
                return f"the manipulator {type(manipulator).__name__} acts in Python (it gives no compiled_changes)"
            changes.append(declared())
        offsets = [(name, position) for c in changes for name, position, _ in c.offsets]
        if len(set(offsets)) < len(offsets):           # Python keeps the last one given, the loop would add both
            twice = next(o for o in offsets if offsets.count(o) > 1)
            return f"two manipulators add a signal to one input ({twice[0]}, input {twice[1]})"
        names = list(self.instances)
        index = {name: k for k, name in enumerate(names)}
        self._compiled_pins = [c.pins for c in changes if c.pins is not None]
        return SteppingParts(
            instances=[self.instances[n] for n in names], inputs=[self._inputs[n] for n in names],
            outputs=[self._output_ports[n] for n in names], histories=[self._histories[n] for n in names],
            order=[index[n] for n in form.order], jacobi=form.from_start, sources=self._source_functions,
            source_targets=[(index[name], position, k) for c in changes for name, position, k in c.sources],
            perturbations=[(index[name], position, signal) for c in changes for name, position, signal in c.offsets],
            recorded=[(index[owner], port) for owner, port in zip(self._record_owners, self._record_ports)],
            text_columns=bool(self.text_columns), columns=self.columns, divergence_limit=self.divergence_limit,
            bound=self._bound, timebase=self.timebase, observers=self.observers)

    @property
    def stop_requested(self) -> str | None:
        return self._stop_reason

    def close(self) -> None:
        self._compiled = None                # it calls the instances' FMI functions: not after they are freed
        if self.instances:                   # the observers started: tell them the run is over
            for observer in self.observers:
                observer.finish()
        for instance in self.instances.values():
            instance.close()
        self.instances.clear()
        self._factory.close()


def _feedable(variable: Any) -> bool:
    """What a source may drive: an input or a tunable parameter."""
    return variable.causality == "input" or (variable.causality == "parameter" and variable.variability == "tunable")


def _ref(ref: VariableRef | str) -> VariableRef:
    if isinstance(ref, VariableRef):
        return ref
    instance, _, variable = ref.partition(".")
    if not variable:
        raise CosimError(f"expected 'instance.variable', got {ref!r}")
    return VariableRef(instance, variable)
