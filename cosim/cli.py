"""The ``cosim`` command line."""
from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from cosim import __version__
from cosim.errors import CosimError, close_matches
from cosim.processes.stop_signals import EXIT_CODES, NOT_STARTED, REASONS, StopSignals

if TYPE_CHECKING:
    from cosim.runs.run_options import RunOptions
    from cosim.studies.study_runner import StudyOptions

EXIT_INTERRUPTED = 130


def _build_fmus(args: argparse.Namespace) -> int:
    from cosim.fmu_build import build_all

    for path in build_all(Path(args.dest)):
        print(f"built {path}")
    return 0


def _options(args: argparse.Namespace, **given) -> RunOptions:
    """The command's run options: those of ``RunOptions`` that it has, and ``given``."""
    from cosim.runs.run_options import RunOptions

    names = [f.name for f in dataclasses.fields(RunOptions)]
    return RunOptions(**{**{name: getattr(args, name) for name in names if hasattr(args, name)}, **given})


def _study(args: argparse.Namespace) -> StudyOptions:
    from cosim.studies.study_runner import StudyOptions

    return StudyOptions(**{name: getattr(args, name) for name in ("workers", "dask", "quiet", "no_resume")
                           if hasattr(args, name)})


def _run(args: argparse.Namespace) -> int:
    with StopSignals() as stops:                 # from the start: a signal while loading stops the run too
        from cosim.studies.study_runner import run_scenarios

        return run_scenarios(args.scenario, _options(args), _study(args), args.out, stops)


def _simulate(args: argparse.Namespace) -> int:
    with StopSignals() as stops:
        from cosim.scenario.fmu_scenario import FmuRequest
        from cosim.studies.single_fmu import simulate_fmu_file

        request = FmuRequest(Path(args.fmu), args.start_time, args.stop_time, args.step_size,
                             Path(args.input) if args.input else None, args.output, tuple(args.set))
        return simulate_fmu_file(request, _options(args), _study(args), args.out, args.print_scenario, stops)


def _assignment(text: str, example: str = "k1=2.5") -> tuple[str, str]:
    from cosim.scenario.assignments import assignment

    try:
        return assignment(text, example)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _names(text: str) -> tuple[str, ...]:
    """Comma-separated names; a comma inside brackets is a name's own (``a[1,2]``)."""
    names, depth, current = [], 0, ""
    for character in text:
        depth += {"[": 1, "]": -1}.get(character, 0)
        if character == "," and depth == 0:
            names.append(current)
            current = ""
        else:
            current += character
    names = tuple(n.strip() for n in [*names, current] if n.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated variable names, got {text!r}")
    return names


def _rerun(args: argparse.Namespace) -> int:
    with StopSignals() as stops:                 # as cosim run: a signal at any moment stops it cleanly
        from cosim.studies.study_runner import rerun

        return rerun(Path(args.run_dir), stops)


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
    from cosim.studies.study_runner import compare_scenario

    return compare_scenario(args.scenario, _options(args, coupling=None), _study(args), args.out, args.steps,
                            args.coupling, args.trust_tolerance, args.find_stable_step, args.stable_step_tolerance)


def _check(args: argparse.Namespace) -> int:
    from cosim.studies.study_runner import check_scenario_file

    for line in check_scenario_file(args.scenario, _options(args)):
        print(line)
    return 0


def _export(args: argparse.Namespace) -> int:
    from cosim.interop.export import standalone_system, write_osp, write_ssp
    from cosim.studies.study_runner import one_case

    if not (args.ssp or args.osp):
        raise CosimError("nothing to export: give --ssp FILE.ssp and/or --osp DIR")
    options = _options(args)
    scenario = one_case(args.scenario, args.case, options)
    system = standalone_system(scenario, options.fmu_folder)
    if args.ssp:
        print(f"wrote {write_ssp(system, scenario, Path(args.ssp))} (validated against FMPy's SSP schema)")
    if args.osp:
        print(f"wrote {write_osp(system, scenario, Path(args.osp))} and the FMUs beside it")
    return 0


def _crosscheck(args: argparse.Namespace) -> int:
    from cosim.interop.crosscheck import crosscheck_into, format_agreement
    from cosim.scenario.scenario_loader import load_scenario
    from cosim.studies.study_runner import default_folder

    options = _options(args, coupling="jacobi")
    scenario = options.applied_to(load_scenario(args.scenario))
    out = Path(args.out) if args.out else default_folder(scenario.name, "_crosscheck")
    table, written = crosscheck_into(scenario, options.fmu_folder, args.tools, out,
                                     log=lambda line: print(line, file=sys.stderr, flush=True))
    print(f"{scenario.name}: {scenario.duration:g} s, step {scenario.step:g} s, Jacobi; "
          f"max |position difference| at common time points")
    print(format_agreement(table))
    print(f"wrote {written[-1]}")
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
    from cosim.studies.study_runner import paper_report

    return paper_report(args.out, args.scenarios, _options(args), _study(args))


def _add_solver_options(parser: argparse.ArgumentParser) -> None:
    from cosim.xy.monolithic import SOLVER_METHODS, SolverSettings

    defaults = SolverSettings()
    group = parser.add_argument_group("monolithic solver (scipy solve_ivp)")
    group.add_argument("--method", choices=SOLVER_METHODS, default=defaults.method, help="default: %(default)s")
    group.add_argument("--rtol", type=float, default=defaults.rtol, help="relative tolerance (default: %(default)g)")
    group.add_argument("--atol", type=float, default=defaults.atol, help="absolute tolerance (default: %(default)g)")


def _limit(text: str) -> tuple[str, str]:
    name, value = _assignment(text, "table_bytes=1e9")
    if not value.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (such as table_bytes=1e9), got {text!r}")
    return name, value.strip()


def _add_limit_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--limit", type=_limit, action="append", default=[], metavar="NAME=VALUE",
                        help="raise one of the tool's input limits for this command (repeatable): scenario_bytes, "
                             "table_bytes, manifest_bytes, yaml_nodes, workers_per_core (the README's table)")


def _add_strict_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--strict-fmus", action="store_true",
                        help="refuse an FMU whose modelDescription.xml breaks the FMI 2.0 schema (by default it runs, "
                             "as FMPy runs it, and each breach is a warning), as the scenario's strict_fmus: true")


def _add_model_options(parser: argparse.ArgumentParser, fmu_default: Path, several: bool = False) -> None:
    if several:
        parser.add_argument("scenario", nargs="+", help="scenario YAML file; several files (or a sweep) are one "
                                                        "study: each case in a folder of its own, one table")
    else:
        parser.add_argument("scenario", help="scenario YAML file")
    _add_limit_option(parser)
    parser.add_argument("--fmu-dir", help=f"folder with the built FMUs (default: the scenario's fmu_dir, "
                                          f"else {fmu_default})")
    parser.add_argument("--duration", type=float, help="override the duration [s]")
    _add_strict_option(parser)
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

    simulate = sub.add_parser(
        "simulate", help="run one FMU without a scenario file, as fmpy simulate runs it",
        description="Run FMU from --start-time to --stop-time (default: its default experiment's, else 0 and 1 s) "
                    "at --step (default: as FMPy chooses it), its inputs from --input, recording --output "
                    "(default: every output). The options become a scenario, kept as scenario.yaml beside the "
                    "run's files (timeseries.csv, run.json, ...): the same files, supervision and exit codes as "
                    "cosim run.")
    simulate.add_argument("fmu", help="an FMI 2.0 co-simulation FMU")
    simulate.add_argument("--start-time", type=float, metavar="SECONDS")
    simulate.add_argument("--stop-time", type=float, metavar="SECONDS")
    simulate.add_argument("--step", type=_positive, dest="step_size", metavar="SECONDS",
                          help="the communication step (default: the FMU's fixed internal step or its default "
                               "experiment's, doubled to at most 1000 steps, else FMPy's auto_interval)")
    simulate.add_argument("--input", metavar="CSV", help="the inputs: a time column, then one column per input "
                                                         "by name; two rows at one time are an event")
    simulate.add_argument("--output", type=_names, metavar="NAME,...", help="the variables to record")
    simulate.add_argument("--set", type=_assignment, action="append", default=[], metavar="NAME=VALUE",
                          help="a start value by the variable's name (repeatable)")
    simulate.add_argument("--print-scenario", action="store_true",
                          help="print the scenario the options make and run nothing")
    simulate.add_argument("--out", help="output folder (default: results/<the FMU's name>)")
    simulate.add_argument("--overwrite", action="store_true", help="replace --out even if it is not a cosim run")
    _add_strict_option(simulate)
    _add_limit_option(simulate)
    simulate.add_argument("--fmi-log", action="store_true", help="fmu.log records every FMI call")
    simulate.add_argument("--step-timeout", type=_non_negative, metavar="SECONDS",
                          help="wall-clock limit of one FMI call (default 60; 0: none)")
    simulate.add_argument("--quiet", action="store_true", help="no progress bar")
    simulate.set_defaults(func=_simulate)

    rerun = sub.add_parser(
        "rerun", help="repeat a run from the manifest in its run.json; say whether the results are the same",
        description="Repeat the run in RUN_DIR (a cosim run's folder, or one case's folder of a sweep) from the "
                    "manifest in its run.json: the recorded scenario text, options and FMUs, the same way cosim "
                    "run ran it, into RUN_DIR.rerun. Refuses (exit 2) if an FMU's SHA-256 has changed. Exit 0 if "
                    "timeseries.csv, steps.csv and metrics.json are byte-identical to the run's, 1 if not (the "
                    "first difference is named).")
    rerun.add_argument("run_dir", help="the folder of the run to repeat")
    _add_limit_option(rerun)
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
    _add_limit_option(report)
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
        from cosim import input_limits

        with input_limits.using(input_limits.current().with_values(dict(getattr(args, "limit", [])))):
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
