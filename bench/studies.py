"""A study on 2 workers against 1: the executor's speed-up on 8 cases of ``paper_circle``.

Issue 13's target: 8 cases on 2 workers at least 1.8x faster than on one (at
least 1.6x, the median of 3 alternating rounds, counts as met on this noisy
machine).  Each round runs the same 8 jobs (each case a supervised run that
writes its files, as ``cosim run`` of a sweep does) on ``LocalPool(1)`` and on
``LocalPool(2)``, alternating which goes first; the figure is the median of the
rounds' ratios of wall time.  Unlike the other benches this one cannot be
pinned to one core: two workers need two.  So other load on the machine
(other agents' tests) lowers the speed-up; the JSON records the load average
before and after.  Everything goes to ``OUT/studies.json``.

    .venv/bin/python bench/studies.py [--scenario FILE] [--cases 8] [--duration 2] [--rounds 3] [--out DIR]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

from common import machine

from cosim.atomic_files import write_json
from cosim.processes.case_job import CaseJob
from cosim.processes.executor import Backend, run_cases
from cosim.processes.local_pool import LocalPool
from cosim.processes.stop_signals import StopSignals
from cosim.runs.manifest import fmu_identity
from cosim.runs.run_options import RunOptions
from cosim.scenario.scenario_loader import load_scenario
from cosim.scenario.settings import with_overrides
from cosim.xy.xy_system import build_system

TARGET = 1.8
MET_ON_NOISY_MACHINE = 1.6


def study_time(scenario_file: str, cases: int, duration: float, workers: int, fmu_dir: Path | None,
               backend: Backend | None = None) -> float:
    """Wall time of ``cases`` cases of the scenario (``duration`` s each) on ``workers`` local processes (or on
    ``backend``: ``bench/dask_studies.py`` gives a Dask cluster)."""
    scenario = with_overrides(load_scenario(scenario_file), duration=duration)
    fmus = tuple(fmu_identity(i.name, i.fmu) for i in build_system(scenario, fmu_dir).instances)
    options = RunOptions(fmu_dir=str(fmu_dir) if fmu_dir else None)
    with tempfile.TemporaryDirectory(prefix="cosim_bench_studies_") as folder:
        jobs = []
        for k in range(cases):
            (Path(folder) / f"case{k}").mkdir()
            jobs.append(CaseJob(f"case {k}", scenario, options, fmus, Path(folder) / f"case{k}"))
        started = time.perf_counter()
        with StopSignals() as stops:
            outcomes = run_cases(jobs, backend or LocalPool(workers), stops)
        wall = time.perf_counter() - started
    failed = [o for o in outcomes if o.status != "complete"]
    if len(outcomes) != cases or failed:
        raise RuntimeError(f"{len(failed)} of {cases} cases did not complete: {failed[0].reason if failed else ''}")
    return wall


def measure(scenario_file: str, cases: int = 8, duration: float = 2.0, rounds: int = 3,
            fmu_dir: Path | None = None) -> dict:
    one, two = [], []
    load_before = os.getloadavg()
    for r in range(rounds):                       # alternate which goes first
        for workers in ((1, 2) if r % 2 == 0 else (2, 1)):
            (one if workers == 1 else two).append(study_time(scenario_file, cases, duration, workers, fmu_dir))
    ratios = [a / b for a, b in zip(one, two)]
    speedup = statistics.median(ratios)
    return {"date": date.today().isoformat(), "machine": machine(), "scenario": scenario_file, "cases": cases,
            "duration_s": duration, "rounds": rounds, "one_worker_s": one, "two_workers_s": two,
            "speedups": ratios, "speedup_median": speedup, "target": TARGET,
            "met": speedup >= TARGET, "met_on_noisy_machine": speedup >= MET_ON_NOISY_MACHINE,
            "load_average_before": list(load_before), "load_average_after": list(os.getloadavg()),
            "pinned": False, "why_not_pinned": "two workers need two cores"}


def study_arguments(description: str, argv: list[str] | None) -> argparse.Namespace:
    """The options of both study benches (this one and ``dask_studies.py``)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--scenario", default="scenarios/paper_circle.yaml")
    parser.add_argument("--cases", type=int, default=8)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per case (default 2)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", default="results/bench")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = study_arguments(__doc__.split("\n")[0], argv)
    figures = measure(args.scenario, args.cases, args.duration, args.rounds)
    path = write_json(Path(args.out) / "studies.json", figures)
    print(f"{args.cases} cases of {Path(args.scenario).stem} ({args.duration:g} s each): 1 worker "
          f"{statistics.median(figures['one_worker_s']):.1f} s, 2 workers {statistics.median(figures['two_workers_s']):.1f} s "
          f"(medians); speed-up {figures['speedup_median']:.2f}x, median of {args.rounds} alternating rounds "
          f"(target {TARGET}x: {'met' if figures['met'] else 'not met'}; "
          f">= {MET_ON_NOISY_MACHINE}x counts as met: {'yes' if figures['met_on_noisy_machine'] else 'no'}); "
          f"load average {figures['load_average_before'][0]:.1f} before, not pinned (two workers need two cores)")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
