"""One instance's whole step as one closure: inputs written, FMI calls, outputs into its history.

The execution's primitives (``set_inputs``, ``do_step``, ``read_outputs``) cost a dozen Python frames per
instance and step, as much as the FMI calls themselves.  ``instance_step`` resolves everything once and does
the same work in one frame (two with the FMI calls):

* the inputs: the zero-order holds copied from the producers' newest samples inline (the common case), any
  linear or quadratic feed through ``InstanceInputs.write``; then the offsets and assigned values, as
  ``InstanceInputs.write`` applies them.  Gauss-Seidel takes the newest samples; Jacobi (``from_start``) those
  at or before the step's start, as ``set_inputs`` with ``latest_tick`` the start;
* the FMI calls: the instance's ``exchanger`` where it offers one (``FmuInstance``: fmi2SetReal, fmi2DoStep
  and fmi2GetReal in one frame), else the port's ``flush``, ``do_step`` and the outputs' ``read``;
* the outputs pushed into the instance's history, as ``OutputHistory.push`` does.

Results are those of the primitives, bit for bit: the same values reach the FMU in the same order.
"""
from __future__ import annotations

from typing import Callable

from cosim.errors import CosimError
from cosim.master.feeds import InstanceInputs
from cosim.master.history import DEPTH, OutputHistory
from cosim.master.instances import Instance, Port
from cosim.master.timebase import TimeBase


def exchange_of(instance: Instance, inputs: Port, outputs: Port) -> Callable[[float, float], None]:
    """Send ``inputs``, step, read ``outputs``: the instance's own fused calls if it has them."""
    exchanger = getattr(instance, "exchanger", None)        # optional: FmuInstance has it, a mock need not
    fused = exchanger(inputs, outputs) if exchanger is not None else None
    if fused is not None:
        return fused
    flush, do_step, read, sent = inputs.flush, instance.do_step, outputs.read, bool(inputs.names)

    def exchange(at: float, step: float) -> None:
        if sent:                          # as ``InstanceInputs.fill``: an instance without inputs gets no call
            flush()
        do_step(at, step)
        read()

    return exchange


def with_step_time(error: CosimError, at: float, length: float) -> CosimError:
    """``error`` as a step's failure says it: the step's start and length first."""
    return type(error)(f"at t = {at:.6g} s (step {length:g} s): {error}")


def instance_step(instance: Instance, inputs: InstanceInputs, outputs: Port, history: OutputHistory,
                  timebase: TimeBase, from_start: bool = False) -> Callable[[int, int], None]:
    """``step(tick, ticks)``: the instance steps ``[tick, tick + ticks]`` with the newest values (Gauss-Seidel),
    or with ``from_start`` with the newest at or before ``tick`` (Jacobi); a CosimError names the step's time
    and length."""
    exchange = exchange_of(instance, inputs.port, outputs)
    values, held, offsets, assigned = inputs.port.values, inputs.held, inputs.offsets, inputs.assigned
    write = inputs.write if inputs.approximated else None
    out_values, ticks, samples = outputs.values, history.ticks, history.samples
    time_at, tick_length, start, exact = timebase.time, timebase.tick, timebase.start, bool(timebase.exact)

    def step(tick: int, length: int) -> None:
        if write is None:
            for producer, pairs in held:
                sample = producer.samples[-1]
                if from_start and producer.ticks[-1] > tick:       # a slower producer's sample ahead of the start
                    sample = producer.samples[producer.usable(tick) - 1]
                for position, column in pairs:
                    values[position] = sample[column]
            if offsets:
                for position, offset in offsets.items():
                    values[position] += offset
            if assigned:
                for position, value in assigned.items():
                    values[position] = value
        else:
            write(tick if from_start else None, tick, length)
        at = time_at(tick) if exact else start + tick * tick_length     # ``TimeBase.time``, without its frame
        try:
            exchange(at, length * tick_length)
        except CosimError as exc:
            raise with_step_time(exc, at, length * tick_length) from None
        if len(ticks) == DEPTH:
            del ticks[0], samples[0]
        ticks.append(tick + length)
        samples.append(out_values[:])

    return step
