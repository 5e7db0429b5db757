"""The monolithic reference as a run: the same closed loop as one ODE (``xy.monolithic``), the same result and files.

Its rows are at the scenario's communication points (breakpoints included,
as a co-simulation's), or at the times a study asks for (``cosim compare``'s
union of every step's grid), with the same columns and units, so the two are
compared point by point.
"""
from __future__ import annotations

import contextlib
import math
import time
from typing import TYPE_CHECKING

import numpy as np

from cosim.errors import RunInterrupted
from cosim.master.algorithms import events
from cosim.master.observers import RecordingObserver, thinned
from cosim.runs.run_result import COMPLETE, PARTIAL, RunResult
from cosim.runs.stop_requests import NotedStops, StopRequests, stop_on_interrupt
from cosim.scenario.settings import Scenario
from cosim.xy import monolithic
from cosim.xy.xy_system import build_system

if TYPE_CHECKING:
    import pandas as pd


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
    with stop_on_interrupt(stop) if stops is None else contextlib.nullcontext():
        grid = events.communication_times(model.system, scenario.duration, scenario.step) if times is None else times
        solution = monolithic.solve(model, grid, settings, should_stop=lambda: (
            stop.reason if stops is None else stops.received) is not None)
    frame = monolithic.to_dataframe(model, solution, record)
    if scenario.output_interval is not None and times is None:
        frame = _thinned_frame(scenario, frame)
    wall = time.perf_counter() - started
    status, reason, error = COMPLETE, None, None
    if not solution.complete:
        status, reason = PARTIAL, solution.reason
        if stops is not None and stops.received is not None:
            reason = f"{stops.reason}, {reason}"
            error = RunInterrupted(reason, stops.exit_code)
        else:
            error = RunInterrupted(reason) if stop.reason is not None else monolithic.MonolithicError(reason)
    details = {"model": "monolithic", "solver": {"method": settings.method, "rtol": settings.rtol,
                                                 "atol": settings.atol,
                                                 "max_step": None if math.isinf(settings.max_step) else settings.max_step},
               "rhs_evaluations": solution.rhs_evaluations, "friction_events": len(solution.events)}
    result = RunResult(scenario, status, reason, wall, error, details=details,
                       units=model.column_units(list(frame.columns[1:])))
    return result.with_rows(frame)


def _thinned_frame(scenario: Scenario, frame: pd.DataFrame) -> pd.DataFrame:
    """The monolithic run's rows that a co-simulation with the same ``output_interval`` records."""
    kept = RecordingObserver(len(frame))
    recorder = thinned(kept, scenario.output_interval)
    recorder.start(frame.columns[1:])
    for row in frame.itertuples(index=False):
        recorder.observe(row[0], np.asarray(row[1:]))
    return kept.to_dataframe()
