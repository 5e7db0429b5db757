"""The Dask LocalCluster against the local pool: the same 8 cases of ``paper_circle`` on two workers each.

Issue 13's target: the Dask ``LocalCluster`` within 20 % of the local pool.
Each round runs the same 8 jobs (``studies.study_time``: each case a supervised
run that writes its files) on ``LocalPool(2)`` and on a ``LocalCluster`` of two
worker processes, one thread each, alternating which goes first; the figure is
the median of the rounds' ratios of wall time (Dask / local).  The cluster is
started once, before the rounds, as ``cosim run --dask local`` starts it once
per command: its start-up is recorded on its own, and also as the ratio a
single study pays with it (``ratio_with_start_up``).  Not pinned: two workers
need two cores.  Everything goes to ``OUT/dask_studies.json``.

    .venv/bin/python bench/dask_studies.py [--scenario FILE] [--cases 8] [--duration 2] [--rounds 3] [--out DIR]
"""
from __future__ import annotations

import os
import statistics
import sys
import time
from datetime import date
from pathlib import Path

from common import machine
from studies import study_arguments, study_time

from cosim.atomic_files import write_json
from cosim.processes.dask_backend import DaskBackend
from cosim.processes.local_pool import LocalPool

WITHIN = 0.20
WORKERS = 2


def measure(scenario_file: str, cases: int = 8, duration: float = 2.0, rounds: int = 3,
            fmu_dir: Path | None = None) -> dict:
    local, dask = [], []
    load_before = os.getloadavg()
    started = time.perf_counter()
    with DaskBackend("local", WORKERS) as cluster:
        start_up = time.perf_counter() - started
        for r in range(rounds):                   # alternate which goes first
            for backend in ((LocalPool(WORKERS), cluster) if r % 2 == 0 else (cluster, LocalPool(WORKERS))):
                wall = study_time(scenario_file, cases, duration, WORKERS, fmu_dir, backend)
                (dask if backend is cluster else local).append(wall)
    ratios = [d / p for d, p in zip(dask, local)]
    ratio = statistics.median(ratios)
    with_start_up = (statistics.median(dask) + start_up) / statistics.median(local)
    return {"date": date.today().isoformat(), "machine": machine(), "scenario": scenario_file, "cases": cases,
            "duration_s": duration, "rounds": rounds, "workers": WORKERS, "local_pool_s": local, "dask_s": dask,
            "ratios": ratios, "ratio_median": ratio, "cluster_start_up_s": start_up,
            "ratio_with_start_up": with_start_up, "within": WITHIN, "met": ratio <= 1 + WITHIN,
            "met_with_start_up": with_start_up <= 1 + WITHIN,
            "load_average_before": list(load_before), "load_average_after": list(os.getloadavg()),
            "pinned": False, "why_not_pinned": "two workers need two cores"}


def main(argv: list[str] | None = None) -> int:
    args = study_arguments(__doc__.split("\n")[0], argv)
    figures = measure(args.scenario, args.cases, args.duration, args.rounds)
    path = write_json(Path(args.out) / "dask_studies.json", figures)
    print(f"{args.cases} cases of {Path(args.scenario).stem} ({args.duration:g} s each) on 2 workers: local pool "
          f"{statistics.median(figures['local_pool_s']):.1f} s, Dask LocalCluster "
          f"{statistics.median(figures['dask_s']):.1f} s (medians); Dask / local {figures['ratio_median']:.2f}, median "
          f"of {args.rounds} alternating rounds (target <= {1 + WITHIN:g}: {'met' if figures['met'] else 'not met'}); "
          f"the cluster's start-up {figures['cluster_start_up_s']:.1f} s (with it: "
          f"{figures['ratio_with_start_up']:.2f}); load average {figures['load_average_before'][0]:.1f} before, "
          "not pinned (two workers need two cores)")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
