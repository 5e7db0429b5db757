"""The execution's fixed steps run by the compiled loop (``step_block.c``), a block of steps per call.

``Execution.run_until`` and ``run_points`` step here where the execution's parts say how: the algorithm gives
its steps' form (``BlockStepping``: Jacobi or Gauss-Seidel, every instance on the base step), every manipulator
its changes (``CompiledChanges``: the system's sources, perturbations and pins do), every observer takes a
block's rows at once (``observe_rows``), and ``SteppingParts.refusal`` finds nothing else in the way: an FMU
whose ports are all Real, zero-order holds, no String column, the library built.  Otherwise (the reason is
kept) the execution steps in Python, with the same numbers.

Python still computes every number the FMUs get, once per block: each step's times and length
(``TimeBase.time``), the sources at each step's start and end and the perturbations at each step's start
(the signals' own functions).  The loop in C only
moves them: into the inputs, through the FMI calls, into the row.  After each block the histories, the call
statistics and the observers catch up, so between blocks the execution is as the Python path leaves it.  A
block ends early where a step fails, a value diverges, or a stop is asked for (``stop_flag``, read before
each step); each is raised as the Python path raises it, with the rows computed before it recorded.  A
signal that raises hands the steps from there on to the Python path, which raises it where it would.

A block lasts about ``BLOCK_SECONDS`` (at most ``BLOCK_STEPS`` steps): a signal handler (a stop) waits at most
that long when no Python runs inside the FMUs.  The observers get a block's rows after it (an observer that
acts on each row as it comes, without ``observe_rows``, keeps the run on the Python path).  The rows go
straight into a lone ``BlockRecorder``'s file (each row counted as it is written, so a worker that dies keeps
them), also behind an ``OutputInterval``, whose thinning the loop does; the other observers get them from a
buffer after each block.  The signals are functions of time (the ``Signal`` protocol): a block's are evaluated
before it, a block's first row is the previous block's last.
"""
from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from cosim.errors import CosimError, SimulationDiverged
from cosim.master.block_recorder import BlockRecorder
from cosim.master.feeds import InstanceInputs
from cosim.master.fmi.port import RealPort
from cosim.master.history import DEPTH, OutputHistory
from cosim.master.instances import with_step_time
from cosim.master.kernel import library
from cosim.master.observers import Observer, OutputInterval, takes_blocks
from cosim.master.timebase import TimeBase
from cosim.models.signals import Signal

#: the most steps in one call of the loop (its buffers' length)
BLOCK_STEPS = 512
#: about how long a block lasts: its steps grow from ``FIRST_BLOCK_STEPS`` while blocks are shorter
BLOCK_SECONDS = 0.05
FIRST_BLOCK_STEPS = 8


@dataclass(frozen=True)
class SteppingParts:
    """What an execution hands the compiled loop, resolved, in the execution's orders (instances as it holds
    them: the histories' and the row's order): the algorithm's steps and the manipulators' changes as they
    declare them (``BlockStepping``, ``CompiledChanges``)."""

    instances: Sequence[Any]
    inputs: Sequence[InstanceInputs]
    outputs: Sequence[Any]
    histories: Sequence[OutputHistory]
    #: the stepping order (instance indices), and whether each instance is fed the outputs of the step's start
    order: Sequence[int]
    jacobi: bool
    #: the sources' functions of time, and (instance, input position, source index) for each input one feeds
    sources: Sequence[Callable[[float], float]]
    source_targets: Sequence[tuple[int, int, int]]
    #: (instance, input position, signal) for each signal added to what a connection feeds
    perturbations: Sequence[tuple[int, int, Signal]]
    #: the recorded variables that are not connected outputs: (instance, port)
    recorded: Sequence[tuple[int, Any]]
    text_columns: bool
    columns: Sequence[str]
    divergence_limit: float
    bound: float
    timebase: TimeBase
    observers: Sequence[Observer]

    def refusal(self) -> str | None:
        """Why the compiled loop cannot step this execution, or None (the library is there: the execution asked)."""
        if self.text_columns:
            return "a String column"
        if not all(takes_blocks(o) for o in self.observers):
            return "an observer of the program's own (it may act on each row as it comes)"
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


#: how ``CompiledSteps.run`` ended: every point reached, a stop asked for, or the rest left to Python
DONE, STOPPED, TO_PYTHON = "done", "stopped", "to python"
#: an outcome's kind before the loop has set it
NOT_CALLED = -1


def _double_array(n: int) -> ctypes.Array:
    return (ctypes.c_double * max(1, n))()


class CompiledSteps:
    """Runs an execution's steps in C; made once ``parts.refusal()`` is None, after initialization."""

    def __init__(self, parts: SteppingParts, stop_flag: ctypes.c_int64) -> None:
        self.parts = parts
        self._step_block = library.step_block()
        self.layout = shared = library.layout()
        self._width = 1 + len(parts.columns)
        self._statistics = (shared.Statistics * len(parts.instances))()
        self._outcome = shared.Outcome()
        self._at, self._length, self._end = (_double_array(BLOCK_STEPS) for _ in range(3))
        self._source_rows = _double_array((BLOCK_STEPS + 1) * len(parts.sources))
        self._perturbation_rows = _double_array(BLOCK_STEPS * len(parts.perturbations))
        self._row = _double_array(self._width)
        self._keep: list[Any] = [stop_flag]      # what the plan points to lives as long as it
        self._rings: list[ctypes.Array] = []     # each instance's newest samples (``struct instance``'s ring)
        self._entries = (shared.Instance * len(parts.instances))()
        for k, entry in enumerate(self._entries):
            self._fill_entry(k, entry)
        recorded = (shared.Recorded * max(1, len(parts.recorded)))(
            *[shared.Recorded(k, port.references[0]) for k, port in parts.recorded])
        order = self._int64s(parts.order)
        self._keep.append(recorded)
        self.plan = shared.Plan(
            stop=ctypes.pointer(stop_flag), jacobi=parts.jacobi, depth=DEPTH, n_instances=len(parts.instances),
            instances=self._entries, order=order, n_sources=len(parts.sources),
            n_perturbations=len(parts.perturbations), n_recorded=len(parts.recorded), recorded=recorded,
            bound=parts.bound, at=self._at, length=self._length, end=self._end, source_rows=self._source_rows,
            perturbation_rows=self._perturbation_rows, width=self._width, row=self._row)
        self._sink_to(parts.observers)
        self._pins: dict[tuple[str, int], float] | None = None
        self._block_steps = FIRST_BLOCK_STEPS
        self._last_sources: tuple[int, list[float]] | None = None     # the newest block's end: (tick, values)
        #: the tick the execution has reached (``run`` moves it, also when it raises)
        self.tick = 0

    def _int64s(self, values: Sequence[int]) -> ctypes.Array:
        array = (ctypes.c_int64 * max(1, len(values)))(*values)
        self._keep.append(array)
        return array

    def _fill_entry(self, k: int, entry: Any) -> None:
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
        start, ring = _double_array(len(outputs.names)), _double_array(DEPTH * len(outputs.names))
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
        sources = [value for target, position, j in parts.source_targets if target == k for value in (position, j)]
        entry.n_sources, entry.sources = len(sources) // 2, self._int64s(sources)

    def _sink_to(self, observers: Sequence[Observer]) -> None:
        """Where the rows go: a lone ``OutputInterval`` thins them in C for its recorder; a lone
        ``BlockRecorder`` (behind the interval or not) takes them straight into its file, any other observers
        from a buffer after each block."""
        self._interval = observers[0] if len(observers) == 1 and isinstance(observers[0], OutputInterval) else None
        targets = [self._interval.recorder] if self._interval is not None else list(observers)
        self._targets = targets
        self._direct = targets[0] if len(targets) == 1 and isinstance(targets[0], BlockRecorder) else None
        if self._interval is not None:
            plan, interval = self.plan, self._interval
            plan.thinned, plan.interval, plan.interval_start, plan.slack = 1, interval.interval, interval.origin, \
                interval.slack
        if self._direct is None:
            self._rows = np.zeros((BLOCK_STEPS, self._width))
            self._row_count = ctypes.c_int64(0)

    def set_pins(self, pins: Mapping[tuple[str, int], float]) -> None:
        """The pinned inputs for the next steps: (instance name, input position) -> value."""
        if pins == self._pins:
            return
        self._pins = dict(pins)
        for k, entry in enumerate(self._entries):
            name = self.parts.instances[k].name
            mine = [(position, value) for (instance, position), value in pins.items() if instance == name]
            entry.n_pins = len(mine)               # the entry keeps the arrays it is given (ctypes' _objects)
            entry.pin_positions = (ctypes.c_int64 * max(1, len(mine)))(*[position for position, _ in mine])
            entry.pin_values = (ctypes.c_double * max(1, len(mine)))(*[value for _, value in mine])

    # -- running -------------------------------------------------------------------------
    def run(self, tick: int, points: Sequence[int]) -> tuple[str, int]:
        """Step from ``tick`` to each of ``points`` (increasing ticks) and communicate there; (DONE, every point
        reached), (STOPPED, the points reached) if a stop was asked for, or (TO_PYTHON, the points reached) where
        a signal raised: the Python path takes the next steps.  ``self.tick`` is where it got, whatever it raises."""
        self.tick = tick
        for history, outputs in zip(self.parts.histories, self.parts.outputs):
            outputs.values[:] = history.samples[-1]           # the newest sample (a restore may have moved it)
        done = 0
        while done < len(points):
            started = time.perf_counter()
            ended, done = self._run_block(points, done)
            if ended is not DONE:
                return ended, done
            self._size_blocks(time.perf_counter() - started)
        return DONE, done

    def _size_blocks(self, seconds: float) -> None:
        if seconds < BLOCK_SECONDS / 2:
            self._block_steps = min(BLOCK_STEPS, 2 * self._block_steps)
        elif seconds > BLOCK_SECONDS:
            self._block_steps = max(1, self._block_steps // 2)

    def _run_block(self, points: Sequence[int], done: int) -> tuple[str, int]:
        """One block from ``points[done]`` on; (DONE, the points reached) to go on, else as ``run``."""
        block = points[done:done + min(self._block_steps, self._sink())]
        n = self._prepare(block)
        if n == 0:
            return TO_PYTHON, done
        block = block[:n]
        for entry in self._entries:
            entry.samples = 0
        ctypes.memset(self._statistics, 0, ctypes.sizeof(self._statistics))
        outcome = self._outcome
        outcome.kind = NOT_CALLED
        try:
            self._step_block(ctypes.byref(self.plan), n, ctypes.byref(outcome))
        finally:
            # A KeyboardInterrupt pending while the loop ran is raised as soon as the call returns: the
            # execution still catches up with the steps the FMUs took (the loop sets ``kind`` last, and no
            # Python exception can land inside it), so nothing computed is lost or left uncounted.
            if outcome.kind != NOT_CALLED:
                self._catch_up(block, outcome.steps)
                self.tick = block[outcome.steps - 1] if outcome.steps else self.tick
                self._pass_on(outcome.rows)
        if outcome.kind == self.layout.STOPPED:
            return STOPPED, done + outcome.steps
        if outcome.kind != self.layout.DONE:
            self._raise(outcome)
        return DONE, done + n

    def _prepare(self, block: Sequence[int]) -> int:
        """The block's times, lengths, sources and perturbations into the plan's buffers; how many of its steps
        have them all (fewer where a signal raised: each step needs the sources at its start and end and the
        perturbations at its start; the next block then has none and hands over to Python)."""
        parts, time_at = self.parts, self.parts.timebase.time
        ticks = [self.tick, *block]
        times = [time_at(tick) for tick in ticks]
        n = len(block)
        self._at[:n], self._end[:n] = times[:-1], times[1:]
        self._length[:n] = [end - start for start, end in zip(times[:-1], times[1:])]     # as ``Execution.do_step``
        if parts.sources:
            rows = self._evaluated(ticks, times, parts.sources)
            n = min(n, len(rows) - 1)
            self._source_rows[:len(rows) * len(parts.sources)] = [value for row in rows for value in row]
            if rows:
                self._last_sources = (ticks[len(rows) - 1], rows[-1])
        if parts.perturbations:
            signals = [signal.value for _, _, signal in parts.perturbations]
            rows = self._evaluated(ticks[:n], times[:n], signals, reuse=False)
            n = min(n, len(rows))
            self._perturbation_rows[:len(rows) * len(signals)] = [value for row in rows for value in row]
        return max(0, n)

    def _evaluated(self, ticks: Sequence[int], times: Sequence[float], functions: Sequence[Callable],
                   reuse: bool = True) -> list[list[float]]:
        """Each of ``functions`` at each time, one row per time; the rows up to the first time where one raises.
        With ``reuse``, the first tick's row is the previous block's last where that was the same tick."""
        rows: list[list[float]] = []
        start = 0
        if reuse and self._last_sources is not None and ticks and self._last_sources[0] == ticks[0]:
            rows.append(self._last_sources[1])
            start = 1
        for t in times[start:]:
            try:
                rows.append([f(t) for f in functions])
            except Exception:          # noqa: BLE001 -- the Python path raises it, at its step
                break
        return rows

    def _sink(self) -> int:
        """Point the plan at where the next rows go; how many fit."""
        plan = self.plan
        if self._direct is not None:
            address, free, count_address, count = self._direct.row_window()
            plan.cells = ctypes.cast(address, ctypes.POINTER(ctypes.c_double))
            plan.count = ctypes.cast(count_address, ctypes.POINTER(ctypes.c_int64))
            plan.count_base = count
        else:
            plan.cells = self._rows.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
            plan.count = ctypes.pointer(self._row_count)
            plan.count_base, free = 0, BLOCK_STEPS
        if self._interval is not None:
            plan.threshold = self._interval.threshold
        return free

    def _catch_up(self, block: Sequence[int], steps: int) -> None:
        """After a block: the histories and the call statistics as the Python path leaves them."""
        parts = self.parts
        for k, (entry, history) in enumerate(zip(self._entries, parts.histories)):
            width, ring = entry.n_out, self._rings[k]
            for sample in range(max(0, entry.samples - DEPTH), entry.samples):
                first = (sample % DEPTH) * width
                history.push(block[sample], ring[first:first + width])
            counted = self._statistics[k]
            if counted.calls:
                parts.instances[k].statistics.merge(counted.calls, counted.total, counted.slowest,
                                                    self.layout.FUNCTIONS.get(counted.slowest_function, ""),
                                                    counted.slowest_time)

    def _pass_on(self, rows: int) -> None:
        """The block's rows to the observers (already in the file of a direct ``BlockRecorder``)."""
        if self._interval is not None:
            self._interval.threshold = self.plan.threshold
        if self._direct is not None:
            self._direct.rows_added(rows)
            return
        block = self._rows[:rows]
        for observer in self._targets:
            observer.observe_rows(block[:, 0], block[:, 1:])

    def _raise(self, outcome: Any) -> None:
        parts = self.parts
        if outcome.kind == self.layout.DIVERGED:
            raise SimulationDiverged(outcome.time, parts.columns[outcome.column], outcome.value,
                                     parts.divergence_limit)
        instance = parts.instances[outcome.instance]
        function = self.layout.FUNCTIONS[outcome.function]
        if outcome.kind == self.layout.ROW_FAILED:          # a recorded variable's read, as ``communicate`` makes it
            instance.call_failed(function, outcome.status)
        at, length = self._at[outcome.steps], self._length[outcome.steps]
        try:
            instance.call_failed(function, outcome.status, at, outcome.errors_before)
        except CosimError as exc:
            raise with_step_time(exc, at, length) from None
