"""One case of a study as a job: plain data in, plain data out, so any process (or machine) can run it.

A ``CaseJob`` holds everything a run needs *by value*: the case's resolved
``Scenario`` (with the scenario file's text in ``scenario.source``), its
``RunOptions``, and each FMU's identity (path and SHA-256).  It holds no open
file, lock, pipe or heartbeat, so it pickles: the local pool sends it to a
fresh process, a Dask backend to another machine, where ``relocated`` points it
at the FMUs found there by their SHA-256.

``run_case`` runs one job in the calling process (which must be single-threaded:
the supervised run forks its worker from it) and gives its ``RunResult``, with
its rows unless it wrote them into its own folder.  ``case_key`` is what a
resumed study matches earlier cases by; every case's ``run.json`` manifest
records it.
"""
from __future__ import annotations

import dataclasses
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from cosim.errors import CosimError, ResultsNotWritten, RunInterrupted
from cosim.master.series import as_series
from cosim.master.system_spec import SystemSpec
from cosim.processes.stop_signals import StopSignals
from cosim.processes.supervisor import BLOCK_NAME, run_supervised
from cosim.runs import manifest
from cosim.runs.monolithic_run import simulate_monolithic
from cosim.runs.run_files import write_results
from cosim.runs.run_options import RunOptions
from cosim.runs.run_result import NOT_RUN, PARTIAL, RunResult
from cosim.scenario.settings import Scenario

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

    #: unique within the study (a sweep case's name, ``"jacobi 0.0002"`` in compare): results are matched by it
    key: str
    #: the case as it runs: sweep values and command-line overrides applied; ``source`` is the file's text
    scenario: Scenario
    #: how the case is run, recorded in its manifest as they are
    options: RunOptions = RunOptions()
    #: ``manifest.fmu_identity`` of each FMU the case loads (instance, absolute path, sha256, guid, ...); none for a
    #: monolithic case
    fmus: tuple[dict, ...] = ()
    #: write the case's files (timeseries, metrics.json, run.json, plots) into this folder, which exists; None: write
    #: nothing and give the rows back in the result (compare and report compute with them)
    out_dir: Path | None = None
    #: a monolithic case only: solve at these times (compare's union of every step's grid); None: its own grid
    times: np.ndarray | None = field(default=None, compare=False)
    #: where this process reads the built-in system's FMUs instead of ``options.fmu_dir`` (set by ``relocated``:
    #: a Dask worker's copies, gone after the case), so the manifest keeps the ``fmu_dir`` that a rerun can use
    fmu_folder: Path | None = None

    @property
    def fmu_dir(self) -> Path | None:
        return self.fmu_folder if self.fmu_folder is not None else self.options.fmu_folder

    @property
    def draws(self) -> bool:
        """Whether the case draws its figures: it writes its files, and not with ``--no-figures``."""
        return self.out_dir is not None and not self.options.no_figures

    def relocated(self, folder: Path) -> CaseJob:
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


def case_key(job: CaseJob) -> str:
    """``manifest.case_key`` of the job: what a resumed study matches an earlier case by."""
    return manifest.case_key(job.scenario, job.fmus, job.options, job.times)


def not_run(job: CaseJob, reason: str) -> RunResult:
    """A case that never started (a stop came first), or was stopped before its first step."""
    return RunResult(job.scenario, NOT_RUN, reason, key=job.key)


def failed(job: CaseJob, reason: str) -> RunResult:
    """A case whose process could not run it, or ended before it said how the case ended."""
    return RunResult(job.scenario, PARTIAL, reason, key=job.key)


def run_case(job: CaseJob, stops: StopSignals, on_time: Callable[[float], None] | None = None) -> RunResult:
    """Run ``job`` here (``run_job``) and write its files (``write_case``); never raises for a case that fails:
    the result says why.  The calling process must be single-threaded (the supervised worker is forked from it).
    The result travels without its rows when they were written into ``job.out_dir``."""
    started = manifest.utc_now()
    try:
        result = run_job(job, stops, on_time)
    except RunInterrupted as exc:
        return dataclasses.replace(not_run(job, str(exc)), error=exc)
    except CosimError as exc:                      # set-up error, or a crash before any row: recorded, others go on
        result = RunResult(job.scenario, PARTIAL, str(exc), error=exc)
    result.key = job.key
    if job.out_dir is None:
        return result
    try:
        result.files = write_case(job, result, started)
    except ResultsNotWritten as exc:
        return dataclasses.replace(failed(job, str(exc)), wall_time=result.wall_time, error=exc)
    return result.without_rows()


def run_job(job: CaseJob, stops: StopSignals, on_time: Callable[[float], None] | None = None,
            meanwhile: Callable[[], None] | None = None) -> RunResult:
    """The case's run: a supervised worker forked from this process, or the monolithic model in it.  Set-up errors
    raise as ``cosim run`` reports them; ``on_time(t)``: the simulated time reached, about every 0.1 s;
    ``meanwhile``: work for this process while the worker steps (``run_supervised``)."""
    options = job.options
    if options.monolithic:
        return simulate_monolithic(job.scenario, options.solver, job.times, stops=stops)
    timeout = job.scenario.step_timeout if options.step_timeout is None else options.step_timeout
    if job.out_dir is not None:
        return run_supervised(job.scenario, job.fmu_dir, job.out_dir, stops, timeout, options.fmi_log, on_time,
                              meanwhile)
    with tempfile.TemporaryDirectory(prefix="cosim_case_") as workdir:
        result = run_supervised(job.scenario, job.fmu_dir, Path(workdir), stops, timeout, options.fmi_log, on_time,
                                meanwhile)
        result.series = as_series(result.results)        # the rows in memory, before their folder goes
        return result


def write_case(job: CaseJob, result: RunResult, started: str, figures_in_child: bool = False) -> list[Path]:
    """Write ``result`` into ``job.out_dir`` with its manifest (and ``case_key``); an OSError (a full disk) is
    ``ResultsNotWritten``.  ``started``: ``utc_now()`` before the run; ``figures_in_child``: as ``write_results``
    (a single run, whose second core is idle; a study's cases keep the cores busy already)."""
    result.manifest = {**manifest.build_manifest(job.scenario, list(job.fmus), job.options, started,
                                                 manifest.utc_now(), result.status),
                       "case_key": case_key(job)}
    try:
        written = write_results(result, job.out_dir, figures_in_child, job.draws)
    except OSError as exc:
        raise ResultsNotWritten(f"cannot write the results in {job.out_dir}: {exc.strerror or exc}") from None
    finally:
        (job.out_dir / BLOCK_NAME).unlink(missing_ok=True)      # the supervised run's rows, now in the files
    if (job.out_dir / "fmu.log").exists():
        written.append(job.out_dir / "fmu.log")
    return written
