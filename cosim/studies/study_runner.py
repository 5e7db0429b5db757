"""Where a command's cases run and what it prints: ``cosim run`` (one scenario, or a study of many), ``cosim rerun``,
``cosim compare``, ``cosim report`` and ``cosim check``.

``run_scenarios`` is ``cosim run``: every case of every file is loaded and
checked first, then the cases run into one output folder that replaces the
earlier run there as a whole (``runs.run_folder``).  A single case runs here in
a supervised worker with a progress bar and writes its files into the folder; a
study (several files, or a sweep) hands every case to the executor
(``processes.executor``) on the local pool or Dask, takes the cases an earlier
run completed (``runs.earlier_run``), and writes its table beside the cases'
folders.  A signal (SIGINT, SIGTERM, SIGHUP) stops it at the next step boundary
and keeps what was computed, marked partial.
"""
from __future__ import annotations

import contextlib
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Mapping, Sequence

from cosim.errors import CosimError, ResultsNotWritten, RunInterrupted, close_matches, listed
from cosim.input_limits import excerpt
from cosim.processes.executor import check_workers, default_workers
from cosim.processes.stop_signals import EXIT_CODES, StopSignals
from cosim.runs.run_options import RunOptions
from cosim.runs.run_result import NOT_RUN, RunResult
from cosim.scenario.settings import Scenario

EXIT_PARTIAL = 3


@dataclass(frozen=True)
class StudyOptions:
    """Where a study's cases run and how it shows its progress: they change no result.  ``workers`` is checked at
    once (``processes.executor.check_workers``), before any folder is touched."""

    #: cases at once (the local pool), or a Dask LocalCluster's worker processes; None: the default
    workers: int | None = None
    #: ``local`` or a scheduler's address: the cases on a Dask cluster
    dask: str | None = None
    #: no progress bar
    quiet: bool = False
    #: run every case again, even those an earlier run into the same folder completed
    no_resume: bool = False

    def __post_init__(self) -> None:
        if self.workers is not None:
            check_workers(self.workers)


@contextlib.contextmanager
def study_backend(study: StudyOptions, cases: int | None = None) -> Iterator:
    """Where a study's cases run: the Dask cluster of ``--dask`` (for as long as the study runs), else
    ``--workers`` local processes (no more than the study's ``cases``)."""
    if not study.dask:
        from cosim.processes.local_pool import LocalPool

        workers = study.workers or default_workers()
        yield LocalPool(min(workers, cases) if cases else workers)
        return
    from cosim.processes.dask_backend import DaskBackend

    with DaskBackend(study.dask, study.workers) as backend:
        if not study.quiet:
            print(f"the cases run on {backend.describe()}; its dashboard: {backend.dashboard}", file=sys.stderr)
        yield backend


# -- cosim run ----------------------------------------------------------------------------------------------
def run_scenarios(files: Sequence[str], options: RunOptions, study: StudyOptions, out: str | None,
                  stops: StopSignals) -> int:
    """``cosim run FILE...``: every case of the files into one folder; the exit code.  ``stops``: the signals the
    command notes from its start (a signal while the files load stops it too)."""
    from cosim.runs.run_folder import check_target
    from cosim.scenario.sweep_cases import load_cases

    if len(files) > 1 and not out:
        raise CosimError(f"{len(files)} scenario files are one study: give --out FOLDER for it")
    cases = [options.applied_to(case) for file in files for case in load_cases(file)]       # all checked first
    suffix = "_monolithic" if options.monolithic else ""
    single = len(cases) == 1 and "[" not in cases[0].name
    if not single:
        check_unique_folders(cases)
    target = Path(out) if out else default_folder(cases[0].name if single else Path(files[0]).stem, suffix)
    check_target(target, options.overwrite)
    if not single:
        from cosim.studies.sweep_table import check_cases

        check_cases(cases, options.fmu_folder, options.monolithic)
    return run_into(cases, options, study, target, single, ", ".join(files), stops)[1]


def default_folder(name: str, suffix: str = "") -> Path:
    """``results/<name><suffix>``: a run's folder when no ``--out`` names one (``suffix``: the command's, such as
    ``_monolithic``); a name that is no single folder name (a study named after a file like ``..yaml``) is
    refused, so the folder is always inside ``results/``."""
    from cosim.scenario.run_names import default_folder_problem, name_problem

    problem = name_problem(name) or default_folder_problem(name + suffix)
    if problem:
        raise CosimError(f"the default output folder results/{excerpt(name + suffix)!r} {problem}; give --out FOLDER")
    return Path("results") / (name + suffix)


def check_unique_folders(cases: Sequence[Scenario]) -> None:
    """Each case of a study has a folder of its own: two cases with one name (two files that give the same
    ``name:``, or one file given twice) are refused before any case runs, both named in one line."""
    from cosim.scenario.run_names import case_folder
    from cosim.studies.study_files import STUDY_FILES as reserved

    seen: dict[str, Scenario] = {}
    for case in cases:
        folder = case_folder(case.name)
        if folder in reserved:
            raise CosimError(f"a case of the study is named {case.name!r} ({case.path}), as a file the study "
                             f"writes beside its cases' folders ({', '.join(reserved)}): give it another name:")
        other = seen.setdefault(folder, case)
        if other is not case:
            same = "both named" if other.name == case.name else f"named {other.name!r} and"
            raise CosimError(f"two cases of the study are {same} {case.name!r}, so they would share a folder: "
                             f"{other.path} and {case.path}; give each its own name (name:), or give a file once")


def run_into(cases: Sequence[Scenario], options: RunOptions, study: StudyOptions, out: Path, single: bool,
             scenario_files: str, stops: StopSignals,
             texts: Mapping[str, str] | None = None) -> tuple[list[RunResult], int]:
    """Run the cases into ``out`` (replaced as a whole at the end); the results and the exit code.  ``texts``: files
    of the folder besides the run's (by name: their text), such as the scenario ``cosim simulate`` wrote."""
    from cosim.atomic_files import write_atomically
    from cosim.runs.run_folder import RunFolder

    _stop_if_asked(stops)
    not_run: list[str] = []                   # the cases of a study that a stop kept from starting
    try:
        with RunFolder(out, options.overwrite) as folder:
            staged = folder.work
            if single:
                result, written = _run_one(cases[0], options, study, folder.work, stops)
                results = [result]
            else:
                results, written, not_run = _run_study(cases, options, study, out, folder, stops)
            with _writing_results(folder.work):
                written += [write_atomically(folder.work / name, lambda path, text=text: path.write_text(text))
                            for name, text in (texts or {}).items()]
            _stop_if_asked(stops, results)
            if not single:
                from cosim.studies.sweep_table import write_study_record, write_sweep_results

                with _writing_results(folder.work):
                    written += [*write_sweep_results(results, folder.work, not options.no_figures),
                                write_study_record(results, scenario_files, folder.work, not_run,
                                                   stops.reason if stops.received is not None else None)]
            folder.commit()
            for path in written:
                print(f"wrote {folder.path(path)}")
    except ResultsNotWritten as exc:           # the folder as the user named it, not the one beside it
        raise ResultsNotWritten(f"{str(exc).replace(str(staged), str(out))}; nothing was written"
                                + (", the earlier run there is as it was" if (out / "run.json").is_file() else "")
                                ) from None
    for result in results:
        if not result.complete:
            print(f"error: {'' if single else result.scenario.name + ': '}run is PARTIAL: {result.reason}",
                  file=sys.stderr)
    if stops.received is not None:
        if not_run:
            print(f"error: study is PARTIAL: {stops.reason}: {len(not_run)} of {len(cases)} cases not run "
                  f"({listed(not_run)})", file=sys.stderr)
        elif all(r.complete for r in results):
            print(f"{stops.reason} while the results were written; they were written in full", file=sys.stderr)
        return results, stops.exit_code
    return results, EXIT_PARTIAL if any(not r.complete for r in results) else 0


def _job(scenario: Scenario, options: RunOptions, work: Path):
    """The case job of ``scenario`` under ``options``, writing into ``work``."""
    from cosim.processes.case_job import CaseJob
    from cosim.runs.manifest import fmu_identities

    return CaseJob(scenario.name, scenario, options, tuple(fmu_identities(scenario, options)), work)


def _run_one(scenario: Scenario, options: RunOptions, study: StudyOptions, work: Path, stops: StopSignals):
    """Run one scenario here (a supervised worker, or the monolithic model) with a progress bar on a terminal,
    and write its files into ``work``."""
    from cosim.processes.case_job import run_job, write_case
    from cosim.runs.manifest import utc_now
    from cosim.studies.progress_bars import RunProgress, wanted

    job = _job(scenario, options, work)            # the FMUs identified for the run manifest, before the run
    started = utc_now()
    with RunProgress(scenario.name, scenario.duration, scenario.step, wanted(study.quiet), scenario.start_time) as bar:
        result = run_job(job, stops, bar.on_time, meanwhile=lambda: _import_writers(not options.no_figures))
    if isinstance(result.error, ResultsNotWritten):          # the disk filled while it ran: nothing is kept
        raise ResultsNotWritten(result.reason)
    written = write_case(job, result, started, figures_in_child=True)
    print_fmu_warnings([result])
    print_case(scenario, result)
    return result, written


def print_fmu_warnings(results: list[RunResult]) -> None:
    """The FMUs' breaches of the schema that the runs ran with (``run.json``: ``fmu_warnings``), once per FMU."""
    from cosim.master.fmi.description_checks import warning_lines

    found: dict[str, tuple[str, ...]] = {}
    for result in results:
        found.update({path: tuple(problems) for path, problems in result.details.get("fmu_warnings", {}).items()})
    for line in warning_lines(found):
        print(line, file=sys.stderr)


def print_case(scenario: Scenario, result: RunResult, table: bool = True) -> None:
    """What a run prints: how it was computed, its eq. 21 beside the paper's (a study prints one table of all)."""
    from cosim.xy.metrics import summary_table

    if result.details.get("model") == "monolithic":
        solver = result.details["solver"]
        how = f"monolithic, {solver['method']} rtol {solver['rtol']:g} atol {solver['atol']:g}"
    elif control := result.details.get("step_control"):
        how = (f"error-controlled steps (rtol {control['rtol']:g}, atol {control['atol']:g}: "
               f"{control['accepted_steps']} accepted, {control['rejected_steps']} rejected), {scenario.coupling}")
    else:
        how = f"step {scenario.step:g} s, {scenario.coupling}"
    print(f"{scenario.name}: {scenario.duration:g} s, {how}, {result.rows} points, "
          f"{result.wall_time:.1f} s wall time")
    if table and result.metrics is not None:
        print("eq. 21 tracking error (this run vs. the paper):")
        print(summary_table(result.metrics))
    elif table and result.metrics_note:
        print(f"eq. 21 tracking error: none, {result.metrics_note}")
    if "ended_by" in result.details:
        print(f"note: {result.reason}")


def _import_writers(drawing: bool) -> None:
    """What reading the rows and writing a run's files import (pandas and pyarrow about 0.5 s; pyplot, 0.3 s, where
    the run is ``drawing`` its figures), done while the worker runs; an import that fails here fails again where
    the files are written, and is reported there."""
    try:
        import importlib

        from cosim.processes.case_job import WRITING_IMPORTS
        from cosim.xy.plots import pyplot

        for module in WRITING_IMPORTS:
            importlib.import_module(module)
        if drawing:
            pyplot()
    except Exception:
        pass


def _run_study(cases: Sequence[Scenario], options: RunOptions, study: StudyOptions, out: Path, folder,
               stops: StopSignals):
    """The cases of a sweep on the executor, each into its folder in ``folder``'s work folder; complete cases of an
    earlier run in ``out``, or of one killed before it committed (``RunFolder.leftovers``), are taken instead of run
    again (unless ``--no-resume``).  The results in the cases' order, the files, and the cases that a stop kept from
    starting (their folders removed)."""
    from cosim.processes.case_job import case_key
    from cosim.processes.executor import run_cases
    from cosim.runs.earlier_run import EarlierStudy
    from cosim.scenario.run_names import case_folder
    from cosim.studies.progress_bars import StudyEstimate, StudyProgress, wanted
    from cosim.xy.metrics import PAPER, side_by_side

    jobs = []
    for case in cases:
        case_dir = folder.work / case_folder(case.name)
        case_dir.mkdir()
        jobs.append(_job(case, options, case_dir))
    earlier = [EarlierStudy(out), *(EarlierStudy(leftover, unfinished=True) for leftover in folder.leftovers)]

    def reuse(job) -> RunResult | None:
        if study.no_resume:
            return None
        key = case_key(job)
        return next((found for study_run in earlier
                     if (found := study_run.reuse(job.scenario, job.key, job.out_dir, key)) is not None), None)

    with study_backend(study, len(jobs)) as backend, \
            StudyProgress(f"{len(jobs)} cases on {backend.describe()}", len(jobs), wanted(study.quiet)) as bar:
        estimate = StudyEstimate(len(jobs), backend.workers, backend.describe(), not study.quiet)

        def report(event) -> None:
            bar.report(event)
            estimate.report(event)

        outcomes = run_cases(jobs, backend, stops, report, reuse)
    print_fmu_warnings(outcomes)
    results, written = [], []
    for result in outcomes:
        if isinstance(result.error, ResultsNotWritten):
            raise ResultsNotWritten(result.reason)
        if result.status == NOT_RUN:
            continue                                   # stopped before it began: not in the table
        if result.reused:
            print(f"{result.scenario.name}: complete in the earlier run in {out} (same case_key): taken, not run")
        else:
            print_case(result.scenario, result, table=False)
        results.append(result)
        written += result.files
    tabled = {result.key for result in results}
    not_run = [job for job in jobs if job.key not in tabled]          # stopped before they began, or never started
    for job in not_run:
        shutil.rmtree(job.out_dir, ignore_errors=True)             # its folder, made above: it has no files
    if any(r.scenario.sample is not None for r in results):      # drawn cases: their distribution, not each one
        from cosim.studies.sample_summary import format_summary, summary
        from cosim.studies.sweep_table import sweep_table

        table = summary(sweep_table(results))
        print(f"eq. 21 tracking error over the {int(table['n'][0])} complete of {len(results)} drawn cases "
              f"(the paper: contour {PAPER['contour'][0]} / {PAPER['contour'][1]}):")
        print(format_summary(table))
    elif results:
        print("eq. 21 tracking error, mean / std (each case beside the paper's):")
        print(side_by_side([(r.scenario.name, r.metrics) for r in results]))
    reused = sum(r.reused for r in outcomes)
    if reused:
        print(f"resumed: {reused} of {len(jobs)} cases taken from the earlier run in {out}; "
              f"--no-resume runs every case again", file=sys.stderr)
    return results, written, [job.key for job in not_run]


@contextlib.contextmanager
def _writing_results(where: Path) -> Iterator[None]:
    """An OSError while the results are written (a full disk, a file size limit): exit 3, one line, no traceback."""
    try:
        yield
    except OSError as exc:
        raise ResultsNotWritten(f"cannot write the results in {where}: {exc.strerror or exc}") from None


def _stop_if_asked(stops: StopSignals, results: list | None = None) -> None:
    """A signal before any case has results ends the command here: the old --out stays as it was."""
    if stops.received is not None and not results:
        raise RunInterrupted(f"{stops.reason} before the first step: nothing was written", stops.exit_code)


# -- cosim rerun --------------------------------------------------------------------------------------------
def rerun(run_dir: Path, stops: StopSignals) -> int:
    """``cosim rerun RUN_DIR``: the run repeated from its manifest, as ``cosim run`` ran it; 0 if its results are
    the same, 1 if not.  ``stops``: as ``run_scenarios``'."""
    from cosim.runs.rerun import RecordedRun, first_difference

    recorded = RecordedRun.read(Path(run_dir))
    out = recorded.rerun_folder
    options = RunOptions.from_manifest(recorded.options)
    edited = recorded.text_note()
    if edited:
        print(edited, file=sys.stderr)
    case = recorded.case([options.applied_to(c) for c in recorded.cases()])
    recorded.check_fmus(case, options.fmu_folder)
    for note in (recorded.scenario_note(), recorded.resolution_note(case)):
        if note:
            print(note, file=sys.stderr)
    _, code = run_into([case], options, StudyOptions(), out, True, str(recorded.scenario_file), stops)
    if code in EXIT_CODES.values():
        return code
    compared, difference = first_difference(recorded.folder, out)
    if difference:
        print(f"rerun of {recorded.folder} in {out}: NOT identical: {difference}")
        return 1
    print(f"rerun of {recorded.folder} in {out}: byte-identical ({', '.join(compared)})")
    return 0


# -- cosim check ------------------------------------------------------------------------------------------
def check_scenario_file(path: str, options: RunOptions) -> list[str]:
    """``cosim check FILE``: every case validated and its preflight report, as the lines to print (every case is
    checked before any is printed)."""
    from cosim.runs.cosimulation import preflight_report
    from cosim.scenario.sweep_cases import load_cases

    cases = [options.applied_to(case) for case in load_cases(path)]
    reports = [(case, preflight_report(case, options.fmu_folder)) for case in cases]
    lines = []
    for case, report in reports:
        label = f"{path}" + (f" ({case.name})" if len(cases) > 1 or "[" in case.name else "")
        step = case.step_control.describe() if case.step_control else f"{case.step:g} s"
        lines += [f"{label}: valid; {case.duration:g} s, step {step}, {case.coupling}", report]
    return lines


def one_case(path: str, case: str | None, options: RunOptions) -> Scenario:
    """The scenario, or the sweep case that ``case`` names (its full name or what stands in its brackets)."""
    from cosim.scenario.sweep_cases import load_cases

    cases = load_cases(path)
    names = [c.name for c in cases]
    if case is None and len(cases) == 1 and not cases[0].case_values:
        return options.applied_to(cases[0])
    if case is None:
        raise CosimError(f"{path} is a sweep of {len(cases)} cases; give --case NAME, one of: {listed(names)}")
    short = [name.partition("[")[2].rstrip("]") for name in names]
    chosen = [c for c, brackets in zip(cases, short) if case in (c.name, brackets)]
    if not chosen:
        raise CosimError(f"{path}: no case {case!r}; the cases are: {listed(names)}"
                         f"{close_matches(case, [*names, *short])}")
    return options.applied_to(chosen[0])


# -- cosim compare, cosim report --------------------------------------------------------------------------
def compare_scenario(path: str, options: RunOptions, study: StudyOptions, out: str | None, steps, couplings,
                     trust_tolerance: float, stable_step: bool, stable_step_tolerance: float) -> int:
    """``cosim compare``: the co-simulation against the monolithic reference over steps and couplings, its table
    printed and its files written."""
    from cosim.scenario.scenario_loader import load_scenario
    from cosim.studies.compare import DEFAULT_STEP_FACTORS, compare
    from cosim.studies.compare_output import format_table, write_comparison
    from cosim.studies.progress_bars import StudyProgress, wanted

    scenario = options.applied_to(load_scenario(path))
    target = Path(out) if out else default_folder(scenario.name, "_compare")
    cases = 2 + len(couplings) * len(steps or DEFAULT_STEP_FACTORS)
    with study_backend(study) as backend, \
            StudyProgress(f"compare on {backend.describe()}", cases, wanted(study.quiet)) as bar:
        comparison = compare(scenario, steps, couplings, options.fmu_folder, options.solver, trust_tolerance,
                             stable_step, stable_step_tolerance, log=bar.log, backend=backend, report=bar.report)
    print(format_table(comparison))
    for path_written in write_comparison(comparison, target):
        print(f"wrote {path_written}")
    return 0


def paper_report(out: str, scenarios: str, options: RunOptions, study: StudyOptions) -> int:
    """``cosim report``: every paper scenario, co-simulated and monolithic, on one page."""
    from cosim.studies.progress_bars import StudyProgress, wanted
    from cosim.studies.report import report_size, write_report

    with study_backend(study) as backend, StudyProgress(f"report on {backend.describe()}",
                                                        report_size(Path(scenarios)), wanted(study.quiet)) as bar:
        path = write_report(Path(out), Path(scenarios), options.fmu_folder, options.solver, options.duration,
                            log=bar.log, backend=backend, report=bar.report)
    print(f"wrote {path}")
    return 0
