"""Run a scenario, as a co-simulation of FMUs or as the monolithic model, and write its results.

Files in the output folder: ``timeseries.csv`` (every recorded signal at every
communication point), ``metrics.json`` (eq. 21), ``contour.png`` and
``axes.png`` (as Fig. 1), ``run.json`` (settings, wall time and status), and
for an error-controlled run ``steps.csv`` (every accepted and rejected step).
Both kinds of run write the same files with the same columns, so they can be
compared point by point.  A run that diverges, fails or is interrupted keeps
what it computed: the files are written with ``"status": "partial"`` and the
reason.
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import pandas as pd

from cosim.errors import CosimError, RunInterrupted
from cosim.master.algorithms import events
from cosim.master.algorithms.fixed_step import make_algorithm
from cosim.master.algorithms.step_control import StepLog, check_rollback, run_error_controlled
from cosim.master.execution import Execution
from cosim.master.observers import RecordingObserver
from cosim.master.parameters import check_parameters
from cosim.results import write_csv, write_json
from cosim.scenario.settings import Scenario
from cosim.xy import metrics, monolithic, plots
from cosim.xy.names import FIGURE_COLUMNS
from cosim.xy.system import build_system


@dataclass
class RunResult:
    scenario: Scenario
    results: pd.DataFrame
    metrics: dict | None
    status: str                 # "complete" or "partial"
    reason: str | None
    wall_time: float
    error: CosimError | None = None
    #: how the run was computed, written into run.json
    details: dict = field(default_factory=dict)
    #: error-controlled runs: every accepted and rejected step (time, step, error, accepted)
    step_log: pd.DataFrame | None = None
    #: what the run depended on (``cosim.studies.manifest``), written into run.json as "manifest"
    manifest: dict | None = None

    @property
    def metrics_note(self) -> str | None:
        """Why a run of the built-in system has no eq. 21 (no points at or after metrics.start), else None."""
        return None if self.metrics is not None else metrics.no_eq21_reason(self.results, self.scenario.metrics_start)


@contextlib.contextmanager
def _stop_on_interrupt(request_stop: Callable[[str], None]) -> Iterator[None]:
    """Turn SIGINT into a stop request that the run checks at a safe point.

    A KeyboardInterrupt raised inside a Python FMU's code would escape into
    pythonfmu's C layer and become fmi2Fatal; between steps it is harmless.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: request_stop("interrupted by the user"))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _eq21(scenario: Scenario, frame: pd.DataFrame) -> dict | None:
    return metrics.eq21_or_none(frame, scenario.metrics_start)


class _Refused(Exception):
    """A mode refused after the FMUs were opened but before any step: reported like a set-up error."""

    def __init__(self, error: CosimError) -> None:
        self.error = error


def simulate(scenario: Scenario, fmu_dir: Path | None = None) -> RunResult:
    """Co-simulate; never raises for a failed run: the result says partial and why."""
    system = build_system(scenario, fmu_dir)
    try:
        check_parameters(system)
    except CosimError as exc:
        raise type(exc)(f"{scenario.path}: {exc}") from None
    control = scenario.step_control
    split = None if control else events.schedule(scenario.duration, scenario.step,
                                                 events.breakpoints(system, scenario.duration))
    multi_rate = any(spec.step is not None for spec in system.instances)
    if split is not None and split.points is not None and multi_rate:
        raise CosimError(f"{scenario.path}: sources jump between communication points (at "
                         f"{', '.join(f'{t:g}' for t in list(split.exact.values())[:3])} s); with instances on "
                         f"their own steps the jumps must lie on the base step's grid")
    base_step = control.tick if control else (split.tick if split is not None else scenario.step)
    recorder = RecordingObserver(initial_rows=int(scenario.duration / scenario.step) + 2)
    record = scenario.recorded_variables
    step_log = StepLog()
    started = time.perf_counter()
    status, reason, error = "complete", None, None
    try:
        with Execution(system, base_step, make_algorithm(scenario.coupling, scenario.order),
                       stop_time=scenario.duration, observers=[recorder], record=record,
                       divergence_limit=scenario.divergence_limit,
                       exact_times=split.exact if split is not None else None) as execution, \
                _stop_on_interrupt(execution.request_stop):
            if control:
                try:
                    check_rollback(execution)
                except CosimError as exc:       # a refusal before any step: a set-up error, nothing written
                    raise _Refused(exc) from None
                run_error_controlled(execution, control, scenario.duration, step_log,
                                     lambda: execution.stop_requested)
            elif split is not None and split.points is not None:
                execution.run_points(split.points)
            else:
                execution.run_until(scenario.duration)
    except _Refused as refused:
        raise type(refused.error)(f"{scenario.path}: {refused.error}") from None
    except CosimError as exc:
        status, reason, error = "partial", str(exc), exc
    frame = recorder.to_dataframe()
    if frame.empty and error is not None:         # nothing was computed: a set-up error, reported as such
        if str(scenario.path) in str(error):
            raise error
        raise type(error)(f"{scenario.path}: {error}") from None
    wall = time.perf_counter() - started
    details = {"model": "co-simulation", "coupling": scenario.coupling,
               "order": list(scenario.order) if scenario.order else None,
               **_exchange_settings(scenario)}
    if control:
        details["step_control"] = {**dataclasses.asdict(control), "accepted_steps": step_log.accepted,
                                   "rejected_steps": step_log.rejected}
    return RunResult(scenario, frame, _eq21(scenario, frame), status, reason, wall, error, details,
                     step_log.to_dataframe() if control else None)


def _exchange_settings(scenario: Scenario) -> dict:
    """run.json's instance steps and approximation (a system of its own sets them per instance and connection)."""
    if scenario.own_system is not None:
        return {"instance_steps": None, "approximation": {"default": "zoh"}}
    return {"instance_steps": dict(scenario.xy.instance_steps) or None,
            "approximation": dict(scenario.xy.approximation)}


def simulate_or_stop(scenario: Scenario, fmu_dir: Path | None) -> RunResult:
    """A co-simulation run; an interruption by the user stops the whole study instead of counting as a failure."""
    result = simulate(scenario, fmu_dir)
    if isinstance(result.error, RunInterrupted):
        raise result.error
    return result


def simulate_monolithic(scenario: Scenario, settings: monolithic.SolverSettings = monolithic.SolverSettings(),
                        times: np.ndarray | None = None) -> RunResult:
    """The monolithic reference at the scenario's communication points (or at ``times``).

    Never raises for a failed or interrupted solve: the result says partial and why.
    """
    model = monolithic.ClosedLoopModel.from_system(build_system(scenario))
    record = tuple(scenario.record)
    for name in record:
        model.signal(name)          # refuses a name the model cannot compute, before solving
    stop: list[str] = []
    started = time.perf_counter()
    with _stop_on_interrupt(stop.append):
        grid = events.communication_times(model.system, scenario.duration, scenario.step) if times is None else times
        solution = monolithic.solve(model, grid, settings, should_stop=lambda: bool(stop))
    frame = monolithic.to_dataframe(model, solution, record)
    wall = time.perf_counter() - started
    status, reason, error = "complete", None, None
    if not solution.complete:
        status, reason = "partial", solution.reason
        error = RunInterrupted(reason) if stop else monolithic.MonolithicError(reason)
    details = {"model": "monolithic", "solver": {"method": settings.method, "rtol": settings.rtol,
                                                 "atol": settings.atol,
                                                 "max_step": None if math.isinf(settings.max_step) else settings.max_step},
               "rhs_evaluations": solution.rhs_evaluations, "friction_events": len(solution.events)}
    return RunResult(scenario, frame, _eq21(scenario, frame), status, reason, wall, error, details)


def write_results(result: RunResult, out_dir: Path) -> list[Path]:
    s = result.scenario
    out_dir = Path(out_dir)
    written = [write_csv(out_dir / "timeseries.csv", result.results)]
    if result.step_log is not None:
        written.append(write_csv(out_dir / "steps.csv", result.step_log))
    status = {"status": result.status, "reason": result.reason}
    if result.metrics is not None or result.metrics_note:
        note = {"note": result.metrics_note} if result.metrics_note else {}
        written.append(write_json(out_dir / "metrics.json", {**status, "eq21": result.metrics, **note,
                                                              "paper": metrics.PAPER}))
    if len(result.results) > 1 and set(FIGURE_COLUMNS) <= set(result.results.columns):
        written.append(plots.contour_plot(result.results, out_dir / "contour.png", s.name))
        written.append(plots.axes_plot(result.results, out_dir / "axes.png", s.name))
    written.append(write_json(out_dir / "run.json", {
        **status, "scenario": str(s.path), "name": s.name, "duration": s.duration, "step": s.step,
        **result.details, "steps_recorded": len(result.results), "wall_time_s": round(result.wall_time, 3),
        **({"manifest": result.manifest} if result.manifest else {})}))
    return written
