"""How one run ended and what it recorded: the one result a run gives, wherever it ran.

A co-simulation in this process, a supervised worker, a case process of the
local pool, a Dask worker and a case taken from an earlier run of a study all
give a ``RunResult``; it pickles (the error too: ``errors.CosimError``), so the
same object comes home from any of them.  Its rows (``series``) are in memory,
in a worker's block file, or gone once they were written into the case's
folder (``files``): ``rows`` counts them either way.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from cosim.errors import CosimError
from cosim.master.series import TimeSeries, as_series
from cosim.scenario.settings import Scenario
from cosim.xy import metrics

if TYPE_CHECKING:
    import pandas as pd

    from cosim.master.algorithms.error_control import StepLog

COMPLETE, PARTIAL = "complete", "partial"
#: a case that was stopped before its first step: nothing was computed, it is not in the study's table
NOT_RUN = "not run"


@dataclass
class RunResult:
    scenario: Scenario
    #: ``COMPLETE``, ``PARTIAL`` (diverged, failed, crashed, hung, interrupted mid-run, or failed to set up: see
    #: ``reason``), or ``NOT_RUN`` (a case of a study stopped before its first step)
    status: str
    reason: str | None = None
    wall_time: float = 0.0
    #: why the run is partial, as the error the command reports (its exit code)
    error: CosimError | None = None
    #: eq. 21 of the built-in system (``xy.metrics.eq21``), else None
    metrics: dict | None = None
    #: how the run was computed, written into run.json (model, coupling, stepping, fmi_calls, step_control, ...)
    details: dict = field(default_factory=dict)
    #: an error-controlled run's accepted and rejected steps
    step_log: StepLog | None = None
    #: every column the system can record -> its unit (timeseries.parquet's field metadata)
    units: dict[str, str] = field(default_factory=dict)
    #: the recorded columns of String variables, which a recorder holds as codes (``master.texts``)
    text_columns: tuple[str, ...] = ()
    #: base ticks stepped (0: stopped before the first step, whatever was recorded at the start)
    ticks: int = 0
    #: the recorded rows: in memory, or a worker's block file read a chunk at a time; None once written and let go
    series: TimeSeries | None = None
    #: how many rows were recorded
    rows: int = 0
    #: what the run depended on (``runs.manifest``), written into run.json as "manifest"
    manifest: dict | None = None
    #: the files written into the case's folder
    files: list[Path] = field(default_factory=list)
    #: the case's key in its study (``CaseJob.key``); None for a run of its own
    key: str | None = None
    #: taken from an earlier run of the study (``earlier_run``), not run again
    reused: bool = False

    def __post_init__(self) -> None:
        if self.error is not None:
            self.error.detached()
        if self.series is not None:
            self.series = as_series(self.series)
            self.rows = self.series.rows

    @property
    def results(self) -> pd.DataFrame:
        """Every recorded row as one DataFrame (an empty one when the rows were written and let go)."""
        return as_series(self.series).to_dataframe()

    @property
    def complete(self) -> bool:
        return self.status == COMPLETE

    @property
    def metrics_note(self) -> str | None:
        """Why a run of the built-in system has no eq. 21 (no points at or after metrics.start), else None."""
        if self.metrics is not None or self.series is None:
            return None
        return metrics.no_eq21_reason(self.series, self.scenario.metrics_start)

    def with_rows(self, series: TimeSeries | pd.DataFrame | None) -> RunResult:
        """The result with its recorded rows, and eq. 21 computed from them."""
        self.series = as_series(series)
        self.rows = self.series.rows
        self.metrics = metrics.eq21_or_none(self.series, self.scenario.metrics_start)
        return self

    def without_rows(self) -> RunResult:
        """The result as it travels once its rows are in its files: the row count kept, the rows let go."""
        self.series = None
        return self
