"""Run a scenario, as a co-simulation of FMUs or as the monolithic model, and write its results.

Files in the output folder: ``timeseries.csv`` and ``timeseries.parquet``
(every recorded signal at every communication point; the Parquet file has each
column's unit in its field metadata), ``metrics.json`` (eq. 21), ``contour.png``
and ``axes.png`` (as Fig. 1; not with ``--no-figures``), ``run.json`` (settings, wall time, status and the
run manifest), for an error-controlled run ``steps.csv`` (every accepted and
rejected step), and for a supervised run whose FMUs said something ``fmu.log``.
Both kinds of run write the same files with the same columns, so they can be
compared point by point.  A run that diverges, fails or is interrupted keeps
what it computed: the files are written with ``"status": "partial"`` and the
reason.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Protocol

import numpy as np

from cosim.atomic_files import write_csv, write_csv_chunks, write_json, write_parquet_chunks
from cosim.errors import CosimError, RunInterrupted, ScenarioError
from cosim.master.algorithms import events
from cosim.master.algorithms.error_control import StepLog, check_rollback, run_error_controlled
from cosim.master.algorithms.fixed_step import make_algorithm
from cosim.master.capabilities import breakpoint_note, check_once_per_process, fixed_step_instances
from cosim.master.connections import connection_problem
from cosim.master.declared_units import column_units
from cosim.master.execution import Execution
from cosim.master.fmi.fmu_loader import FmuLoader
from cosim.master.instances import InstanceTerminated
from cosim.master.observers import OutputInterval, Recorder, RecordingObserver
from cosim.master.parameters import check_parameters
from cosim.master.series import TimeSeries, as_series, every_kth
from cosim.master.texts import TextTable, text_columns, with_texts
from cosim.runs.in_child import in_child
from cosim.scenario.settings import Scenario
from cosim.scenario.yaml_source import locate
from cosim.xy import metrics, monolithic, plots
from cosim.xy.names import FIGURE_COLUMNS
from cosim.xy.xy_system import build_system

if TYPE_CHECKING:                  # the steps need no pandas: a run's frames are made after them
    import pandas as pd


@dataclass
class RunResult:
    """A run's outcome and its recorded rows: ``series`` (a DataFrame in-process, a worker's block file from a
    supervised run, read a chunk at a time); ``results`` is every row as one DataFrame."""

    scenario: Scenario
    series: TimeSeries
    metrics: dict | None
    status: str                 # "complete" or "partial"
    reason: str | None
    wall_time: float
    error: CosimError | None = None
    #: how the run was computed, written into run.json
    details: dict = field(default_factory=dict)
    #: error-controlled runs: every accepted and rejected step (time, step, error, accepted)
    step_log: pd.DataFrame | None = None
    #: what the run depended on (``cosim.runs.manifest``), written into run.json as "manifest"
    manifest: dict | None = None
    #: column -> unit, from the FMUs' modelDescriptions (``cosim.master.declared_units``): timeseries.parquet's metadata
    units: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.series = as_series(self.series)

    @property
    def results(self) -> pd.DataFrame:
        return self.series.to_dataframe()

    @property
    def metrics_note(self) -> str | None:
        """Why a run of the built-in system has no eq. 21 (no points at or after metrics.start), else None."""
        return None if self.metrics is not None else metrics.no_eq21_reason(self.series, self.scenario.metrics_start)


class NotedStops(Protocol):
    """The signals a command has noted (``processes.stop_signals.StopSignals`` is one)."""

    #: the first signal noted, or None
    received: int | None

    @property
    def reason(self) -> str: ...

    @property
    def exit_code(self) -> int: ...


class StopRequests:
    """Requests to stop a run at its next step boundary, from a signal handler, before or during the run.

    A request made before the execution exists is passed on as soon as it does.
    """

    def __init__(self) -> None:
        self.reason: str | None = None
        self._execution: Execution | None = None

    def request(self, reason: str) -> None:
        self.reason = self.reason or reason
        if self._execution is not None:
            self._execution.request_stop(self.reason)

    def attach(self, execution: Execution | None) -> None:
        self._execution = execution
        if execution is not None and self.reason is not None:
            execution.request_stop(self.reason)


@contextlib.contextmanager
def _stop_on_interrupt(stop: StopRequests) -> Iterator[None]:
    """Turn SIGINT into a stop request that the run checks at a safe point.

    A KeyboardInterrupt raised inside a Python FMU's code would escape into
    pythonfmu's C layer and become fmi2Fatal; between steps it is harmless.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: stop.request("interrupted by the user"))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _eq21(scenario: Scenario, series: TimeSeries | pd.DataFrame) -> dict | None:
    return metrics.eq21_or_none(series, scenario.metrics_start)


class _Refused(Exception):
    """A mode refused after the FMUs were opened but before any step: reported like a set-up error."""

    def __init__(self, error: CosimError) -> None:
        self.error = error


@dataclass
class Outcome:
    """How a co-simulation ended, apart from its recorded rows (which the recorder holds)."""

    status: str                 # "complete" or "partial"
    reason: str | None
    error: CosimError | None
    wall_time: float
    details: dict
    #: an error-controlled run's steps, as rows: the supervised worker pickles them without pandas (``result_of``
    #: makes the frame)
    step_log: StepLog | None
    #: per instance: FMI calls, their total and slowest wall time, and when the slowest was
    fmi_calls: dict
    #: base ticks stepped (0: stopped before the first step, whatever ``output_interval`` recorded)
    ticks: int = 0
    #: every column the system can record -> its unit (``cosim.master.declared_units.column_units``)
    units: dict[str, str] = field(default_factory=dict)
    #: the recorded columns of String variables, which the recorder holds as codes (``cosim.master.texts``)
    text_columns: tuple[str, ...] = ()


def expected_rows(scenario: Scenario) -> int:
    """The recorded points of a fixed-step run (an error-controlled run's recorder grows past it)."""
    return int(scenario.duration / (scenario.output_interval or scenario.step)) + 2


def _thinned(scenario: Scenario, recorder: Recorder) -> Recorder:
    return recorder if scenario.output_interval is None else OutputInterval(recorder, scenario.output_interval)


def simulate(scenario: Scenario, fmu_dir: Path | None = None) -> RunResult:
    """Co-simulate in this process; never raises for a failed run: the result says partial and why.

    SIGINT stops the run at the next step boundary (partial results).
    """
    recorder = RecordingObserver(initial_rows=expected_rows(scenario))
    stop = StopRequests()
    texts = TextTable()
    with _stop_on_interrupt(stop):
        outcome = cosimulate(scenario, fmu_dir, recorder, FmuLoader(max_unpacked_bytes=scenario.limits.fmu_unpacked_bytes),
                             stop, texts)
    return result_of(scenario, outcome, recorder.to_dataframe(), texts.texts)


def result_of(scenario: Scenario, outcome: Outcome, series: TimeSeries | pd.DataFrame | None,
              texts: list[str] | tuple[str, ...] = ()) -> RunResult:
    """The run's result; ``texts``: the run's String values in code order, which decode its String columns."""
    series = with_texts(as_series(series), outcome.text_columns, texts)
    details = {**outcome.details, "fmi_calls": outcome.fmi_calls}
    step_log = None if outcome.step_log is None else outcome.step_log.to_dataframe()
    return RunResult(scenario, series, _eq21(scenario, series), outcome.status, outcome.reason, outcome.wall_time,
                     outcome.error, details, step_log, units=outcome.units)


def cosimulate(scenario: Scenario, fmu_dir: Path | None, recorder: Recorder, loader: FmuLoader,
               stop: StopRequests, texts: TextTable | None = None) -> Outcome:
    """Run the co-simulation, recording into ``recorder`` (a String as its code in ``texts``); set-up errors
    raise, a failed run is an outcome."""
    system = build_system(scenario, fmu_dir)
    try:
        descriptions = check_parameters(system)           # each instance's modelDescription, read once
        check_once_per_process(system, descriptions)
    except CosimError as exc:
        raise type(exc)(f"{scenario.path}: {exc}") from None
    if scenario.own_system is not None:
        check_connections(scenario, descriptions)
    control = scenario.step_control
    split = None if control else events.schedule(scenario.duration, scenario.step,
                                                 events.breakpoints(system, scenario.duration))
    fixed = fixed_step_instances(descriptions)
    if split is not None and split.splits and fixed:
        split = None                         # no split step for an FMU that cannot vary its step
    multi_rate = any(spec.step is not None for spec in system.instances)
    if split is not None and split.splits and multi_rate:
        raise CosimError(f"{scenario.path}: sources jump between communication points (at "
                         f"{', '.join(f'{t:g}' for t in list(split.exact.values())[:3])} s); with instances on "
                         f"their own steps the jumps must lie on the base step's grid")
    base_step = control.tick if control else (split.tick if split is not None else scenario.step)
    record = scenario.recorded_variables
    step_log = StepLog()
    started = time.perf_counter()
    status, reason, error, ended = "complete", None, None, None
    recorder = _thinned(scenario, recorder)
    execution = Execution(system, base_step, make_algorithm(scenario.coupling, scenario.order),
                          stop_time=scenario.duration, observers=[recorder], record=record,
                          divergence_limit=scenario.divergence_limit,
                          exact_times=split.exact if split is not None else None, instance_factory=loader,
                          texts=texts)
    try:
        stop.attach(execution)
        with execution:
            if control:
                try:
                    check_rollback(execution)
                except CosimError as exc:       # a refusal before any step: a set-up error, nothing written
                    raise _Refused(exc) from None
                run_error_controlled(execution, control, scenario.duration, step_log,
                                     lambda: execution.stop_requested)
            elif split is not None and split.splits:
                execution.run_points(split.points())
            else:
                execution.run_until(scenario.duration)
    except _Refused as refused:
        raise type(refused.error)(f"{scenario.path}: {refused.error}") from None
    except CosimError as exc:
        status, reason, error = "partial", str(exc), exc
    except InstanceTerminated as exc:      # the FMU ended the run (fmi2Terminated): a complete run, ended early
        ended, reason = exc, str(exc)
    finally:
        stop.attach(None)
    if recorder.rows == 0 and error is not None:    # nothing was computed: a set-up error
        if str(scenario.path) in str(error):
            raise error
        raise type(error)(f"{scenario.path}: {error}") from None
    wall = time.perf_counter() - started
    details = {**run_details(scenario), "stepping": execution.stepping}
    if fixed and not control:
        details["breakpoints"] = breakpoint_note(fixed)
    if ended is not None:
        details["ended_by"] = {"instance": ended.instance, "time": ended.time}
    if control:
        details["step_control"] = {**dataclasses.asdict(control), "accepted_steps": step_log.accepted,
                                   "rejected_steps": step_log.rejected}
    calls = {name: instance.statistics.as_dict() for name, instance in loader.instances.items()}
    return Outcome(status, reason, error, wall, details, step_log if control else None, calls,
                   execution.tick, column_units(system, descriptions), execution.text_columns)


def described_columns(scenario: Scenario, fmu_dir: Path | None, columns: tuple[str, ...]) -> tuple[dict, tuple]:
    """The units and the String columns among ``columns``, from the FMUs' modelDescriptions alone (no FMU is
    loaded): for a worker that died before it could say; none if the FMUs cannot be read."""
    try:
        system = build_system(scenario, fmu_dir)
        descriptions = check_parameters(system)
    except CosimError:
        return {}, ()
    return column_units(system, descriptions), text_columns(columns, descriptions)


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
    return {"model": "co-simulation", "coupling": scenario.coupling,
            "order": list(scenario.order) if scenario.order else None, **_exchange_settings(scenario)}


def _exchange_settings(scenario: Scenario) -> dict:
    """run.json's instance steps and approximation (a system of its own sets them per instance and connection)."""
    if scenario.own_system is not None:
        return {"instance_steps": None, "approximation": {"default": "zoh"}}
    return {"instance_steps": dict(scenario.xy.instance_steps) or None,
            "approximation": dict(scenario.xy.approximation)}


def simulate_monolithic(scenario: Scenario, settings: monolithic.SolverSettings = monolithic.SolverSettings(),
                        times: np.ndarray | None = None, stops: NotedStops | None = None) -> RunResult:
    """The monolithic reference at the scenario's communication points (or at ``times``).

    Never raises for a failed or interrupted solve: the result says partial and why.  SIGINT stops
    it, unless ``stops`` is given: then the signals that it notes do (and give the exit code).
    """
    model = monolithic.ClosedLoopModel.from_system(build_system(scenario))
    record = tuple(scenario.record)
    for name in record:
        model.signal(name)          # refuses a name the model cannot compute, before solving
    stop = StopRequests()
    started = time.perf_counter()
    with _stop_on_interrupt(stop) if stops is None else contextlib.nullcontext():
        grid = events.communication_times(model.system, scenario.duration, scenario.step) if times is None else times
        solution = monolithic.solve(model, grid, settings, should_stop=lambda: (
            stop.reason if stops is None else stops.received) is not None)
    frame = monolithic.to_dataframe(model, solution, record)
    if scenario.output_interval is not None and times is None:
        frame = _thinned_frame(scenario, frame)
    wall = time.perf_counter() - started
    status, reason, error = "complete", None, None
    if not solution.complete:
        status, reason = "partial", solution.reason
        if stops is not None and stops.received is not None:
            reason = f"{stops.reason}, {reason}"
            error = RunInterrupted(reason, stops.exit_code)
        else:
            error = RunInterrupted(reason) if stop.reason is not None else monolithic.MonolithicError(reason)
    details = {"model": "monolithic", "solver": {"method": settings.method, "rtol": settings.rtol,
                                                 "atol": settings.atol,
                                                 "max_step": None if math.isinf(settings.max_step) else settings.max_step},
               "rhs_evaluations": solution.rhs_evaluations, "friction_events": len(solution.events)}
    return RunResult(scenario, frame, _eq21(scenario, frame), status, reason, wall, error, details,
                     units=model.column_units(list(frame.columns[1:])))


def _thinned_frame(scenario: Scenario, frame: pd.DataFrame) -> pd.DataFrame:
    """The monolithic run's rows that a co-simulation with the same ``output_interval`` records."""
    kept = RecordingObserver(len(frame))
    thinned = _thinned(scenario, kept)
    thinned.start(frame.columns[1:])
    for row in frame.itertuples(index=False):
        thinned.observe(row[0], np.asarray(row[1:]))
    return kept.to_dataframe()


#: a figure draws at most this many points (every k-th of a longer run; the time series files hold all)
PLOT_POINTS = 50_001


def write_results(result: RunResult, out_dir: Path, figures_in_child: bool = False, figures: bool = True
                  ) -> list[Path]:
    """The run's files; the time series is read a chunk at a time, so memory does not grow with the run.

    ``figures``: draw ``contour.png`` and ``axes.png`` (where the system has the built-in figures' columns);
    without, the same other files.

    ``figures_in_child``: draw the axes figure in a forked child while this process writes the time series and
    draws the contour figure (``in_child.py``; ``cosim run``), the same files; a child that fails leaves its
    figure to this process.  The axes figure takes about what the files and the contour take together (0.38 s of
    CPU against 0.23 and 0.18 for 50,001 rows, measured with ``tight_layout``, which both figures have shed since:
    0.69x), so on two cores the writing lasts the longer of the two halves."""
    s, series = result.scenario, result.series
    out_dir = Path(out_dir)

    def chunks():
        import pandas as pd

        return series.chunks() if series.rows else iter([pd.DataFrame(columns=list(series.columns))])

    @functools.cache
    def plotted() -> pd.DataFrame:
        """The rows the figures draw, read once in each process that draws."""
        return every_kth(series, PLOT_POINTS)

    def contour() -> Path:
        return plots.contour_plot(plotted(), out_dir / "contour.png", s.name)

    def axes() -> Path:
        return plots.axes_plot(plotted(), out_dir / "axes.png", s.name)

    drawn = figures and series.rows > 1 and set(FIGURE_COLUMNS) <= set(series.columns)
    drawing = in_child(axes) if drawn and figures_in_child else None
    pngs: list[Path] = []
    try:
        written = [write_csv_chunks(out_dir / "timeseries.csv", chunks()),
                   write_parquet_chunks(out_dir / "timeseries.parquet", chunks(), result.units)]
        if result.step_log is not None:
            written.append(write_csv(out_dir / "steps.csv", result.step_log))
        status = {"status": result.status, "reason": result.reason}
        if result.metrics is not None or result.metrics_note:
            note = {"note": result.metrics_note} if result.metrics_note else {}
            written.append(write_json(out_dir / "metrics.json", {**status, "eq21": result.metrics, **note,
                                                                  "paper": metrics.PAPER}))
        if drawn:
            pngs.append(contour())
    finally:
        done = drawing is not None and drawing()        # the child is waited for, whatever happened here
    if drawn:
        pngs.append(out_dir / "axes.png" if done else axes())
    written += pngs
    written.append(write_json(out_dir / "run.json", {
        **status, "scenario": str(s.path), "name": s.name, "duration": s.duration, "step": s.step,
        **result.details, "steps_recorded": series.rows, "wall_time_s": round(result.wall_time, 3),
        **({"manifest": result.manifest} if result.manifest else {})}))
    return written
