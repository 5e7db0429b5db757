"""A scenario co-simulated in this process: its system built, checked against the FMUs, and stepped.

``cosimulate`` is the run itself, recording into the observer it is given (a
supervised worker's block file, or memory for ``simulate``): set-up errors
raise, a run that fails is a partial ``RunResult``.  ``simulate`` runs it here
and gives the result with its rows; ``cosim run`` runs it in a supervised
worker (``processes.supervisor``) so that a crashing FMU cannot take the
command with it.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import TYPE_CHECKING

from cosim.errors import CosimError, ScenarioError
from cosim.master.capabilities import check_once_per_process
from cosim.master.connections import connection_problem
from cosim.master.declared_units import column_units
from cosim.master.execution import Execution
from cosim.master.fmi.description_checks import fmu_warnings, warning_lines
from cosim.master.fmi.fmu_loader import FmuLoader
from cosim.master.instances import InstanceTerminated
from cosim.master.observers import Recorder, RecordingObserver, thinned
from cosim.master.parameters import check_parameters
from cosim.master.series import TimeSeries, as_series
from cosim.master.stepping import plan_stepping
from cosim.master.texts import TextTable, text_columns, with_texts
from cosim.runs.run_result import COMPLETE, PARTIAL, RunResult
from cosim.runs.stop_requests import StopRequests, stop_on_interrupt
from cosim.scenario.settings import Scenario
from cosim.scenario.yaml_source import locate
from cosim.xy.xy_system import build_system

if TYPE_CHECKING:                  # the steps need no pandas: a run's frames are made after them
    import pandas as pd


def expected_rows(scenario: Scenario) -> int:
    """The recorded points of a fixed-step run (an error-controlled run's recorder grows past it)."""
    return int(scenario.duration / (scenario.output_interval or scenario.step)) + 2


def simulate(scenario: Scenario, fmu_dir: Path | None = None) -> RunResult:
    """Co-simulate in this process; never raises for a failed run: the result says partial and why.

    SIGINT stops the run at the next step boundary (partial results).
    """
    recorder = RecordingObserver(initial_rows=expected_rows(scenario))
    stop = StopRequests()
    texts = TextTable()
    with stop_on_interrupt(stop):
        result = cosimulate(scenario, fmu_dir, recorder,
                            FmuLoader(max_unpacked_bytes=scenario.limits.fmu_unpacked_bytes), stop, texts)
    return with_recorded_rows(result, recorder.to_dataframe(), texts.texts)


def with_recorded_rows(result: RunResult, series: TimeSeries | pd.DataFrame,
                       texts: list[str] | tuple[str, ...] = ()) -> RunResult:
    """``result`` with the rows its recorder kept; ``texts``: the run's String values in code order, which decode
    its String columns."""
    return result.with_rows(with_texts(as_series(series), result.text_columns, texts))


def cosimulate(scenario: Scenario, fmu_dir: Path | None, recorder: Recorder, loader: FmuLoader,
               stop: StopRequests, texts: TextTable | None = None) -> RunResult:
    """Run the co-simulation, recording into ``recorder`` (a String as its code in ``texts``); set-up errors
    raise, a failed run is a partial result.  The result holds no rows: the recorder does."""
    system = build_system(scenario, fmu_dir)
    try:
        descriptions = check_parameters(system)           # each instance's modelDescription, read once
        check_once_per_process(system, descriptions)
        warnings = fmu_warnings({spec.name: spec.fmu for spec in system.instances}, scenario.strict_fmus)
    except CosimError as exc:
        raise type(exc)(f"{scenario.path}: {exc}") from None
    if scenario.own_system is not None:
        check_connections(scenario, descriptions)
    try:
        stepping = plan_stepping(system, descriptions, scenario.duration, scenario.step, scenario.coupling,
                                 scenario.order, scenario.step_control, scenario.start_time,
                                 scenario.stop_time)
    except CosimError as exc:
        raise type(exc)(f"{scenario.path}: {exc}") from None
    started = time.perf_counter()
    status, reason, error, ended = COMPLETE, None, None, None
    recorder = thinned(recorder, scenario.output_interval, scenario.start_time)
    execution = Execution(system, stepping.tick, stepping.algorithm, stop_time=scenario.stop_time,
                          observers=[recorder], record=scenario.recorded_variables,
                          divergence_limit=scenario.divergence_limit, timebase=stepping.timebase(scenario.start_time),
                          instance_factory=loader, texts=texts)
    try:
        stop.attach(execution)
        with execution:
            stepping.run(execution, scenario.stop_time)
    except CosimError as exc:
        status, reason, error = PARTIAL, str(exc), exc
    except InstanceTerminated as exc:      # the FMU ended the run (fmi2Terminated): a complete run, ended early
        ended, reason = exc, str(exc)
    finally:
        stop.attach(None)
    if recorder.rows == 0 and error is not None:    # nothing was computed: a set-up error (a refused mode too)
        if str(scenario.path) in str(error):
            raise error
        raise type(error)(f"{scenario.path}: {error}") from None
    wall = time.perf_counter() - started
    details = {**run_details(scenario), "stepping": execution.stepping, **stepping.details}
    if ended is not None:
        details["ended_by"] = {"instance": ended.instance, "time": ended.time if ended.reached is None else ended.reached}
    if warnings:
        details["fmu_warnings"] = {path: list(problems) for path, problems in warnings.items()}
    log = stepping.step_log
    if log is not None:
        details["step_control"] = {**dataclasses.asdict(scenario.step_control), "accepted_steps": log.accepted,
                                   "rejected_steps": log.rejected}
    details["fmi_calls"] = {name: instance.statistics.as_dict() for name, instance in loader.instances.items()}
    return RunResult(scenario, status, reason, wall, error, details=details, step_log=log,
                     units=column_units(system, descriptions), text_columns=execution.text_columns,
                     ticks=execution.tick, rows=recorder.rows)


def preflight_report(scenario: Scenario, fmu_dir: Path | None) -> str:
    """``cosim check``'s report of one scenario: its system built and checked against the FMUs as a run checks it
    (nothing is stepped; error control's round trip is tried); its errors name the file (and the sweep case)."""
    from cosim.master.preflight import preflight

    where = f"{scenario.path}" + (f" ({scenario.name})" if scenario.case_values else "")
    try:
        system = build_system(scenario, fmu_dir)
        descriptions = check_parameters(system)
        if scenario.own_system is not None:
            check_connections(scenario, descriptions)
        warnings = fmu_warnings({spec.name: spec.fmu for spec in system.instances}, scenario.strict_fmus)
        stepping = plan_stepping(system, descriptions, scenario.duration, scenario.step, scenario.coupling,
                                 scenario.order, scenario.step_control, scenario.start_time,
                                 scenario.stop_time)
        base = stepping.tick if scenario.step_control else scenario.step      # the grid the report describes
        report = preflight(system, base, scenario.coupling, scenario.order, scenario.recorded_variables,
                           step_control=scenario.step_control)
        return "\n".join([*warning_lines(warnings), report])
    except CosimError as exc:
        raise exc if str(scenario.path) in str(exc) else type(exc)(f"{where}: {exc}") from None


def described_columns(scenario: Scenario, fmu_dir: Path | None, columns: tuple[str, ...]) -> tuple[dict, tuple]:
    """The units and the String columns among ``columns``, from the FMUs' modelDescriptions alone (no FMU is
    loaded): for a worker that died before it could say; none if the FMUs cannot be read."""
    try:
        system = build_system(scenario, fmu_dir)
        descriptions = check_parameters(system)
    except CosimError:
        return {}, ()
    return column_units(system, descriptions), text_columns(columns, descriptions, system.text_sources)


def check_connections(scenario: Scenario, descriptions: dict) -> None:
    """A system of the file's own: a connection the FMUs refuse is named at its key, line and column."""
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in descriptions.items()}
    for k, c in enumerate(scenario.own_system.connections):
        ends = [variables.get(ref.instance, {}).get(ref.variable) for ref in (c.source, c.target)]
        if None in ends or (ends[0].causality, ends[1].causality) != ("output", "input"):
            continue                        # unknown names and wrong causality: the execution says which
        problem = connection_problem(c, *ends)
        if problem:
            raise locate(ScenarioError(str(scenario.path), f"system.connections[{k}]", problem), scenario.locations)


def run_details(scenario: Scenario) -> dict:
    """How a co-simulation of ``scenario`` is computed, for run.json."""
    return {"model": "co-simulation", **({"start_time": scenario.start_time} if scenario.start_time else {}),
            "coupling": scenario.coupling,
            "order": list(scenario.order) if scenario.order else None, **_exchange_settings(scenario)}


def _exchange_settings(scenario: Scenario) -> dict:
    """run.json's instance steps and approximation (a system of its own sets them per instance and connection)."""
    if scenario.own_system is not None:
        return {"instance_steps": None, "approximation": {"default": "zoh"}}
    return {"instance_steps": dict(scenario.xy.instance_steps) or None,
            "approximation": dict(scenario.xy.approximation)}
