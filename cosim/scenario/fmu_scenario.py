"""One FMU as a scenario: what ``cosim simulate FMU`` runs, set up as FMPy's ``simulate_fmu`` sets it up.

The command's options become a scenario of one instance (``system:``), written as YAML: the run is then a
``cosim run`` in every way (its files, supervision, exit codes and ``cosim rerun``), and the file is kept in the
results folder (``scenario.yaml``) for the next run to edit.  What FMPy chooses, this chooses:

- the start and stop times: the options, else the default experiment's, else 0 and start + 1 s;
- the communication step: ``--step``, else the FMU's ``fixedInternalStepSize`` or its default experiment's
  ``stepSize`` (doubled until at most 1000 steps make the run), else ``fmpy.util.auto_interval``;
- the inputs (``--input``, a CSV file: a ``time`` column, then a column per input by its variable's name; two
  rows at one time are an event): a continuous Real input interpolated linearly, any other held, each applied at
  a step's start; the master lands a communication point where a value jumps (``breakpoints: jumps``), as FMPy
  lands on its input events;
- the outputs recorded: ``--output``, else every variable with causality output;
- ``--set NAME=VALUE``: a start value by the variable's name, its text read as the variable's type.

Every option is checked against the FMU's modelDescription here, each error naming the option.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from cosim.errors import CosimError, close_matches
from cosim.master.fmi.archive import read_description
from cosim.master.parameters import check_value, settable
from cosim.master.timebase import whole_ratio
from cosim.models.signals import time_order_problem
from cosim.scenario.csv_tables import TableError, column_values, read_csv_table
from cosim.scenario.run_names import name_problem

_IDENTIFIER = re.compile(r"[^A-Za-z0-9_]")


@dataclass(frozen=True)
class FmuRequest:
    """``cosim simulate``'s options: None where FMPy's default is wanted."""

    fmu: Path
    start_time: float | None = None
    stop_time: float | None = None
    step: float | None = None
    input: Path | None = None
    outputs: tuple[str, ...] | None = None
    #: ``--set NAME=VALUE``, as given
    values: tuple[tuple[str, str], ...] = ()


def default_times(md: Any, start: float | None, stop: float | None, step: float | None) -> tuple[float, float, float]:
    """Start, stop and communication step as FMPy's ``simulate_fmu`` takes them (see the module's docstring)."""
    from fmpy.util import auto_interval

    experiment = md.defaultExperiment
    start = float(start if start is not None else
                  experiment.startTime if experiment is not None and experiment.startTime is not None else 0.0)
    stop = float(stop if stop is not None else
                 experiment.stopTime if experiment is not None and experiment.stopTime is not None else start + 1.0)
    for option, value in (("--start-time", start), ("--stop-time", stop)):
        if not math.isfinite(value):
            raise CosimError(f"{option}: expected a finite time, found {value!r}")
    if not stop > start:
        raise CosimError(f"--stop-time {stop:g} s must come after --start-time {start:g} s")
    if step is None:
        given = md.coSimulation.fixedInternalStepSize
        given = given if given is not None else experiment.stepSize if experiment is not None else None
        if given is None:
            step = float(auto_interval(stop - start))
        else:
            step = float(given)
            while (stop - start) / step > 1000:
                step *= 2
    return start, stop, min(float(step), stop - start)           # a longer step: one step to the stop, as FMPy


def instance_name(md: Any) -> str:
    """The instance's name: the model identifier, made a name (letters, digits, _)."""
    name = _IDENTIFIER.sub("_", md.coSimulation.modelIdentifier or "fmu")
    return name if name[:1].isalpha() or name[:1] == "_" else f"fmu_{name}"


def scenario_for(request: FmuRequest) -> dict[str, Any]:
    """The scenario (as the YAML's data) that runs ``request``."""
    fmu = Path(request.fmu).resolve()
    if not fmu.is_file():
        raise CosimError(f"{request.fmu}: no such FMU file")
    md = read_description(fmu)
    variables = {v.name: v for v in md.modelVariables}
    start, stop, step = default_times(md, request.start_time, request.stop_time, request.step)
    _check_stop(md, fmu, stop - start, step)
    name = instance_name(md)
    outputs = request.outputs if request.outputs is not None else tuple(
        v.name for v in md.modelVariables if v.causality == "output")
    for output in outputs:
        if output not in variables:
            raise CosimError(f"--output {output}: {fmu.name} has no variable {output!r}"
                             f"{close_matches(output, variables)}")
    scenario_name = fmu.stem if name_problem(fmu.stem) is None else name
    scenario: dict[str, Any] = {
        "name": scenario_name, "description": f"cosim simulate {fmu.name}",
        **({"start_time": start} if start else {}), "stop_time": stop, "step": step,
        "system": {"instances": [{"name": name, "fmu": str(fmu),
                                  **({"parameters": _values(request.values, variables, fmu)}
                                     if request.values else {})}]},
        "record": [f"{name}.{output}" for output in outputs],
    }
    if request.input is not None:
        scenario["system"]["sources"] = _sources(Path(request.input), variables, name, fmu)
    return scenario


def _check_stop(md: Any, fmu: Path, duration: float, step: float) -> None:
    """A stop time off the step grid needs a shorter last step, which an FMU that cannot vary its step cannot
    take (FMPy then ends the run early, at the last whole step; this says why instead)."""
    if whole_ratio(duration, step) is None and not md.coSimulation.canHandleVariableCommunicationStepSize:
        raise CosimError(f"--stop-time: the run of {duration:g} s is not a whole number of steps of {step:g} s, and "
                         f"{fmu.name} cannot take the shorter last step to it (canHandleVariableCommunicationStepSize"
                         f"=\"false\"): give a stop time on the step grid, or --step dividing the run")


def _values(given: Sequence[tuple[str, str]], variables: dict[str, Any], fmu: Path) -> dict[str, Any]:
    values: dict[str, Any] = {}
    settables = [n for n, v in variables.items() if settable(v)]
    for key, text in given:
        variable = variables.get(key)
        where = f"--set {key}={text}"
        if variable is None:
            raise CosimError(f"{where}: {fmu.name} has no variable {key!r}{close_matches(key, settables)}")
        value = typed_value(variable, text, where)
        check_value(variable, value, where, settables)
        values[key] = value
    return values


def typed_value(variable: Any, text: str, where: str) -> float | int | bool | str:
    """``text`` as a value of ``variable``'s type: a Real's number, an Integer's whole number, a Boolean's
    true/false (or 1/0), a String's text as it is."""
    kind = variable.type
    try:
        if kind == "Real":
            return float(text)
        if kind in ("Integer", "Enumeration"):
            return int(text)
    except ValueError:
        raise CosimError(f"{where}: {variable.name} is {kind}; expected "
                         f"{'a number' if kind == 'Real' else 'a whole number'}, found {text!r}") from None
    if kind == "Boolean":
        word = text.strip().lower()
        if word not in ("true", "false", "1", "0"):
            raise CosimError(f"{where}: {variable.name} is Boolean; expected true or false, found {text!r}")
        return word in ("true", "1")
    return text


def _sources(table: Path, variables: dict[str, Any], name: str, fmu: Path) -> list[dict[str, Any]]:
    """A source per input column of ``table`` (named as given in messages, absolute in the scenario), each as
    FMPy applies it."""
    try:
        frame = read_csv_table(table)
    except TableError as exc:
        raise CosimError(f"--input {table}: {exc}") from None
    columns = [str(c) for c in frame.columns]
    if not columns or columns[0] != "time":
        raise CosimError(f"--input {table}: the first column must be 'time' (the cross-check's format: time, then "
                         f"an input per column), found {columns[:1] or 'none'}")
    inputs = [n for n, v in variables.items() if v.causality == "input" or v.variability == "tunable"]
    times = tuple(_numbers(frame["time"], table, "time"))
    problem = time_order_problem(times, first=2, row="row")
    if problem:
        raise CosimError(f"--input {table}: {problem}")
    sources = []
    for column in columns[1:]:
        variable = variables.get(column)
        if variable is None or column not in inputs:
            what = "no variable" if variable is None else f"no input (its causality is {variable.causality!r})"
            raise CosimError(f"--input {table}: column {column!r}: {fmu.name} has {what} {column!r}"
                             f"{close_matches(column, inputs)}")
        kind, _ = column_values(frame[column])
        if (kind == "text") != (variable.type == "String"):
            raise CosimError(f"--input {table}: column {column!r} holds {'texts' if kind == 'text' else 'numbers'}, "
                             f"and {column} is {variable.type}")
        continuous = variable.type == "Real" and variable.variability == "continuous" and kind == "number"
        signal = {"kind": "table", "file": str(table.resolve()), "column": column,
                  "interpolation": "linear" if continuous else "previous", "breakpoints": "jumps"}
        sources.append({"name": column, "target": f"{name}.{column}", "signal": signal})
    return sources


def _numbers(column: Any, table: Path, name: str) -> list[float]:
    kind, values = column_values(column)
    if kind != "number" or not all(math.isfinite(v) for v in values):
        raise CosimError(f"--input {table}: column {name!r} must hold finite numbers")
    return list(values)


def scenario_text(scenario: dict[str, Any]) -> str:
    """``scenario_for``'s scenario as a YAML file's text."""
    import yaml

    header = "# written by cosim simulate: edit it and run it with cosim run (paths are absolute)\n"
    return header + yaml.safe_dump(scenario, sort_keys=False, allow_unicode=True, width=100)
