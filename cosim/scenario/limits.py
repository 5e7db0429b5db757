"""How much work a scenario may ask for: the ``limits:`` section, and the check of a scenario against it.

A setting can pass every other check and still ask for absurd work: a stage
``max_internal_step`` of 1e-12 s (a run that never ends), a noise
``sample_time`` of 1e-9 s (samples that fill the memory), millions of table
rows.  The loader refuses such a scenario before anything runs, naming the key
and the limit; ``limits:`` raises (or lowers) a limit on purpose.  The counts
come from the settings (``duration / max_internal_step``, each signal's
``breakpoint_count``), so nothing is listed to count it.  The breakpoints are
then checked against the time base the run would need (``events.TickFinder``),
so a set of breakpoints no run can land on is refused with its key too.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Iterator

from cosim.errors import CosimError
from cosim.master.algorithms import events
from cosim.master.system_spec import SystemSpec
from cosim.models.signals import Noise, Product, Signal, Sum
from cosim.scenario.reader import Reader
from cosim.scenario.xy_setup import XYSetup


@dataclass(frozen=True)
class Limits:
    """The largest work a run may ask for; ``fmu_unpacked_bytes`` is for the FMU loader (an archive's size)."""

    internal_steps: float = 1e7
    noise_samples: float = 1e7
    breakpoints: float = 1e7
    fmu_unpacked_bytes: int = 1 << 30


LIMIT_KEYS = tuple(f.name for f in fields(Limits))


def read_limits(r: Reader) -> Limits:
    """The ``limits`` section that ``r`` reads: positive numbers, a whole number of bytes."""
    r.check_keys(LIMIT_KEYS)
    values = {key: r.number(key, getattr(Limits, key), positive=True) for key in LIMIT_KEYS}
    size = values["fmu_unpacked_bytes"]
    if size != int(size):
        r.fail(f"expected a whole number of bytes, found {size:g}", "fmu_unpacked_bytes")
    return Limits(**{**values, "fmu_unpacked_bytes": int(size)})


def work_problem(setup: XYSetup | SystemSpec, duration: float, step: float, event_exact: bool,
                 limits: Limits, start: float = 0.0) -> tuple[str, str] | None:
    """What asks for too much work, as (key, message), or None.

    ``setup`` is the built-in X-Y setup or a system of its own; ``event_exact``: the run lands on the
    breakpoints (a fixed-step run; error-controlled steps do not); ``start``: the run's start time.
    """
    internal = setup.stage_parameters.get("max_internal_step") if isinstance(setup, XYSetup) else None
    if internal is not None and duration / internal > limits.internal_steps:
        return "stage.max_internal_step", (
            f"duration / max_internal_step = {duration:g} s / {internal:g} s = {duration / internal:.3g} "
            f"internal steps of the stage; at most {limits.internal_steps:.3g} are allowed "
            f"(limits.internal_steps raises it)")
    leaves = [(key, leaf) for key, signal in _signals(setup) for key, leaf in _leaves(key, signal)]
    for key, leaf in leaves:
        if isinstance(leaf, Noise) and duration / leaf.sample_time > limits.noise_samples:
            return f"{key}.sample_time", (
                f"duration / sample_time = {duration:g} s / {leaf.sample_time:g} s = "
                f"{duration / leaf.sample_time:.3g} noise samples; at most {limits.noise_samples:.3g} are allowed "
                f"(limits.noise_samples raises it)")
    counts = [(leaf.breakpoint_count(start, start + duration), key) for key, leaf in leaves]
    total = sum(count for count, _ in counts)
    if total > limits.breakpoints:
        most, key = max(counts)
        return key, (f"the sources have {total:.3g} breakpoints in the run, {most:.3g} of them here; at most "
                     f"{limits.breakpoints:.3g} are allowed (limits.breakpoints raises it)")
    return _time_base_problem(setup, duration, step, start) if event_exact else None


def _time_base_problem(setup: XYSetup | SystemSpec, duration: float, step: float,
                       start: float) -> tuple[str, str] | None:
    """The source whose breakpoints need a time base finer than the run allows, as (key, message), or None: the
    run's schedule as ``events.run_schedule`` makes it (its whole steps, the breakpoints as times from the start,
    one in a shorter last step too), one source at a time so that the message names the one that passes."""
    _, _, span = events.span_of(duration, step)
    finder = events.TickFinder(span, step)
    last: tuple[str, list] | None = None
    try:
        for key, signal in _signals(setup):
            times = [(t, events.rational(t - start)) for t in signal.breakpoints(start, start + duration)]
            off_grid = [(t, r) for t, r in times if finder.grid_tick(r) is None]
            if off_grid:
                last = key, off_grid
                finder.add(off_grid)
        if last is not None:
            finder.end(last[1])
    except CosimError as exc:
        return last[0], str(exc)
    return None


def _signals(setup: XYSetup | SystemSpec) -> Iterator[tuple[str, Signal]]:
    """Every signal the scenario feeds the run, with the key it stands at in the file."""
    if isinstance(setup, SystemSpec):
        for i, source in enumerate(setup.sources):
            yield f"system.sources[{i}].signal", source.signal
        return
    for section, signals in (("references", setup.references), ("disturbances", setup.disturbances),
                             ("measurement_noise", setup.measurement_noise)):
        for axis, signal in signals.items():
            yield f"{section}.{axis}", signal
    for name, signal in setup.stage_signals.items():
        yield f"stage.{name}", signal


def _leaves(key: str, signal: Signal) -> Iterator[tuple[str, Signal]]:
    """The signals a sum or product is made of, down to the kinds that are not, with their keys."""
    if isinstance(signal, (Sum, Product)):
        name = "terms" if isinstance(signal, Sum) else "factors"
        for i, part in enumerate(signal.terms if isinstance(signal, Sum) else signal.factors):
            yield from _leaves(f"{key}.{name}[{i}]", part)
    else:
        yield key, signal
