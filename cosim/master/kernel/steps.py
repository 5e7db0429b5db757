"""The execution's fixed steps run by the compiled loop (``step_block.c``), a block of steps per call.

``Execution.run_until`` and ``run_points`` step here when ``SteppingParts.refusal`` finds nothing in the way:
Jacobi or Gauss-Seidel, every instance on the base step, an FMU whose ports are all Real, zero-order holds,
no manipulator but the system's sources, perturbations and pins, no String column, and the library built.
Otherwise (``refusal`` says why) the execution steps in Python, with the same numbers.

Python still computes every number the FMUs get, once per block: each step's times and length
(``TimeBase.time``), the sources at each step's start and end and the perturbations at each step's start
(the signals' own functions).  The loop in C only moves them: into the inputs, through the FMI calls,
into the row.  After each block the histories, the call statistics and the observers catch up, so between
blocks the execution is as the Python path leaves it.  A block ends early where a step fails, a value
diverges, or a stop is asked for (``stop_flag``, before the next step); each is raised as the Python path
raises it, with the rows computed before it recorded.

The rows go straight into a lone ``BlockRecorder``'s file (each row counted as it is written, so a worker
that dies keeps them), or else into a buffer that each block passes on to the observers.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from cosim.errors import CosimError, SimulationDiverged
from cosim.master.block_recorder import BlockRecorder
from cosim.master.feeds import InstanceInputs
from cosim.master.fmi.port import RealPort
from cosim.master.history import DEPTH, OutputHistory
from cosim.master.instance_step import with_step_time
from cosim.master.kernel import library
from cosim.master.observers import Observer
from cosim.master.timebase import TimeBase
from cosim.models.signals import Signal

#: steps per call of the loop: enough that Python's share per step is small, few enough for small buffers
BLOCK_STEPS = 512


@dataclass(frozen=True)
class SteppingParts:
    """What an execution hands the compiled loop, resolved, in the execution's orders (instances as it holds
    them: the histories' and the row's order)."""

    instances: Sequence[Any]
    inputs: Sequence[InstanceInputs]
    outputs: Sequence[Any]
    histories: Sequence[OutputHistory]
    #: the algorithm's stepping order (instance indices); None if it is not a fixed-step one
    order: Sequence[int] | None
    jacobi: bool
    single_rate: bool
    #: the sources' functions of time, and each one's (instance, input position)
    sources: Sequence[Callable[[float], float]]
    source_targets: Sequence[tuple[int, int]]
    #: (instance, input position, signal) for each perturbed connection
    perturbations: Sequence[tuple[int, int, Signal]]
    #: manipulators besides the system's sources, perturbations and pins
    other_manipulators: bool
    #: the recorded variables that are not connected outputs: (instance, port)
    recorded: Sequence[tuple[int, Any]]
    text_columns: bool
    columns: Sequence[str]
    divergence_limit: float
    bound: float
    timebase: TimeBase
    observers: Sequence[Observer]

    def refusal(self) -> str | None:
        """Why the compiled loop cannot step this execution, or None."""
        unavailable = library.unavailable()
        if unavailable:
            return unavailable
        if self.order is None:
            return "the algorithm is not Jacobi or Gauss-Seidel"
        if not self.single_rate:
            return "an instance steps on a step of its own"
        if self.other_manipulators:
            return "a manipulator of the program's own"
        if self.text_columns:
            return "a String column"
        for instance, inputs, outputs in zip(self.instances, self.inputs, self.outputs):
            if getattr(instance, "native_calls", lambda: None)() is None:
                return f"instance {instance.name!r} has no FMI functions to call directly (or --fmi-log)"
            if not (isinstance(inputs.port, RealPort) and isinstance(outputs, RealPort)):
                return f"instance {instance.name!r} exchanges variables that are not Real"
            if inputs.approximated:
                return f"instance {instance.name!r} gets an input approximated over the step (linear or quadratic)"
        if any(not isinstance(port, RealPort) for _, port in self.recorded):
            return "a recorded variable is not Real"
        return None


class CompiledSteps:
    """Runs an execution's steps in C; made once ``parts.refusal()`` is None, after initialization."""

    def __init__(self, parts: SteppingParts, stop_flag: ctypes.c_int64) -> None:
        self.parts = parts
        self._step_block = library.step_block()
        self._width = 1 + len(parts.columns)
        self._statistics = (library.Statistics * len(parts.instances))()
        self._outcome = library.Outcome()
        self._at, self._length, self._end = (library.c_double * BLOCK_STEPS)(), (library.c_double * BLOCK_STEPS)(), \
            (library.c_double * BLOCK_STEPS)()
        self._source_rows = (library.c_double * ((BLOCK_STEPS + 1) * len(parts.sources)))()
        self._perturbation_rows = (library.c_double * (BLOCK_STEPS * len(parts.perturbations)))()
        self._keep: list[Any] = []               # every buffer the plan points to lives as long as it
        self._rings: list[ctypes.Array] = []     # each instance's newest samples (``struct instance``'s ring)
        self._entries = (library.Instance * len(parts.instances))()
        for k, entry in enumerate(self._entries):
            self._fill_entry(k, entry)
        recorded = (library.Recorded * max(1, len(parts.recorded)))(
            *[library.Recorded(k, port.references[0]) for k, port in parts.recorded])
        order = self._int64s(parts.order)
        self._keep += [recorded, order, stop_flag]
        self.plan = library.Plan(
            stop=ctypes.pointer(stop_flag), jacobi=parts.jacobi, depth=DEPTH, n_instances=len(parts.instances),
            instances=self._entries, order=order, n_sources=len(parts.sources),
            n_perturbations=len(parts.perturbations), n_recorded=len(parts.recorded), recorded=recorded,
            bound=parts.bound, at=self._at, length=self._length, end=self._end, source_rows=self._source_rows,
            perturbation_rows=self._perturbation_rows, width=self._width)
        observers = parts.observers
        self._direct = observers[0] if len(observers) == 1 and isinstance(observers[0], BlockRecorder) else None
        if self._direct is None:
            self._rows = np.zeros((BLOCK_STEPS, self._width))
            self._row_count = library.c_int64(0)
        #: the tick the execution has reached (``run`` moves it, also when it raises)
        self.tick = 0

    def _int64s(self, values: Sequence[int]) -> ctypes.Array:
        array = (library.c_int64 * max(1, len(values)))(*values)
        self._keep.append(array)
        return array

    def _fill_entry(self, k: int, entry: library.Instance) -> None:
        parts = self.parts
        instance, inputs, outputs = parts.instances[k], parts.inputs[k], parts.outputs[k]
        component, set_real, do_step, get_real, codes, errors_logged, heartbeat = instance.native_calls()
        entry.heartbeat, entry.component = ctypes.addressof(heartbeat), component
        entry.set_real, entry.do_step, entry.get_real = set_real, do_step, get_real
        entry.code_set, entry.code_step, entry.code_get = codes
        entry.errors_logged = ctypes.pointer(errors_logged)
        entry.statistics = ctypes.pointer(self._statistics[k])
        port = inputs.port
        entry.n_in, entry.in_references, entry.in_values = len(port.names), port.references, port.values
        entry.n_out, entry.out_references, entry.out_values = len(outputs.names), outputs.references, outputs.values
        start, ring = (library.c_double * max(1, len(outputs.names)))(), \
            (library.c_double * max(1, DEPTH * len(outputs.names)))()
        self._keep += [start, heartbeat, errors_logged]
        self._rings.append(ring)
        entry.out_start, entry.ring = start, ring
        producers = {id(history): j for j, history in enumerate(parts.histories)}
        held = [value for history, pairs in inputs.held for position, column in pairs
                for value in (position, producers[id(history)], column)]
        entry.n_held, entry.held = len(held) // 3, self._int64s(held)
        offsets = [value for j, (target, position, _) in enumerate(parts.perturbations) if target == k
                   for value in (position, j)]
        entry.n_offsets, entry.offsets = len(offsets) // 2, self._int64s(offsets)
        sources = [value for j, (target, position) in enumerate(parts.source_targets) if target == k
                   for value in (position, j)]
        entry.n_sources, entry.sources = len(sources) // 2, self._int64s(sources)

    def set_pins(self, pins: dict[tuple[int, int], float]) -> None:
        """The pinned inputs for the next steps: (instance, input position) -> value."""
        for k, entry in enumerate(self._entries):
            mine = [(position, value) for (target, position), value in pins.items() if target == k]
            values = (library.c_double * max(1, len(mine)))(*[value for _, value in mine])
            self._keep.append(values)
            entry.n_pins, entry.pin_positions = len(mine), self._int64s([position for position, _ in mine])
            entry.pin_values = values

    # -- running -------------------------------------------------------------------------
    def run(self, tick: int, points: Sequence[int]) -> bool:
        """Step from ``tick`` to each of ``points`` (increasing ticks) and communicate there; True if a stop
        was asked for before all were reached.  ``self.tick`` is where it got, whatever it raises."""
        self.tick = tick
        for histories, outputs in zip(self.parts.histories, self.parts.outputs):
            outputs.values[:] = histories.samples[-1]         # the newest sample (a restore may have moved it)
        done = 0
        while done < len(points):
            if self._run_block(points, done):
                return True
            done = self._done
        return False

    def _run_block(self, points: Sequence[int], done: int) -> bool:
        parts, timebase = self.parts, self.parts.timebase
        window = self._sink()
        block = points[done:done + min(BLOCK_STEPS, window)]
        n = len(block)
        time = timebase.time
        times = [time(self.tick), *(time(point) for point in block)]
        tick_length = timebase.tick
        starts = [self.tick, *block[:-1]]
        self._at[:n] = times[:-1]
        self._end[:n] = times[1:]
        self._length[:n] = [(end - start) * tick_length for start, end in zip(starts, block)]
        if parts.sources:
            self._source_rows[:(n + 1) * len(parts.sources)] = [f(t) for t in times for f in parts.sources]
        if parts.perturbations:
            self._perturbation_rows[:n * len(parts.perturbations)] = \
                [signal.value(t) for t in times[:-1] for _, _, signal in parts.perturbations]
        for entry in self._entries:
            entry.samples = 0
        ctypes.memset(self._statistics, 0, ctypes.sizeof(self._statistics))
        self._step_block(ctypes.byref(self.plan), n, ctypes.byref(self._outcome))
        outcome = self._outcome
        self._catch_up(block, outcome.rows)
        self.tick = block[outcome.steps - 1] if outcome.steps else self.tick
        self._done = done + outcome.steps
        if outcome.kind == library.DONE:
            return False
        if outcome.kind == library.STOPPED:
            return True
        self._raise(outcome, block)

    def _sink(self) -> int:
        """Point the plan at where the next rows go; how many fit."""
        plan = self.plan
        if self._direct is not None:
            address, free, count_address, count = self._direct.row_window()
            plan.cells = ctypes.cast(address, library._doubles)
            plan.count = ctypes.cast(count_address, library._int64s)
            plan.count_base = count
            return free
        plan.cells = self._rows.ctypes.data_as(library._doubles)
        plan.count = ctypes.pointer(self._row_count)
        plan.count_base = 0
        return BLOCK_STEPS

    def _catch_up(self, block: Sequence[int], rows: int) -> None:
        """After a block: the histories, the call statistics and the observers as the Python path leaves them."""
        parts = self.parts
        for k, (entry, history) in enumerate(zip(self._entries, parts.histories)):
            width = entry.n_out
            ring = self._rings[k]
            for sample in range(max(0, entry.samples - DEPTH), entry.samples):
                first = (sample % DEPTH) * width
                history.push(block[sample], ring[first:first + width])
            counted = self._statistics[k]
            if counted.calls:
                parts.instances[k].statistics.merge(counted.calls, counted.total, counted.slowest,
                                                    library.FUNCTIONS.get(counted.slowest_function, ""),
                                                    counted.slowest_time)
        if self._direct is not None:
            self._direct.rows_added(rows)
            return
        for row in self._rows[:rows]:
            for observer in parts.observers:
                observer.observe(float(row[0]), row[1:])

    def _raise(self, outcome: library.Outcome, block: Sequence[int]) -> None:
        parts = self.parts
        if outcome.kind == library.DIVERGED:
            raise SimulationDiverged(self._end[outcome.rows - 1], parts.columns[outcome.column], outcome.value,
                                     parts.divergence_limit)
        instance = parts.instances[outcome.instance]
        function = library.FUNCTIONS[outcome.function]
        if outcome.kind == library.ROW_FAILED:          # a recorded variable's read, as ``communicate`` makes it
            instance.call_failed(function, outcome.status, self._end[outcome.rows], outcome.errors_before)
        at, length = self._at[outcome.steps], self._length[outcome.steps]
        try:
            instance.call_failed(function, outcome.status, at, outcome.errors_before)
        except CosimError as exc:
            raise with_step_time(exc, at, length) from None
