"""The ``cosim`` command line."""
from __future__ import annotations

import argparse
import contextlib
import logging
import os
import shutil
import signal
import sys
from pathlib import Path
from typing import Iterator

from cosim import __version__
from cosim.errors import CosimError, ResultsNotWritten, RunInterrupted, close_matches
from cosim.processes.stop_signals import EXIT_CODES, NOT_STARTED, REASONS, StopSignals

EXIT_PARTIAL = 3
EXIT_INTERRUPTED = 130


def _build_fmus(args: argparse.Namespace) -> int:
    from cosim.fmu_build import build_all

    for path in build_all(Path(args.dest)):
        print(f"built {path}")
    return 0


def _overridden(args: argparse.Namespace, scenario, coupling: str | None = None):
    from cosim.scenario.settings import with_overrides, with_stage_parameters

    scenario = with_overrides(scenario, step=getattr(args, "step", None), coupling=coupling, duration=args.duration)
    if args.sgn_epsilon is not None:
        if scenario.own_system is not None:
            raise CosimError(f"{scenario.path}: --sgn-epsilon sets the built-in stage's friction; this scenario has "
                             f"a system of its own: set x.sgn_epsilon among its instance's parameters")
        scenario = with_stage_parameters(scenario, {f"{a}.sgn_epsilon": args.sgn_epsilon for a in ("x", "y")})
    return scenario


def _scenario(args: argparse.Namespace, coupling: str | None = None):
    from cosim.scenario.scenario_loader import load_scenario

    return _overridden(args, load_scenario(args.scenario), coupling)


def _solver(args: argparse.Namespace):
    from cosim.xy.monolithic import SolverSettings

    return SolverSettings(args.method, args.rtol, args.atol)


def _job(args: argparse.Namespace, scenario, work: Path):
    """The case job of ``scenario`` under the command's options, writing into ``work``."""
    from cosim.processes.case_job import CaseJob
    from cosim.runs.manifest import fmu_identities, run_options

    return CaseJob(scenario.name, scenario, run_options(args), tuple(fmu_identities(scenario, args)), work)


def _run_one(args: argparse.Namespace, scenario, work: Path, stops):
    """Run one scenario here (a supervised worker, or the monolithic model) with a progress bar on a terminal,
    and write its files into ``work``."""
    from cosim.processes.case_job import run_job, write_case
    from cosim.runs.manifest import utc_now
    from cosim.studies.progress_bars import RunProgress, wanted

    job = _job(args, scenario, work)            # the FMUs identified for the run manifest, before the run
    started = utc_now()
    with RunProgress(scenario.name, scenario.duration, scenario.step, wanted(args.quiet)) as bar:
        result = run_job(job, stops, bar.on_time, meanwhile=lambda: _import_writers(not args.no_figures))
    written = write_case(job, result, started, figures_in_child=True)
    _print_case(scenario, result)
    return result, written


def _print_case(scenario, result, table: bool = True, rows: int | None = None) -> None:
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
    print(f"{scenario.name}: {scenario.duration:g} s, {how}, {result.series.rows if rows is None else rows} points, "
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


def _run(args: argparse.Namespace) -> int:
    with StopSignals() as stops:                 # from the start: a signal while loading stops the run too
        from cosim.runs.run_folder import check_target
        from cosim.scenario.sweep_cases import load_cases

        if len(args.scenario) > 1 and not args.out:
            raise CosimError(f"{len(args.scenario)} scenario files are one study: give --out FOLDER for it")
        cases = [_overridden(args, case, args.coupling)                  # all checked first
                 for file in args.scenario for case in load_cases(file)]
        suffix = "_monolithic" if args.monolithic else ""
        single = len(cases) == 1 and "[" not in cases[0].name
        out = Path(args.out) if args.out else Path("results") / ((cases[0].name if single else
                                                                   Path(args.scenario[0]).stem) + suffix)
        check_target(out, args.overwrite)
        if not single:
            from cosim.studies.sweep_table import check_cases

            check_cases(cases, Path(args.fmu_dir) if args.fmu_dir else None, args.monolithic)
        return _run_into(args, cases, out, single, stops)[1]


def _run_into(args: argparse.Namespace, cases, out: Path, single: bool, stops: StopSignals):
    """Run the cases into ``out`` (replaced as a whole at the end); the results and the exit code."""
    from cosim.runs.run_folder import RunFolder

    _stop_if_asked(stops)
    not_run: list[str] = []                   # the cases of a study that a stop kept from starting
    try:
        with RunFolder(out, args.overwrite) as folder:
            staged = folder.work
            if single:
                result, written = _run_one(args, cases[0], folder.work, stops)
                results = [result]
            else:
                results, written, not_run = _run_study(args, cases, out, folder.work, stops)
            _stop_if_asked(stops, results)
            if not single:
                from cosim.studies.sweep_table import write_study_record, write_sweep_results

                with _writing_results(folder.work):
                    written += [*write_sweep_results(results, folder.work, not args.no_figures),
                                write_study_record(results, ", ".join(args.scenario), folder.work, not_run,
                                                   stops.reason if stops.received is not None else None)]
            folder.commit()
            for path in written:
                print(f"wrote {folder.path(path)}")
    except ResultsNotWritten as exc:           # the folder as the user named it, not the one beside it
        raise ResultsNotWritten(f"{str(exc).replace(str(staged), str(out))}; nothing was written"
                                + (", the earlier run there is as it was" if (out / "run.json").is_file() else "")
                                ) from None
    for result in results:
        if result.status != "complete":
            print(f"error: {'' if single else result.scenario.name + ': '}run is PARTIAL: {result.reason}",
                  file=sys.stderr)
    if stops.received is not None:
        if not_run:
            print(f"error: study is PARTIAL: {stops.reason}: {len(not_run)} of {len(cases)} cases not run "
                  f"({', '.join(not_run)})", file=sys.stderr)
        elif all(r.status == "complete" for r in results):
            print(f"{stops.reason} while the results were written; they were written in full", file=sys.stderr)
        return results, stops.exit_code
    return results, EXIT_PARTIAL if any(r.status != "complete" for r in results) else 0


def _run_study(args: argparse.Namespace, cases, out: Path, work: Path, stops: StopSignals):
    """The cases of a sweep on the executor, each into its folder in ``work``; complete cases of an earlier run
    in ``out`` are taken instead of run again (unless ``--no-resume``).  The results in the cases' order, the files,
    and the cases that a stop kept from starting (their folders removed)."""
    from cosim.processes.case_job import NOT_RUN
    from cosim.processes.executor import run_cases
    from cosim.studies.progress_bars import StudyProgress, wanted
    from cosim.studies.resume import EarlierStudy
    from cosim.studies.sweep_table import case_folder
    from cosim.xy.metrics import PAPER, side_by_side

    jobs = []
    for case in cases:
        folder = work / case_folder(case.name)
        folder.mkdir()
        jobs.append(_job(args, case, folder))
    earlier = EarlierStudy(out)
    reuse = (lambda job: None) if args.no_resume else earlier.reuse
    with _backend(args, len(jobs)) as backend, \
            StudyProgress(f"{len(jobs)} cases on {backend.describe()}", len(jobs), wanted(args.quiet)) as bar:
        outcomes = run_cases(jobs, backend, stops, bar.report, reuse)
    by_key = {job.key: job for job in jobs}
    results, written = [], []
    for outcome in outcomes:
        if outcome.error is not None and outcome.error[0] == ResultsNotWritten.__name__:
            raise ResultsNotWritten(outcome.reason)
        if outcome.status == NOT_RUN:
            continue                                   # stopped before it began: not in the table
        result = outcome.result(by_key[outcome.key])
        if outcome.reused:
            print(f"{result.scenario.name}: complete in the earlier run in {out} (same case_key): taken, not run")
        else:
            _print_case(result.scenario, result, table=False, rows=outcome.rows)
        results.append(result)
        written += outcome.files
    tabled = {outcome.key for outcome in outcomes if outcome.status != NOT_RUN}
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
    reused = sum(o.reused for o in outcomes)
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


def _rerun(args: argparse.Namespace) -> int:
    """Repeat a run from its manifest with ``_run_one``, as ``cosim run`` ran it; 0 if its results are the same."""
    with StopSignals() as stops:                 # as cosim run: a signal at any moment stops it cleanly
        from cosim.runs.rerun import RecordedRun, first_difference

        recorded = RecordedRun.read(Path(args.run_dir))
        out = recorded.rerun_folder
        run_args = make_parser().parse_args(["run", str(recorded.scenario_file), "--out", str(out)])
        vars(run_args).update(recorded.options)
        case = recorded.case([_overridden(run_args, c, run_args.coupling) for c in recorded.cases()])
        recorded.check_fmus(case, Path(run_args.fmu_dir) if run_args.fmu_dir else None)
        for note in (recorded.scenario_note(), recorded.resolution_note(case)):
            if note:
                print(note, file=sys.stderr)
        results, code = _run_into(run_args, [case], out, True, stops)
        if code in EXIT_CODES.values():
            return code
        compared, difference = first_difference(recorded.folder, out)
        if difference:
            print(f"rerun of {recorded.folder} in {out}: NOT identical: {difference}")
            return 1
        print(f"rerun of {recorded.folder} in {out}: byte-identical ({', '.join(compared)})")
        return 0


def _steps(text: str) -> list[float]:
    try:
        steps = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not steps:
        raise argparse.ArgumentTypeError("expected at least one step")
    return steps


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value >= 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def _fraction(text: str) -> float:
    value = _positive(text)
    if value >= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1, got {text!r}")
    return value


def _choices(text: str, allowed: tuple[str, ...]) -> list[str]:
    """A comma-separated list of some of ``allowed``."""
    names = [c.strip() for c in text.split(",") if c.strip()]
    if not names or any(c not in allowed for c in names):
        hints = "".join(close_matches(c, allowed) for c in names if c not in allowed)
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(allowed)}, got {text!r}"
                                         f"{hints}")
    return names


def _couplings(text: str) -> list[str]:
    from cosim.scenario.settings import COUPLINGS

    return _choices(text, COUPLINGS)


def _compare(args: argparse.Namespace) -> int:
    from cosim.studies.compare import DEFAULT_STEP_FACTORS, compare
    from cosim.studies.compare_output import format_table, write_comparison
    from cosim.studies.progress_bars import StudyProgress, wanted

    scenario = _scenario(args)
    out = Path(args.out) if args.out else Path("results") / f"{scenario.name}_compare"
    cases = 2 + len(args.coupling) * len(args.steps or DEFAULT_STEP_FACTORS)
    with _backend(args) as backend, \
            StudyProgress(f"compare on {backend.describe()}", cases, wanted(args.quiet)) as bar:
        comparison = compare(scenario, args.steps, args.coupling, Path(args.fmu_dir) if args.fmu_dir else None,
                             _solver(args), args.trust_tolerance, args.find_stable_step, args.stable_step_tolerance,
                             log=bar.log, backend=backend, report=bar.report)
    print(format_table(comparison))
    for path in write_comparison(comparison, out):
        print(f"wrote {path}")
    return 0


def _check(args: argparse.Namespace) -> int:
    from cosim.scenario.sweep_cases import load_cases

    cases = [_overridden(args, case) for case in load_cases(args.scenario)]
    reports = [(case, _preflight(args, case)) for case in cases]          # every case checked before any print
    for case, report in reports:
        label = f"{args.scenario}" + (f" ({case.name})" if len(cases) > 1 or "[" in case.name else "")
        step = case.step_control.describe() if case.step_control else f"{case.step:g} s"
        print(f"{label}: valid; {case.duration:g} s, step {step}, {case.coupling}")
        print(report)
    return 0


def _preflight(args: argparse.Namespace, scenario) -> str:
    """The preflight report of one scenario; its errors name the file (and the sweep case)."""
    from cosim.master.parameters import check_parameters
    from cosim.master.preflight import preflight
    from cosim.runs.cosimulation import check_connections
    from cosim.xy.xy_system import build_system

    where = f"{scenario.path}" + (f" ({scenario.name})" if scenario.case_values else "")
    try:
        system = build_system(scenario, Path(args.fmu_dir) if args.fmu_dir else None)
        descriptions = check_parameters(system)
        if scenario.own_system is not None:
            check_connections(scenario, descriptions)
        base = scenario.step_control.tick if scenario.step_control else scenario.step
        return preflight(system, base, scenario.coupling, scenario.order, scenario.recorded_variables,
                         step_control=scenario.step_control)
    except CosimError as exc:
        raise exc if str(scenario.path) in str(exc) else type(exc)(f"{where}: {exc}") from None


def _one_case(args: argparse.Namespace):
    """The scenario, or the sweep case that ``--case`` names (its full name or what stands in its brackets)."""
    from cosim.scenario.sweep_cases import load_cases

    cases = load_cases(args.scenario)
    names = [case.name for case in cases]
    if args.case is None and len(cases) == 1 and not cases[0].case_values:
        return _overridden(args, cases[0])
    if args.case is None:
        raise CosimError(f"{args.scenario} is a sweep of {len(cases)} cases; give --case NAME, one of: "
                         + ", ".join(names))
    short = [name.partition("[")[2].rstrip("]") for name in names]
    chosen = [case for case, brackets in zip(cases, short) if args.case in (case.name, brackets)]
    if not chosen:
        raise CosimError(f"{args.scenario}: no case {args.case!r}; the cases are: {', '.join(names)}"
                         f"{close_matches(args.case, [*names, *short])}")
    return _overridden(args, chosen[0])


def _export(args: argparse.Namespace) -> int:
    from cosim.interop.export import standalone_system, write_osp, write_ssp

    if not (args.ssp or args.osp):
        raise CosimError("nothing to export: give --ssp FILE.ssp and/or --osp DIR")
    scenario = _one_case(args)
    system = standalone_system(scenario, Path(args.fmu_dir) if args.fmu_dir else None)
    if args.ssp:
        print(f"wrote {write_ssp(system, scenario, Path(args.ssp))} (validated against FMPy's SSP schema)")
    if args.osp:
        print(f"wrote {write_osp(system, scenario, Path(args.osp))} and the FMUs beside it")
    return 0


def _crosscheck(args: argparse.Namespace) -> int:
    from cosim.atomic_files import write_csv
    from cosim.interop.crosscheck import crosscheck, format_agreement
    from cosim.interop.export import standalone_system, write_osp, write_ssp

    scenario = _scenario(args, "jacobi")
    out = Path(args.out) if args.out else Path("results") / f"{scenario.name}_crosscheck"
    system = standalone_system(scenario, Path(args.fmu_dir) if args.fmu_dir else None)
    ssp = write_ssp(system, scenario, out / f"{scenario.name}.ssp")
    osp = write_osp(system, scenario, out / "osp").parent
    table = crosscheck(system, scenario, ssp, osp, args.tools,
                       log=lambda line: print(line, file=sys.stderr, flush=True))
    print(f"{scenario.name}: {scenario.duration:g} s, step {scenario.step:g} s, Jacobi; "
          f"max |position difference| at common time points")
    print(format_agreement(table))
    print(f"wrote {write_csv(out / 'agreement.csv', table)}")
    return 0


def _tools(text: str) -> list[str]:
    from cosim.interop.crosscheck import TOOLS

    return _choices(text, TOOLS)


def _host_env(args: argparse.Namespace) -> int:
    from cosim.interop.host_env import as_json, as_shell, host_environment

    env = host_environment()
    print(as_json(env) if args.format == "json" else as_shell(env))
    return 0


def _schema(args: argparse.Namespace) -> int:
    import json

    from cosim.scenario.schema import scenario_schema

    print(json.dumps(scenario_schema(), indent=2))
    return 0


def _report(args: argparse.Namespace) -> int:
    from cosim.studies.progress_bars import StudyProgress, wanted
    from cosim.studies.report import report_size, write_report

    with _backend(args) as backend, StudyProgress(f"report on {backend.describe()}", report_size(Path(args.scenarios)),
                                                  wanted(args.quiet)) as bar:
        path = write_report(Path(args.out), Path(args.scenarios), Path(args.fmu_dir) if args.fmu_dir else None,
                            _solver(args), args.duration, log=bar.log, backend=backend, report=bar.report)
    print(f"wrote {path}")
    return 0


def _add_solver_options(parser: argparse.ArgumentParser) -> None:
    from cosim.xy.monolithic import SOLVER_METHODS, SolverSettings

    defaults = SolverSettings()
    group = parser.add_argument_group("monolithic solver (scipy solve_ivp)")
    group.add_argument("--method", choices=SOLVER_METHODS, default=defaults.method, help="default: %(default)s")
    group.add_argument("--rtol", type=float, default=defaults.rtol, help="relative tolerance (default: %(default)g)")
    group.add_argument("--atol", type=float, default=defaults.atol, help="absolute tolerance (default: %(default)g)")


def _add_model_options(parser: argparse.ArgumentParser, fmu_default: Path, several: bool = False) -> None:
    if several:
        parser.add_argument("scenario", nargs="+", help="scenario YAML file; several files (or a sweep) are one "
                                                        "study: each case in a folder of its own, one table")
    else:
        parser.add_argument("scenario", help="scenario YAML file")
    parser.add_argument("--fmu-dir", help=f"folder with the built FMUs (default: the scenario's fmu_dir, "
                                          f"else {fmu_default})")
    parser.add_argument("--duration", type=float, help="override the duration [s]")
    parser.add_argument("--sgn-epsilon", type=float,
                        help="override the friction's sgn(v) on both axes: 0 sharp, > 0 tanh(v/eps), in the FMU "
                             "and the monolithic model alike")


def _whole(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


@contextlib.contextmanager
def _backend(args: argparse.Namespace, cases: int | None = None) -> Iterator:
    """Where a study's cases run: the Dask cluster of ``--dask`` (for as long as the command runs), else
    ``--workers`` local processes (no more than the study's ``cases``)."""
    if not args.dask:
        from cosim.processes.executor import default_workers
        from cosim.processes.local_pool import LocalPool

        workers = args.workers or default_workers()
        yield LocalPool(min(workers, cases) if cases else workers)
        return
    from cosim.processes.dask_backend import DaskBackend

    with DaskBackend(args.dask, args.workers) as backend:
        if not args.quiet:
            print(f"the cases run on {backend.describe()}; its dashboard: {backend.dashboard}", file=sys.stderr)
        yield backend


def _add_study_options(parser: argparse.ArgumentParser) -> None:
    from cosim.processes.executor import DASK_LOCAL_WORKERS, default_workers

    parser.add_argument("--workers", type=_whole, metavar="N",
                        help="cases run at once, each in a process of its own (default: the cores this process may "
                             f"use, {default_workers()}); with --dask local: the cluster's worker processes "
                             f"(default: {DASK_LOCAL_WORKERS})")
    parser.add_argument("--dask", metavar="local|tcp://HOST:8786",
                        help="run the cases on a Dask cluster: 'local' starts a LocalCluster here, an address uses "
                             "a running scheduler and its workers (pip install 'cosim[dask]'); prints the dashboard")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar (there is none either when stderr is not a terminal)")


def make_parser() -> argparse.ArgumentParser:
    from cosim.fmu_build import DEFAULT_FMU_DIR

    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulate an X-Y linear stage under adaptive fuzzy control as FMI 2.0 FMUs.",
        epilog="Exit codes: 0 success, 2 bad input (scenario, parameter, FMU, output folder), 3 partial run "
               "(diverged, failed, crashed or hung; files written and marked partial) or results that could not be "
               "written (a full disk; nothing written), 130 interrupted (SIGINT), 143 stopped (SIGTERM), 129 (SIGHUP); "
               "cosim rerun: 1 the results differ from the run's.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log FMU messages and progress")
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    build = sub.add_parser("build-fmus", help="build the FMUs from fmus/ with pythonfmu",
                           description="Build XYStage.fmu and AdaptiveFuzzyController.fmu reproducibly.")
    build.add_argument("--dest", default=str(DEFAULT_FMU_DIR), help="output folder (default: %(default)s)")
    build.set_defaults(func=_build_fmus)

    run = sub.add_parser("run", help="run a scenario file as a co-simulation (or the monolithic model)",
                         description="Run SCENARIO.yaml; write timeseries.csv, metrics.json, contour.png, "
                                     "axes.png (not with --no-figures) and run.json, and print eq. 21 beside the "
                                     "paper's values.")
    _add_model_options(run, DEFAULT_FMU_DIR, several=True)
    run.add_argument("--out", help="output folder (default: results/<scenario name>[_monolithic]); it is replaced "
                                   "as a whole, and refused if it holds anything but an earlier run")
    run.add_argument("--overwrite", action="store_true",
                     help="replace --out even if it holds files that are not a cosim run")
    run.add_argument("--no-figures", action="store_true",
                     help="write no figures (contour.png, axes.png, a Monte Carlo study's distributions): the "
                          "numbers only, about 0.5 s of CPU less a case; a rerun leaves them out too")
    run.add_argument("--fmi-log", action="store_true",
                     help="fmu.log records every FMI call with its arguments and status, besides the FMUs' messages")
    run.add_argument("--step-timeout", type=_non_negative, metavar="SECONDS",
                     help="wall-clock limit of one FMI call; past it the run ends partial (default: the "
                          "scenario's step_timeout, else 60; 0: none)")
    run.add_argument("--step", type=float, help="override the communication step [s] (the output step "
                                                "of a monolithic run)")
    run.add_argument("--coupling", choices=("jacobi", "gauss-seidel"), help="override the coupling")
    run.add_argument("--monolithic", action="store_true",
                     help="solve the closed loop as one ODE instead of co-simulating the FMUs; same files")
    _add_study_options(run)
    run.add_argument("--no-resume", action="store_true",
                     help="a sweep: run every case again, even those an earlier run into --out completed with the "
                          "same scenario, FMUs and options (by default those are taken, not run)")
    _add_solver_options(run)
    run.set_defaults(func=_run)

    rerun = sub.add_parser(
        "rerun", help="repeat a run from the manifest in its run.json; say whether the results are the same",
        description="Repeat the run in RUN_DIR (a cosim run's folder, or one case's folder of a sweep) from the "
                    "manifest in its run.json: the recorded scenario text, options and FMUs, the same way cosim "
                    "run ran it, into RUN_DIR.rerun. Refuses (exit 2) if an FMU's SHA-256 has changed. Exit 0 if "
                    "timeseries.csv, steps.csv and metrics.json are byte-identical to the run's, 1 if not (the "
                    "first difference is named).")
    rerun.add_argument("run_dir", help="the folder of the run to repeat")
    rerun.set_defaults(func=_rerun)

    cmp = sub.add_parser(
        "compare", help="cross-check co-simulation against the monolithic reference",
        description="Solve the monolithic reference once, co-simulate for each step and coupling, and report "
                    "the differences, the observed convergence order, the eq. 21 changes, divergence and "
                    "wall time. Writes comparison.csv, comparison.json and convergence.png.")
    _add_model_options(cmp, DEFAULT_FMU_DIR)
    cmp.add_argument("--out", help="output folder (default: results/<scenario name>_compare)")
    cmp.add_argument("--steps", type=_steps, help="comma-separated communication steps [s] (default: 4, 2, 1 "
                                                  "and 0.5 times the scenario's step)")
    cmp.add_argument("--coupling", type=_couplings, default=["jacobi", "gauss-seidel"],
                     help="comma-separated couplings (default: jacobi,gauss-seidel)")
    cmp.add_argument("--trust-tolerance", type=_positive, default=1e-6,
                     help="the reference is trusted while it and its 100x looser re-solve agree within this "
                          "[rad] on the positions (default: %(default)g)")
    cmp.add_argument("--find-stable-step", action="store_true",
                     help="bisect for the largest step of each coupling that runs without diverging")
    cmp.add_argument("--stable-step-tolerance", type=_fraction, default=0.02,
                     help="relative width at which the bisection stops (default: %(default)g)")
    _add_solver_options(cmp)
    _add_study_options(cmp)
    cmp.set_defaults(func=_compare)

    check = sub.add_parser(
        "check", help="validate a scenario and print the preflight report (nothing is run)",
        description="Validate SCENARIO.yaml, then print what each FMU declares (step, state handling, output "
                    "dependencies), the delay each connection gets under each coupling, and which stepping "
                    "algorithms the system supports (the error-controlled mode is tried on the FMUs).")
    _add_model_options(check, DEFAULT_FMU_DIR)
    check.set_defaults(func=_check)

    export = sub.add_parser(
        "export", help="write the scenario's system as SSP and/or OSP files for other FMI tools",
        description="Replace the scenario's sources by the trajectory generator FMU and write the system as an "
                    "SSP package (SystemStructure.ssd and the FMUs, validated against FMPy's SSP schema) and/or "
                    "an OSP folder for libcosim (OspSystemStructure.xml and the FMUs).")
    _add_model_options(export, DEFAULT_FMU_DIR)
    export.add_argument("--ssp", help="SSP package to write (FILE.ssp)")
    export.add_argument("--osp", help="folder to write OspSystemStructure.xml and the FMUs into")
    export.add_argument("--case", help="the sweep case to export, by its name (as cosim run names its folder) or "
                                       "what stands in its brackets")
    export.set_defaults(func=_export)

    cross = sub.add_parser(
        "crosscheck", help="run the exported system in other masters and compare with this one",
        description="Export the scenario (SSP and OSP), run it in libcosim (both files), Ecos and FMPy's simulate_ssp and in "
                    "this project's master (Jacobi, the scenario's step), and print how far the stage positions "
                    "agree and each tool's wall time. Writes the files and agreement.csv.")
    _add_model_options(cross, DEFAULT_FMU_DIR)
    cross.add_argument("--tools", type=_tools, default=["libcosim", "libcosim-ssp", "ecos", "fmpy-ssp"],
                       help="comma-separated: libcosim (the OSP file), libcosim-ssp, ecos, fmpy-ssp (default: all four)")
    cross.add_argument("--out", help="output folder (default: results/<scenario name>_crosscheck)")
    cross.set_defaults(func=_crosscheck)

    host_env = sub.add_parser(
        "host-env", help="print what a C or C++ host needs to load the FMUs with this Python",
        description="Print the environment a program that is not Python needs to run the project's FMUs with "
                    "the Python running this command: the libpython to preload (the FMU binaries do not link "
                    "it), PYTHONHOME, and PYTHONPATH naming the folder numpy comes from.")
    host_env.add_argument("--format", choices=("sh", "json"), default="sh",
                          help="sh: export lines for a POSIX shell; json: an object (default: %(default)s)")
    host_env.set_defaults(func=_host_env)

    schema = sub.add_parser("schema", help="print the JSON Schema of scenario files (for editors)",
                            description="Print the JSON Schema (draft 2020-12) of scenario files, built from the "
                                        "keys the loader checks: editors use it to complete and check YAML.")
    schema.set_defaults(func=_schema)

    report = sub.add_parser(
        "report", help="write the paper reproduction page (every paper*.yaml, co-simulated and monolithic)",
        description="Run every paper*.yaml scenario as a co-simulation and as the monolithic model, plus "
                    "variants of paper_circle, and write report.md with the eq. 21 table beside the paper's "
                    "values, the figures and the paper's ambiguities with what each reading does.")
    report.add_argument("--out", default="results/report", help="output folder (default: %(default)s)")
    report.add_argument("--scenarios", default="scenarios", help="folder with the paper*.yaml files "
                                                                 "(default: %(default)s)")
    report.add_argument("--fmu-dir", help=f"folder with the built FMUs (default: {DEFAULT_FMU_DIR})")
    report.add_argument("--duration", type=float, help="override every scenario's duration [s]")
    _add_solver_options(report)
    _add_study_options(report)
    report.set_defaults(func=_report)
    return parser


class _Terminated(BaseException):
    """SIGTERM or SIGHUP outside a supervised run: ends the command like SIGINT does."""

    def __init__(self, signum: int) -> None:
        self.signum = signum


def _terminate(signum, frame) -> None:
    raise _Terminated(signum)


def main(argv: list[str] | None = None) -> int:
    started = False                                   # whether the command itself runs (it may have written)
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)     # ``cosim.__main__`` set its own first
        signal.signal(signal.SIGTERM, _terminate)
        signal.signal(signal.SIGHUP, _terminate)
        with StopSignals() as early:                  # the parser imports scipy: no exception inside an import
            args = make_parser().parse_args(argv)
        if early.received is not None:
            print(NOT_STARTED.format(early.reason), file=sys.stderr)
            return early.exit_code
        logging.basicConfig(level=logging.DEBUG if args.verbose else logging.ERROR,
                            format="%(levelname)s %(name)s: %(message)s")
        started = True
        return args.func(args)
    except CosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted (SIGINT)" if started else NOT_STARTED.format(REASONS[signal.SIGINT]), file=sys.stderr)
        return EXIT_INTERRUPTED
    except _Terminated as exc:
        name = signal.Signals(exc.signum).name
        print(f"stopped ({name})" if started else NOT_STARTED.format(REASONS[exc.signum]), file=sys.stderr)
        return EXIT_CODES[exc.signum]
    except BrokenPipeError:                      # `cosim ... | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1



if __name__ == "__main__":
    sys.exit(main())
