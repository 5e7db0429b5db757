"""One case of a study as a job: plain data in, plain data out, so any process (or machine) can run it.

A ``CaseJob`` holds everything a run needs *by value*: the case's resolved
``Scenario`` (with the scenario file's text in ``scenario.source``), the run
options as ``run_options`` records them, and each FMU's identity (path and
SHA-256).  It holds no open file, lock, pipe or heartbeat, so it pickles: the
local pool sends it to a fresh process, a Dask backend to another machine,
where ``relocated`` points it at the FMUs found there by their SHA-256.

``run_case`` runs one job in the calling process (which must be single-threaded:
the supervised run forks its worker from it) and gives a ``CaseOutcome``: the
case's status, reason, eq. 21 and wall time, and its rows unless it wrote them
into its own folder.  ``case_key`` is what a resumed study matches earlier
cases by; every case's ``run.json`` manifest records it.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from cosim.errors import CosimError, ResultsNotWritten, RunInterrupted
from cosim.master.system_spec import SystemSpec
from cosim.processes.stop_signals import StopSignals
from cosim.processes.supervised_worker import portable, rebuilt
from cosim.processes.supervisor import BLOCK_NAME, run_supervised
from cosim.runs.cosimulation import RunResult, simulate_monolithic, write_results
from cosim.runs.manifest import build_manifest, resolved, software, utc_now
from cosim.scenario.settings import Scenario

if TYPE_CHECKING:
    import pandas as pd

#: a case that was stopped before its first step: nothing was computed, it is not in the study's table
NOT_RUN = "not run"
#: the run options that change no result (they only change what is logged): left out of ``case_key``
UNKEYED_OPTIONS = ("fmi_log", "step_timeout", "overwrite")
#: the run options that change which files a case writes, not its results: keyed only when given (such a case's
#: folder lacks files), so that a case run before the option existed keeps its key
KEYED_WHEN_GIVEN = ("no_figures",)
#: what reading a run's rows and writing its files import (0.5 s), which its steps do not need: a process that
#: forks many cases (the forkserver, a Dask worker's case server) imports them once, not each case after its steps
WRITING_IMPORTS = ("pandas", "pyarrow.parquet")
#: what a co-simulated case's supervised worker imports to load its FMUs (0.06 s)
STEPPING_IMPORTS = ("fmpy", "fmpy.fmi2", "fmpy.fmi1", "fmpy.logging")
#: what a case imports when it draws its figures (0.35 s), or when it solves the monolithic model (0.5 s)
DRAWING_IMPORTS = ("matplotlib.pyplot",)
SOLVING_IMPORTS = ("scipy.integrate",)


@dataclass(frozen=True)
class CaseJob:
    """One independent case of a study, by value (picklable, no open handle)."""

    #: unique within the study (a sweep case's name, ``"jacobi 0.0002"`` in compare): outcomes are matched by it
    key: str
    #: the case as it runs: sweep values and command-line overrides applied; ``source`` is the file's text
    scenario: Scenario
    #: ``manifest.run_options`` of the command (``monolithic``, ``method``/``rtol``/``atol``, ``step_timeout``,
    #: ``fmi_log``, ``fmu_dir`` absolute, ...), recorded in the case's manifest as they are
    options: dict[str, Any]
    #: ``manifest.fmu_identity`` of each FMU the case loads (instance, absolute path, sha256, guid, ...); none for a
    #: monolithic case
    fmus: tuple[dict[str, Any], ...] = ()
    #: write the case's files (timeseries, metrics.json, run.json, plots) into this folder, which exists; None: write
    #: nothing and give the rows back in the outcome (compare and report compute with them)
    out_dir: Path | None = None
    #: a monolithic case only: solve at these times (compare's union of every step's grid); None: its own grid
    times: np.ndarray | None = field(default=None, compare=False)
    #: where this process reads the built-in system's FMUs instead of ``options["fmu_dir"]`` (set by ``relocated``:
    #: a Dask worker's copies, gone after the case), so the manifest keeps the ``fmu_dir`` that a rerun can use
    fmu_folder: Path | None = None

    @property
    def fmu_dir(self) -> Path | None:
        if self.fmu_folder is not None:
            return self.fmu_folder
        return Path(self.options["fmu_dir"]) if self.options.get("fmu_dir") else None

    def relocated(self, folder: Path) -> "CaseJob":
        """The job with every FMU read from ``folder``, which holds each under its original file name (a Dask
        worker's copies, found by their SHA-256); the identities, hashes included, stay as they were."""
        names = [Path(path).name for path in {f["path"] for f in self.fmus}]     # an FMU of two instances: once
        if len(set(names)) < len(names):
            raise CosimError(f"{self.scenario.path}: two FMUs of case {self.key} share a file name "
                             f"({', '.join(names)}); they cannot be shipped into one folder")
        scenario = self.scenario
        if isinstance(scenario.setup, SystemSpec):
            instances = [dataclasses.replace(i, fmu=Path(folder) / Path(i.fmu).name) for i in scenario.setup.instances]
            scenario = dataclasses.replace(scenario, setup=dataclasses.replace(scenario.setup, instances=instances))
        return dataclasses.replace(self, scenario=scenario, fmu_folder=Path(folder))


@dataclass
class CaseOutcome:
    """How one job ended, as plain data (the error as ``worker.portable`` makes it)."""

    key: str
    #: "complete", "partial" (diverged, failed, crashed, hung, interrupted mid-run, or failed to set up: see
    #: ``reason``), or ``NOT_RUN`` (stopped before its first step)
    status: str
    reason: str | None
    wall_time: float
    metrics: dict | None = None
    #: run.json's details (model, coupling, fmi_calls, step_control, ...)
    details: dict = field(default_factory=dict)
    #: rows recorded
    rows: int = 0
    #: every recorded row, when the job had no ``out_dir``
    series: pd.DataFrame | None = None
    #: the files written into ``out_dir``
    files: list[Path] = field(default_factory=list)
    #: ``worker.portable`` of the error: ``ResultsNotWritten`` (a full disk) stops the study; ``RunInterrupted``
    #: names the signal; ``SimulationDiverged`` keeps its facts
    error: tuple[str, str, int, dict] | None = None
    #: taken from an earlier run of the study (``resume``), not run again
    reused: bool = False
    #: column -> unit (timeseries.parquet's field metadata)
    units: dict[str, str] = field(default_factory=dict)
    #: an error-controlled run's accepted and rejected steps
    step_log: pd.DataFrame | None = None

    def result(self, job: CaseJob) -> RunResult:
        """The outcome as the ``RunResult`` the studies compute with (the error rebuilt with its exit code)."""
        return RunResult(job.scenario, self.series, self.metrics, self.status, self.reason, self.wall_time,
                         rebuilt(self.error), self.details, self.step_log, units=self.units)


def draws(job: CaseJob) -> bool:
    """Whether the case draws its figures: it writes its files, and not with ``--no-figures``."""
    return job.out_dir is not None and not job.options.get("no_figures")


def case_key(job: CaseJob) -> str:
    """SHA-256 of what a case's results depend on: the case as resolved, each FMU's SHA-256, the options that
    change results (and ``--no-figures`` where given), the versions of cosim and its packages.  A resumed study
    reuses a case only if it is equal."""
    options = {k: v for k, v in job.options.items() if k not in UNKEYED_OPTIONS and k != "fmu_dir"
               and (v or k not in KEYED_WHEN_GIVEN)}
    versions = software()
    data = {"scenario": resolved(job.scenario), "fmus": [f.get("sha256") for f in job.fmus], "options": options,
            "cosim": versions["cosim"]["version"], "packages": versions["packages"],
            "times": None if job.times is None else hashlib.sha256(np.ascontiguousarray(job.times).tobytes()).hexdigest()}
    if isinstance(job.scenario.setup, SystemSpec) or job.fmus:
        data["scenario"] = _without_fmu_paths(data["scenario"])
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _without_fmu_paths(value: Any) -> Any:
    """The resolved scenario without where its FMUs lie (their SHA-256 says what they are)."""
    if isinstance(value, dict):
        return {k: _without_fmu_paths(v) for k, v in value.items() if k not in ("fmu", "fmu_dir")}
    if isinstance(value, list):
        return [_without_fmu_paths(v) for v in value]
    return value


def run_case(job: CaseJob, stops: StopSignals, on_time: Callable[[float], None] | None = None) -> CaseOutcome:
    """Run ``job`` here (``run_job``) and write its files (``write_case``); never raises for a case that fails:
    the outcome says why.  The calling process must be single-threaded (the supervised worker is forked from it)."""
    started = utc_now()
    try:
        result = run_job(job, stops, on_time)
    except RunInterrupted as exc:
        return CaseOutcome(job.key, NOT_RUN, str(exc), 0.0, error=portable(exc))
    except CosimError as exc:                      # set-up error, or a crash before any row: recorded, others go on
        result = RunResult(job.scenario, None, None, "partial", str(exc), 0.0, exc)
    outcome = CaseOutcome(job.key, result.status, result.reason, result.wall_time, result.metrics, result.details,
                          result.series.rows, error=portable(result.error), units=result.units,
                          step_log=result.step_log)
    if job.out_dir is None:
        outcome.series = result.results
        return outcome
    try:
        outcome.files = write_case(job, result, started)
    except ResultsNotWritten as exc:
        return CaseOutcome(job.key, "partial", str(exc), result.wall_time, error=portable(exc))
    return outcome


def run_job(job: CaseJob, stops: StopSignals, on_time: Callable[[float], None] | None = None,
            meanwhile: Callable[[], None] | None = None) -> RunResult:
    """The case's run: a supervised worker forked from this process, or the monolithic model in it.  Set-up errors
    raise as ``cosim run`` reports them; ``on_time(t)``: the simulated time reached, about every 0.1 s;
    ``meanwhile``: work for this process while the worker steps (``run_supervised``)."""
    from cosim.xy.monolithic import SolverSettings

    options = job.options
    if options.get("monolithic"):
        settings = SolverSettings(options["method"], options["rtol"], options["atol"])
        return simulate_monolithic(job.scenario, settings, job.times, stops=stops)
    timeout = job.scenario.step_timeout if options.get("step_timeout") is None else options["step_timeout"]
    if job.out_dir is not None:
        return run_supervised(job.scenario, job.fmu_dir, job.out_dir, stops, timeout, bool(options.get("fmi_log")),
                              on_time, meanwhile)
    with tempfile.TemporaryDirectory(prefix="cosim_case_") as workdir:
        result = run_supervised(job.scenario, job.fmu_dir, Path(workdir), stops, timeout,
                                bool(options.get("fmi_log")), on_time, meanwhile)
        return dataclasses.replace(result, series=result.results)       # the rows, before their folder goes


def write_case(job: CaseJob, result: RunResult, started: str, figures_in_child: bool = False) -> list[Path]:
    """Write ``result`` into ``job.out_dir`` with its manifest (and ``case_key``); an OSError (a full disk) is
    ``ResultsNotWritten``.  ``started``: ``utc_now()`` before the run; ``figures_in_child``: as ``write_results``
    (a single run, whose second core is idle; a study's cases keep the cores busy already)."""
    result.manifest = {**build_manifest(job.scenario, list(job.fmus), job.options, started, utc_now(), result.status),
                       "case_key": case_key(job)}
    try:
        written = write_results(result, job.out_dir, figures_in_child, draws(job))
    except OSError as exc:
        raise ResultsNotWritten(f"cannot write the results in {job.out_dir}: {exc.strerror or exc}") from None
    finally:
        (job.out_dir / BLOCK_NAME).unlink(missing_ok=True)      # the supervised run's rows, now in the files
    if (job.out_dir / "fmu.log").exists():
        written.append(job.out_dir / "fmu.log")
    return written
