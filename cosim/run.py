"""Run a scenario as a co-simulation of FMUs and write its results.

Files in the output folder: ``timeseries.csv`` (every recorded signal at every
communication point), ``metrics.json`` (eq. 21), ``contour.png`` and
``axes.png`` (as Fig. 1), and ``run.json`` (settings, wall time and status).
A run that diverges, fails or is interrupted keeps what it computed: the
files are written with ``"status": "partial"`` and the reason.
"""
from __future__ import annotations

import contextlib
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from . import metrics, plots
from .algorithms import make_algorithm
from .errors import CosimError
from .execution import Execution
from .observers import RecordingObserver
from .results import write_csv, write_json
from .scenario import Scenario
from .system import VariableRef
from .xy_system import build_system


@dataclass
class RunResult:
    scenario: Scenario
    results: pd.DataFrame
    metrics: dict | None
    status: str                 # "complete" or "partial"
    reason: str | None
    wall_time: float
    error: CosimError | None = None


@contextlib.contextmanager
def _interrupt_between_steps(execution: Execution):
    """Turn SIGINT into a stop request checked between steps.

    A KeyboardInterrupt raised inside a Python FMU's code would escape into
    pythonfmu's C layer and become fmi2Fatal; between steps it is harmless.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: execution.request_stop("interrupted by the user"))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def simulate(scenario: Scenario, fmu_dir: Path | None = None) -> RunResult:
    """Co-simulate; never raises for a failed run: the result says partial and why."""
    system = build_system(scenario, fmu_dir)
    recorder = RecordingObserver(initial_rows=int(scenario.duration / scenario.step) + 2)
    record = tuple(VariableRef(*name.split(".", 1)) for name in scenario.record)
    started = time.perf_counter()
    status, reason, error = "complete", None, None
    try:
        with Execution(system, scenario.step, make_algorithm(scenario.coupling, scenario.order),
                       stop_time=scenario.duration, observers=[recorder], record=record,
                       divergence_limit=scenario.divergence_limit) as execution, \
                _interrupt_between_steps(execution):
            execution.run_until(scenario.duration)
    except CosimError as exc:
        status, reason, error = "partial", str(exc), exc
    frame = recorder.to_dataframe()
    if frame.empty and error is not None:
        raise error  # nothing was computed: a set-up error, reported as such
    wall = time.perf_counter() - started
    try:
        values = metrics.eq21(frame, scenario.metrics_start)
    except ValueError:
        values = None
    return RunResult(scenario, frame, values, status, reason, wall, error)


def write_results(result: RunResult, out_dir: Path) -> list[Path]:
    s = result.scenario
    out_dir = Path(out_dir)
    written = [write_csv(out_dir / "timeseries.csv", result.results)]
    status = {"status": result.status, "reason": result.reason}
    if result.metrics is not None:
        written.append(write_json(out_dir / "metrics.json", {**status, "eq21": result.metrics,
                                                              "paper": metrics.PAPER}))
    if len(result.results) > 1:
        written.append(plots.contour_plot(result.results, out_dir / "contour.png", s.name))
        written.append(plots.axes_plot(result.results, out_dir / "axes.png", s.name))
    written.append(write_json(out_dir / "run.json", {
        **status, "scenario": str(s.path), "name": s.name, "duration": s.duration, "step": s.step,
        "coupling": s.coupling, "order": list(s.order) if s.order else None,
        "steps_recorded": len(result.results), "wall_time_s": round(result.wall_time, 3)}))
    return written
