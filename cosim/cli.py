"""The ``cosim`` command line."""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from .errors import CosimError, RunInterrupted

EXIT_PARTIAL = 3
EXIT_INTERRUPTED = 130


def _build_fmus(args: argparse.Namespace) -> int:
    from .fmu_build import build_all

    for path in build_all(Path(args.dest)):
        print(f"built {path}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from .metrics import summary_table
    from .run import simulate, write_results
    from .scenario import load_scenario, with_overrides

    scenario = with_overrides(load_scenario(args.scenario), step=args.step, coupling=args.coupling,
                              duration=args.duration)
    out = Path(args.out) if args.out else Path("results") / scenario.name
    result = simulate(scenario, Path(args.fmu_dir) if args.fmu_dir else None)
    written = write_results(result, out)
    print(f"{scenario.name}: {scenario.duration:g} s, step {scenario.step:g} s, {scenario.coupling}, "
          f"{len(result.results)} points, {result.wall_time:.1f} s wall time")
    if result.metrics is not None:
        print("eq. 21 tracking error (this run vs. the paper):")
        print(summary_table(result.metrics))
    for path in written:
        print(f"wrote {path}")
    if result.status != "complete":
        print(f"error: run is PARTIAL: {result.reason}", file=sys.stderr)
        return EXIT_INTERRUPTED if isinstance(result.error, RunInterrupted) else EXIT_PARTIAL
    return 0


def make_parser() -> argparse.ArgumentParser:
    from .fmu_build import DEFAULT_FMU_DIR

    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulate an X-Y linear stage under adaptive fuzzy control as FMI 2.0 FMUs.",
        epilog="Exit codes: 0 success, 2 bad input (scenario, parameter, FMU), 3 partial run "
               "(diverged or failed; files written and marked partial), 130 interrupted.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log FMU messages and progress")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    build = sub.add_parser("build-fmus", help="build the FMUs from fmus/ with pythonfmu",
                           description="Build XYStage.fmu and AdaptiveFuzzyController.fmu reproducibly.")
    build.add_argument("--dest", default=str(DEFAULT_FMU_DIR), help="output folder (default: %(default)s)")
    build.set_defaults(func=_build_fmus)

    run = sub.add_parser("run", help="run a scenario file as a co-simulation",
                         description="Run SCENARIO.yaml; write timeseries.csv, metrics.json, contour.png, "
                                     "axes.png and run.json, and print eq. 21 beside the paper's values.")
    run.add_argument("scenario", help="scenario YAML file")
    run.add_argument("--out", help="output folder (default: results/<scenario name>)")
    run.add_argument("--fmu-dir", help=f"folder with the built FMUs (default: the scenario's fmu_dir, "
                                       f"else {DEFAULT_FMU_DIR})")
    run.add_argument("--step", type=float, help="override the communication step [s]")
    run.add_argument("--duration", type=float, help="override the duration [s]")
    run.add_argument("--coupling", choices=("jacobi", "gauss-seidel"), help="override the coupling")
    run.set_defaults(func=_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.ERROR,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except CosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
